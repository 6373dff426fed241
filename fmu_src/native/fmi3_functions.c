/*
 * The FMI 3.0 functions of every native FMU, co-simulation and Model Exchange: the standard's
 * calls, types and logger over the layer of instance.h (every rule is there, the same for FMI 2.0).
 *
 * The variables are Float64 and Int32 scalars; every other type's get and set refuses each value
 * reference. Co-simulation: no event mode, no clocks, no intermediate update, no early return:
 * after fmi3ExitInitializationMode the instance is in step mode, and a doStep completes its step or
 * is refused. Model Exchange (fmi3InstantiateModelExchange): after fmi3ExitInitializationMode the
 * instance is in event mode (instance.h). An fmi3Error leaves the instance as it was before the call (FMI 3.0, like 2.0, then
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
#define FMI3_NATIVE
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

/* a new instance (its token checked), or NULL with the message logged */
static fmi3Instance instantiate(fmi3String instanceName, int interface, fmi3Boolean loggingOn,
                                fmi3InstanceEnvironment instanceEnvironment, fmi3LogMessageCallback logMessage,
                                const char *call) {
    Fmi3Instance *c = (Fmi3Instance *)instance_new(sizeof *c, instanceName ? instanceName : "", 3, interface,
                                                   fmi3_log, loggingOn);
    if (!c) {
        char message[256];
        snprintf(message, sizeof message, "%s: out of memory", call);
        log_refusal(instanceName, instanceEnvironment, logMessage, message);
        return NULL;
    }
    c->environment = instanceEnvironment;
    c->log_message = logMessage;
    return c;
}

/* 1 if the token is this binary's, else 0 with the refusal logged */
static int token_matches(fmi3String instanceName, fmi3String instantiationToken,
                         fmi3InstanceEnvironment instanceEnvironment, fmi3LogMessageCallback logMessage,
                         const char *call) {
    char message[1024];
    if (instantiationToken && strcmp(instantiationToken, MODEL_GUID) == 0) return 1;
    snprintf(message, sizeof message, "%s refused: the instantiationToken does not match this FMU's "
             "modelDescription.xml (given: %s, this binary's: %s)", call,
             instantiationToken ? instantiationToken : "none", MODEL_GUID);
    log_refusal(instanceName, instanceEnvironment, logMessage, message);
    return 0;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)resourcePath; (void)visible; (void)earlyReturnAllowed; (void)requiredIntermediateVariables;
    (void)intermediateUpdate;
    if (!token_matches(instanceName, instantiationToken, instanceEnvironment, logMessage,
                       "fmi3InstantiateCoSimulation"))
        return NULL;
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
    return instantiate(instanceName, INTERFACE_CO_SIMULATION, loggingOn, instanceEnvironment, logMessage,
                       "fmi3InstantiateCoSimulation");
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)resourcePath; (void)visible;
    if (!token_matches(instanceName, instantiationToken, instanceEnvironment, logMessage,
                       "fmi3InstantiateModelExchange"))
        return NULL;
    return instantiate(instanceName, INTERFACE_MODEL_EXCHANGE, loggingOn, instanceEnvironment, logMessage,
                       "fmi3InstantiateModelExchange");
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
                "fmi3InstantiateScheduledExecution: this FMU implements co-simulation and Model Exchange only");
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
    char n1[24], n2[24];
    if (nvr == nValues) return 1;
    refuse(c, "%s: %s values for %s value references (every variable is a scalar)", call, format_size(n1, nValues),
           format_size(n2, nvr));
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

/* -- directional derivatives ------------------------------------------------------------------ */
fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                        size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    char n1[24], n2[24], n3[24], n4[24];
    USABLE3("fmi3GetDirectionalDerivative");
    if (nSeed != nKnowns || nSensitivity != nUnknowns)
        return (fmi3Status)refuse(c, "fmi3GetDirectionalDerivative: %s seed values for %s knowns, %s sensitivities for "
                                  "%s unknowns (every variable is a scalar)", format_size(n1, nSeed),
                                  format_size(n2, nKnowns), format_size(n3, nSensitivity), format_size(n4, nUnknowns));
    return (fmi3Status)instance_directional_derivative(c, "fmi3GetDirectionalDerivative", unknowns, nUnknowns, knowns,
                                                       nKnowns, seed, sensitivity, 0);
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                    size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    char n1[24], n2[24], n3[24], n4[24];
    USABLE3("fmi3GetAdjointDerivative");
    if (nSeed != nUnknowns || nSensitivity != nKnowns)
        return (fmi3Status)refuse(c, "fmi3GetAdjointDerivative: %s seed values for %s unknowns, %s sensitivities for "
                                  "%s knowns (every variable is a scalar)", format_size(n1, nSeed),
                                  format_size(n2, nUnknowns), format_size(n3, nSensitivity), format_size(n4, nKnowns));
    return (fmi3Status)instance_directional_derivative(c, "fmi3GetAdjointDerivative", unknowns, nUnknowns, knowns,
                                                       nKnowns, seed, sensitivity, 1);
}

