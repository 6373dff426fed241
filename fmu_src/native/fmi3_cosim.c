/*
 * The FMI 3.0 co-simulation functions of every native FMU: the standard's calls, types and
 * logger over the co-simulation layer of instance.h (every rule is there, the same for FMI 2.0).
 *
 * The variables are Float64 and Int32 scalars; every other type's get and set refuses each value
 * reference. No event mode, no clocks, no intermediate update, no early return: after
 * fmi3ExitInitializationMode the instance is in step mode, and a doStep completes its step or is
 * refused. An fmi3Error leaves the instance as it was before the call (FMI 3.0, like 2.0, then
 * allows only fmi3Reset, restoring a saved state, or freeing it; this FMU also keeps accepting the
 * other calls).
 */
#include <stdio.h>
#include <string.h>

/* the standard's header declares two callbacks as `()`, which clang (zig cc) warns of */
#if defined(__clang__)
#pragma clang diagnostic push
#pragma clang diagnostic ignored "-Wstrict-prototypes"
#endif
#include "fmi3Functions.h"
#if defined(__clang__)
#pragma clang diagnostic pop
#endif
#include "instance.h"

static fmi3Status not_provided(fmi3Instance instance, const char *call, const char *why);
static fmi3Status no_such_type(fmi3Instance instance, const char *call, const char *type,
                               const fmi3ValueReference vr[], size_t nvr);
#include "fmi3_not_provided.h"

/* an FMI 3.0 instance: the layer's instance and the host's logger */
typedef struct {
    Instance core; /* first: an fmi3Instance is also an Instance */
    fmi3InstanceEnvironment environment;
    fmi3LogMessageCallback log_message;
} Fmi3Instance;

static void fmi3_log(Instance *c, Status status, const char *category, const char *message) {
    Fmi3Instance *i = (Fmi3Instance *)c;
    if (i->log_message) i->log_message(i->environment, (fmi3Status)status, category, message);
}

#define USABLE3(call) Instance *c = usable(instance, call); if (!c) return fmi3Error

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    USABLE3("fmi3SetDebugLogging");
    (void)nCategories;
    (void)categories;
    c->logging_on = loggingOn ? 1 : 0;
    return fmi3OK;
}

/* a message before there is an instance (refused instantiation) */
static void log_refusal(fmi3String name, fmi3InstanceEnvironment environment, fmi3LogMessageCallback log,
                        const char *message) {
    Fmi3Instance probe;
    memset(&probe, 0, sizeof probe);
    probe.core.instance_name = (char *)(name ? name : "");
    probe.core.version = 3;
    probe.core.fmi = fmi_prefix(3);
    probe.core.log = fmi3_log;
    probe.environment = environment;
    probe.log_message = log;
    log_message(&probe.core, STATUS_ERROR, "%s", message);
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    Fmi3Instance *c;
    (void)resourcePath; (void)visible; (void)earlyReturnAllowed; (void)requiredIntermediateVariables;
    (void)intermediateUpdate;
    if (!instantiationToken || strcmp(instantiationToken, MODEL_GUID) != 0) {
        char message[1024];
        snprintf(message, sizeof message, "fmi3InstantiateCoSimulation refused: the instantiationToken does not match "
                 "this FMU's modelDescription.xml (given: %s, this binary's: %s)",
                 instantiationToken ? instantiationToken : "none", MODEL_GUID);
        log_refusal(instanceName, instanceEnvironment, logMessage, message);
        return NULL;
    }
    if (eventModeUsed) {
        log_refusal(instanceName, instanceEnvironment, logMessage, "fmi3InstantiateCoSimulation refused: "
                    "eventModeUsed, but this FMU has no event mode (hasEventMode is false)");
        return NULL;
    }
    if (nRequiredIntermediateVariables) {
        log_refusal(instanceName, instanceEnvironment, logMessage, "fmi3InstantiateCoSimulation refused: "
                    "intermediate variables required, but this FMU provides no intermediate update");
        return NULL;
    }
    c = (Fmi3Instance *)instance_new(sizeof *c, instanceName ? instanceName : "", 3, fmi3_log, loggingOn);
    if (!c) {
        log_refusal(instanceName, instanceEnvironment, logMessage, "fmi3InstantiateCoSimulation: out of memory");
        return NULL;
    }
    c->environment = instanceEnvironment;
    c->log_message = logMessage;
    return c;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    log_refusal(instanceName, instanceEnvironment, logMessage,
                "fmi3InstantiateModelExchange: this FMU implements co-simulation only");
    return NULL;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn; (void)clockUpdate;
    (void)lockPreemption; (void)unlockPreemption;
    log_refusal(instanceName, instanceEnvironment, logMessage,
                "fmi3InstantiateScheduledExecution: this FMU implements co-simulation only");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) { instance_free((Instance *)instance); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    USABLE3("fmi3EnterInitializationMode");
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    return (fmi3Status)instance_enter_initialization(c, startTime);
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    USABLE3("fmi3ExitInitializationMode");
    return (fmi3Status)instance_exit_initialization(c);
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    USABLE3("fmi3Terminate");
    return (fmi3Status)instance_terminate(c);
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    USABLE3("fmi3Reset");
    instance_reset(c);
    return fmi3OK;
}

