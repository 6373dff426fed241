/*
 * The FMI 2.0 functions of every native FMU, co-simulation and Model Exchange: the standard's calls,
 * types and logger over the layer of instance.h (every rule is there, the same for FMI 3.0).
 */
#include <string.h>

#include "fmi2Functions.h"
#include "instance.h"

static fmi2Status not_provided(fmi2Component instance, const char *call, const char *why);
#define FMI2_NATIVE
#include "fmi2_not_provided.h"

/* an FMI 2.0 instance: the layer's instance and the host's callbacks */
typedef struct {
    Instance core; /* first: an fmi2Component is also an Instance */
    fmi2CallbackFunctions callbacks;
} Fmi2Instance;

static void fmi2_log(Instance *c, Status status, const char *category, const char *message) {
    const fmi2CallbackFunctions *cb = &((Fmi2Instance *)c)->callbacks;
    if (cb->logger) cb->logger(cb->componentEnvironment, c->instance_name, (fmi2Status)status, category, "%s", message);
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component component, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    USABLE("fmi2SetDebugLogging");
    (void)nCategories;
    (void)categories;
    c->logging_on = loggingOn ? 1 : 0;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    Fmi2Instance probe, *c;
    const char *name = instanceName ? instanceName : "";
    (void)fmuResourceLocation;
    (void)visible;
    memset(&probe, 0, sizeof probe);
    probe.core.instance_name = (char *)name;
    probe.core.version = 2;
    probe.core.fmi = fmi_prefix(2);
    probe.core.log = fmi2_log;
    if (functions) probe.callbacks = *functions;
    if (fmuType != fmi2CoSimulation && fmuType != fmi2ModelExchange) {
        log_message(&probe.core, STATUS_ERROR, "fmi2Instantiate: fmuType %d is neither fmi2ModelExchange (0) nor "
                    "fmi2CoSimulation (1)", (int)fmuType);
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, MODEL_GUID) != 0) {
        log_message(&probe.core, STATUS_ERROR, "fmi2Instantiate refused: the GUID does not match this FMU's "
                    "modelDescription.xml (GUID given: %s, this binary's: %s)", fmuGUID ? fmuGUID : "none", MODEL_GUID);
        return NULL;
    }
    c = (Fmi2Instance *)instance_new(sizeof *c, name, 2, fmuType == fmi2ModelExchange ? INTERFACE_MODEL_EXCHANGE
                                     : INTERFACE_CO_SIMULATION, fmi2_log, loggingOn);
    if (!c) {
        log_message(&probe.core, STATUS_ERROR, "fmi2Instantiate: out of memory");
        return NULL;
    }
    c->callbacks = probe.callbacks;
    return c;
}

void fmi2FreeInstance(fmi2Component component) { instance_free((Instance *)component); }

fmi2Status fmi2SetupExperiment(fmi2Component component, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    USABLE("fmi2SetupExperiment");
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    return (fmi2Status)instance_setup_experiment(c, startTime);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component component) {
    USABLE("fmi2EnterInitializationMode");
    return (fmi2Status)instance_enter_initialization(c, c->s.time); /* the start time of fmi2SetupExperiment */
}

fmi2Status fmi2ExitInitializationMode(fmi2Component component) {
    USABLE("fmi2ExitInitializationMode");
    return (fmi2Status)instance_exit_initialization(c);
}

fmi2Status fmi2Terminate(fmi2Component component) {
    USABLE("fmi2Terminate");
    return (fmi2Status)instance_terminate(c);
}

fmi2Status fmi2Reset(fmi2Component component) {
    USABLE("fmi2Reset");
    instance_reset(c);
    return fmi2OK;
}

/* -- values ---------------------------------------------------------------------------------- */
fmi2Status fmi2GetReal(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    USABLE("fmi2GetReal");
    return (fmi2Status)instance_get(c, "fmi2GetReal", 0, "Real", vr, nvr, value, NULL);
}

fmi2Status fmi2GetInteger(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    USABLE("fmi2GetInteger");
    return (fmi2Status)instance_get(c, "fmi2GetInteger", 1, "Integer", vr, nvr, NULL, value);
}

fmi2Status fmi2SetReal(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    USABLE("fmi2SetReal");
    return (fmi2Status)instance_set(c, "fmi2SetReal", 0, "Real", vr, nvr, value, NULL);
}