/* -- Model Exchange -------------------------------------------------------------------------- */
fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    USABLE3("fmi3EnterEventMode");
    if (c->s.interface == INTERFACE_CO_SIMULATION) /* as the pythonfmu3 FMUs (fmi3_not_provided.h) */
        return (fmi3Status)refuse(c, "fmi3EnterEventMode: no event mode (hasEventMode is false)");
    return (fmi3Status)instance_enter_event_mode(c, "fmi3EnterEventMode");
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    EventUpdate update;
    Status status;
    USABLE3("fmi3UpdateDiscreteStates");
    status = instance_update_discrete_states(c, "fmi3UpdateDiscreteStates", &update);
    if (status != STATUS_OK) return (fmi3Status)status;
    /* (the standard lets the importer pass NULL for what it does not want) */
    if (discreteStatesNeedUpdate) *discreteStatesNeedUpdate = update.discrete_states_need_update ? fmi3True : fmi3False;
    if (terminateSimulation) *terminateSimulation = update.terminate_simulation ? fmi3True : fmi3False;
    if (nominalsOfContinuousStatesChanged) *nominalsOfContinuousStatesChanged = update.nominals_changed ? fmi3True : fmi3False;
    if (valuesOfContinuousStatesChanged) *valuesOfContinuousStatesChanged = update.values_changed ? fmi3True : fmi3False;
    if (nextEventTimeDefined) *nextEventTimeDefined = update.next_event_time_defined ? fmi3True : fmi3False;
    if (nextEventTime) *nextEventTime = update.next_event_time;
    return fmi3OK;
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    USABLE3("fmi3EnterContinuousTimeMode");
    return (fmi3Status)instance_enter_continuous_time_mode(c, "fmi3EnterContinuousTimeMode");
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    int enter = 0, terminate = 0;
    Status status;
    USABLE3("fmi3CompletedIntegratorStep");
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!enterEventMode || !terminateSimulation) return (fmi3Status)refuse(c, "fmi3CompletedIntegratorStep: null pointer");
    status = instance_completed_integrator_step(c, "fmi3CompletedIntegratorStep", &enter, &terminate);
    if (status == STATUS_OK) {
        *enterEventMode = enter ? fmi3True : fmi3False;
        *terminateSimulation = terminate ? fmi3True : fmi3False;
    }
    return (fmi3Status)status;
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    USABLE3("fmi3SetTime");
    return (fmi3Status)instance_set_time(c, "fmi3SetTime", time);
}

/* the calls over an array of doubles: the layer's function of the same role */
#define ARRAY_CALL(name, qualifier, function)                                              \
    fmi3Status name(fmi3Instance instance, qualifier fmi3Float64 values[], size_t n) {     \
        USABLE3(#name);                                                                     \
        return (fmi3Status)function(c, #name, values, n);                                   \
    }
ARRAY_CALL(fmi3SetContinuousStates, const, instance_set_continuous_states)
ARRAY_CALL(fmi3GetContinuousStateDerivatives, , instance_get_derivatives)
ARRAY_CALL(fmi3GetEventIndicators, , instance_get_event_indicators)
ARRAY_CALL(fmi3GetContinuousStates, , instance_get_continuous_states)
ARRAY_CALL(fmi3GetNominalsOfContinuousStates, , instance_get_nominals)

/* the sizes of Model Exchange (any mode, a Model Exchange instance only) */
#define COUNT_CALL(name, count)                                                             \
    fmi3Status name(fmi3Instance instance, size_t *n) {                                     \
        USABLE3(#name);                                                                     \
        if (!instance_allows(c, CALL_GET_NOMINALS, #name)) return fmi3Error;                \
        if (!n) return (fmi3Status)refuse(c, "%s: null pointer", #name);                    \
        *n = count;                                                                         \
        return fmi3OK;                                                                      \
    }
COUNT_CALL(fmi3GetNumberOfEventIndicators, N_EVENT_INDICATORS)
COUNT_CALL(fmi3GetNumberOfContinuousStates, N_CONTINUOUS_STATES)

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