/* -- values ---------------------------------------------------------------------------------- */
/* scalar variables: as many values as value references */
static int counts_match(Instance *c, const char *call, size_t nvr, size_t nValues) {
    if (nvr == nValues) return 1;
    refuse(c, "%s: %u values for %u value references (every variable is a scalar)", call, (unsigned)nValues,
           (unsigned)nvr);
    return 0;
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          fmi3Float64 values[], size_t nValues) {
    USABLE3("fmi3GetFloat64");
    if (!counts_match(c, "fmi3GetFloat64", nValueReferences, nValues)) return fmi3Error;
    return (fmi3Status)instance_get(c, "fmi3GetFloat64", 0, "Float64", valueReferences, nValueReferences, values, NULL);
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3Int32 values[], size_t nValues) {
    USABLE3("fmi3GetInt32");
    if (!counts_match(c, "fmi3GetInt32", nValueReferences, nValues)) return fmi3Error;
    return (fmi3Status)instance_get(c, "fmi3GetInt32", 1, "Int32", valueReferences, nValueReferences, NULL, values);
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          const fmi3Float64 values[], size_t nValues) {
    USABLE3("fmi3SetFloat64");
    if (!counts_match(c, "fmi3SetFloat64", nValueReferences, nValues)) return fmi3Error;
    return (fmi3Status)instance_set(c, "fmi3SetFloat64", 0, "Float64", valueReferences, nValueReferences, values, NULL);
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        const fmi3Int32 values[], size_t nValues) {
    USABLE3("fmi3SetInt32");
    if (!counts_match(c, "fmi3SetInt32", nValueReferences, nValues)) return fmi3Error;
    return (fmi3Status)instance_set(c, "fmi3SetInt32", 1, "Int32", valueReferences, nValueReferences, NULL, values);
}

/* the types the model has no variable of: any value reference is refused (fmi3_not_provided.h) */
static fmi3Status no_such_type(fmi3Instance instance, const char *call, const char *type,
                               const fmi3ValueReference vr[], size_t nvr) {
    USABLE3(call);
    return (fmi3Status)instance_no_such_type(c, call, type, vr, nvr);
}

/* -- doStep ---------------------------------------------------------------------------------- */
fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint, fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    Status status;
    USABLE3("fmi3DoStep");
    (void)noSetFMUStatePriorToCurrentPoint;
    status = instance_do_step(c, currentCommunicationPoint, communicationStepSize);
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    if (lastSuccessfulTime)
        *lastSuccessfulTime = status <= STATUS_WARNING ? currentCommunicationPoint + communicationStepSize
                                                       : currentCommunicationPoint;
    return (fmi3Status)status;
}

/* -- FMU state ------------------------------------------------------------------------------- */
fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    USABLE3("fmi3GetFMUState");
    return (fmi3Status)instance_get_state(c, "fmi3GetFMUState", FMUState);
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    USABLE3("fmi3SetFMUState");
    return (fmi3Status)instance_set_state(c, "fmi3SetFMUState", FMUState);
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    USABLE3("fmi3FreeFMUState");
    return (fmi3Status)instance_free_state(c, "fmi3FreeFMUState", FMUState);
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size) {
    USABLE3("fmi3SerializedFMUStateSize");
    return (fmi3Status)instance_state_size(c, "fmi3SerializedFMUStateSize", FMUState, size);
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[], size_t size) {
    USABLE3("fmi3SerializeFMUState");
    return (fmi3Status)instance_serialize_state(c, "fmi3SerializeFMUState", FMUState, serializedState, size);
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
    USABLE3("fmi3DeserializeFMUState");
    return (fmi3Status)instance_deserialize_state(c, "fmi3DeserializeFMUState", serializedState, size, FMUState);
}

/* -- what this FMU does not provide ------------------------------------------------------------ */
static fmi3Status not_provided(fmi3Instance instance, const char *call, const char *why) {
    USABLE3(call);
    return (fmi3Status)refuse(c, "%s: %s", call, why);
}