fmi2Status fmi2SetInteger(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    USABLE("fmi2SetInteger");
    return (fmi2Status)instance_set(c, "fmi2SetInteger", 1, "Integer", vr, nvr, NULL, value);
}

/* no Boolean or String variables: any value reference is refused */
#define NO_SUCH_TYPE(name, type, value_type)                                                             \
    fmi2Status name(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, value_type value[]) { \
        USABLE(#name);                                                                                      \
        (void)value;                                                                                        \
        return (fmi2Status)instance_no_such_type(c, #name, type, vr, nvr);                                  \
    }
NO_SUCH_TYPE(fmi2GetBoolean, "Boolean", fmi2Boolean)
NO_SUCH_TYPE(fmi2GetString, "String", fmi2String)
NO_SUCH_TYPE(fmi2SetBoolean, "Boolean", const fmi2Boolean)
NO_SUCH_TYPE(fmi2SetString, "String", const fmi2String)

/* -- doStep ---------------------------------------------------------------------------------- */
fmi2Status fmi2DoStep(fmi2Component component, fmi2Real t, fmi2Real h, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    USABLE("fmi2DoStep");
    (void)noSetFMUStatePriorToCurrentPoint;
    return (fmi2Status)instance_do_step(c, t, h);
}

/* -- directional derivatives ------------------------------------------------------------------ */
fmi2Status fmi2GetDirectionalDerivative(fmi2Component component, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
    USABLE("fmi2GetDirectionalDerivative");
    return (fmi2Status)instance_directional_derivative(c, "fmi2GetDirectionalDerivative", vUnknown_ref, nUnknown,
                                                       vKnown_ref, nKnown, dvKnown, dvUnknown, 0);
}

/* -- Model Exchange -------------------------------------------------------------------------- */
fmi2Status fmi2EnterEventMode(fmi2Component component) {
    USABLE("fmi2EnterEventMode");
    return (fmi2Status)instance_enter_event_mode(c, "fmi2EnterEventMode");
}

fmi2Status fmi2NewDiscreteStates(fmi2Component component, fmi2EventInfo *eventInfo) {
    EventUpdate update;
    Status status;
    USABLE("fmi2NewDiscreteStates");
    if (!eventInfo) return (fmi2Status)refuse(c, "fmi2NewDiscreteStates: null pointer");
    status = instance_update_discrete_states(c, "fmi2NewDiscreteStates", &update);
    if (status != STATUS_OK) return (fmi2Status)status;
    eventInfo->newDiscreteStatesNeeded = update.discrete_states_need_update ? fmi2True : fmi2False;
    eventInfo->terminateSimulation = update.terminate_simulation ? fmi2True : fmi2False;
    eventInfo->nominalsOfContinuousStatesChanged = update.nominals_changed ? fmi2True : fmi2False;
    eventInfo->valuesOfContinuousStatesChanged = update.values_changed ? fmi2True : fmi2False;
    eventInfo->nextEventTimeDefined = update.next_event_time_defined ? fmi2True : fmi2False;
    eventInfo->nextEventTime = update.next_event_time;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component component) {
    USABLE("fmi2EnterContinuousTimeMode");
    return (fmi2Status)instance_enter_continuous_time_mode(c, "fmi2EnterContinuousTimeMode");
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component component, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation) {
    int enter = 0, terminate = 0;
    Status status;
    USABLE("fmi2CompletedIntegratorStep");
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!enterEventMode || !terminateSimulation) return (fmi2Status)refuse(c, "fmi2CompletedIntegratorStep: null pointer");
    status = instance_completed_integrator_step(c, "fmi2CompletedIntegratorStep", &enter, &terminate);
    if (status == STATUS_OK) {
        *enterEventMode = enter ? fmi2True : fmi2False;
        *terminateSimulation = terminate ? fmi2True : fmi2False;
    }
    return (fmi2Status)status;
}

fmi2Status fmi2SetTime(fmi2Component component, fmi2Real time) {
    USABLE("fmi2SetTime");
    return (fmi2Status)instance_set_time(c, "fmi2SetTime", time);
}

/* the calls over an array of doubles: the layer's function of the same role */
#define ARRAY_CALL(name, qualifier, function)                                              \
    fmi2Status name(fmi2Component component, qualifier fmi2Real values[], size_t n) {      \
        USABLE(#name);                                                                      \
        return (fmi2Status)function(c, #name, values, n);                                   \
    }
ARRAY_CALL(fmi2SetContinuousStates, const, instance_set_continuous_states)
ARRAY_CALL(fmi2GetDerivatives, , instance_get_derivatives)
ARRAY_CALL(fmi2GetEventIndicators, , instance_get_event_indicators)
ARRAY_CALL(fmi2GetContinuousStates, , instance_get_continuous_states)
ARRAY_CALL(fmi2GetNominalsOfContinuousStates, , instance_get_nominals)

/* -- what this FMU does not provide ------------------------------------------------------------ */
static fmi2Status not_provided(fmi2Component component, const char *call, const char *why) {
    USABLE(call);
    return (fmi2Status)refuse(c, "%s: %s", call, why);
}


/* the status calls (doStep is never asynchronous: only fmi2LastSuccessfulTime and fmi2Terminated) */
fmi2Status fmi2GetStatus(fmi2Component component, const fmi2StatusKind s, fmi2Status *value) {
    USABLE("fmi2GetStatus");
    (void)value;
    return (fmi2Status)instance_status(c, "fmi2GetStatus", 0, (int)s, NULL, NULL);
}

fmi2Status fmi2GetRealStatus(fmi2Component component, const fmi2StatusKind s, fmi2Real *value) {
    USABLE("fmi2GetRealStatus");
    return (fmi2Status)instance_status(c, "fmi2GetRealStatus", 1, (int)s, value, NULL);
}

fmi2Status fmi2GetIntegerStatus(fmi2Component component, const fmi2StatusKind s, fmi2Integer *value) {
    USABLE("fmi2GetIntegerStatus");
    (void)value;
    return (fmi2Status)instance_status(c, "fmi2GetIntegerStatus", 2, (int)s, NULL, NULL);
}

fmi2Status fmi2GetBooleanStatus(fmi2Component component, const fmi2StatusKind s, fmi2Boolean *value) {
    int terminated = 0;
    fmi2Status status;
    USABLE("fmi2GetBooleanStatus");
    status = (fmi2Status)instance_status(c, "fmi2GetBooleanStatus", 3, (int)s, NULL, value ? &terminated : NULL);
    if (status == fmi2OK) *value = terminated ? fmi2True : fmi2False;
    return status;
}

fmi2Status fmi2GetStringStatus(fmi2Component component, const fmi2StatusKind s, fmi2String *value) {
    USABLE("fmi2GetStringStatus");
    (void)value;
    return (fmi2Status)instance_status(c, "fmi2GetStringStatus", 4, (int)s, NULL, NULL);
}

/* -- FMU state ------------------------------------------------------------------------------- */
fmi2Status fmi2GetFMUstate(fmi2Component component, fmi2FMUstate *FMUstate) {
    USABLE("fmi2GetFMUstate");
    return (fmi2Status)instance_get_state(c, "fmi2GetFMUstate", FMUstate);
}

fmi2Status fmi2SetFMUstate(fmi2Component component, fmi2FMUstate FMUstate) {
    USABLE("fmi2SetFMUstate");
    return (fmi2Status)instance_set_state(c, "fmi2SetFMUstate", FMUstate);
}

fmi2Status fmi2FreeFMUstate(fmi2Component component, fmi2FMUstate *FMUstate) {
    USABLE("fmi2FreeFMUstate");
    return (fmi2Status)instance_free_state(c, "fmi2FreeFMUstate", FMUstate);
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component component, fmi2FMUstate FMUstate, size_t *size) {
    USABLE("fmi2SerializedFMUstateSize");
    return (fmi2Status)instance_state_size(c, "fmi2SerializedFMUstateSize", FMUstate, size);
}

fmi2Status fmi2SerializeFMUstate(fmi2Component component, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                 size_t size) {
    USABLE("fmi2SerializeFMUstate");
    return (fmi2Status)instance_serialize_state(c, "fmi2SerializeFMUstate", FMUstate, (unsigned char *)serializedState,
                                                size);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component component, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    USABLE("fmi2DeSerializeFMUstate");
    return (fmi2Status)instance_deserialize_state(c, "fmi2DeSerializeFMUstate",
                                                  (const unsigned char *)serializedState, size, FMUstate);
}
