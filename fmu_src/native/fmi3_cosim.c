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
    probe.core.fmi = "fmi3";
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
    c = (Fmi3Instance *)instance_new(sizeof *c, instanceName ? instanceName : "", "fmi3", fmi3_log, loggingOn);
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

/* the types the model has no variable of: any value reference is refused */
#define NO_SUCH_TYPE(name, type, value_type)                                                                   \
    fmi3Status name(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, \
                    value_type values[], size_t nValues) {                                                     \
        USABLE3(#name);                                                                                         \
        (void)values;                                                                                           \
        (void)nValues;                                                                                          \
        return (fmi3Status)instance_no_such_type(c, #name, type, valueReferences, nValueReferences);            \
    }
#define NO_SUCH_TYPES(X)                                                                                       \
    X(Float32, fmi3Float32) X(Int8, fmi3Int8) X(UInt8, fmi3UInt8) X(Int16, fmi3Int16) X(UInt16, fmi3UInt16)     \
    X(UInt32, fmi3UInt32) X(Int64, fmi3Int64) X(UInt64, fmi3UInt64) X(Boolean, fmi3Boolean) X(String, fmi3String)
#define GETTER(T, C) NO_SUCH_TYPE(fmi3Get##T, #T, C)
#define SETTER(T, C) NO_SUCH_TYPE(fmi3Set##T, #T, const C)
NO_SUCH_TYPES(GETTER)
NO_SUCH_TYPES(SETTER)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues) {
    USABLE3("fmi3GetBinary");
    (void)valueSizes; (void)values; (void)nValues;
    return (fmi3Status)instance_no_such_type(c, "fmi3GetBinary", "Binary", valueReferences, nValueReferences);
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues) {
    USABLE3("fmi3SetBinary");
    (void)valueSizes; (void)values; (void)nValues;
    return (fmi3Status)instance_no_such_type(c, "fmi3SetBinary", "Binary", valueReferences, nValueReferences);
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3Clock values[]) {
    USABLE3("fmi3GetClock");
    (void)values;
    return (fmi3Status)instance_no_such_type(c, "fmi3GetClock", "Clock", valueReferences, nValueReferences);
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        const fmi3Clock values[]) {
    USABLE3("fmi3SetClock");
    (void)values;
    return (fmi3Status)instance_no_such_type(c, "fmi3SetClock", "Clock", valueReferences, nValueReferences);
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
    instance_free_state(FMUState);
    return fmi3OK;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size) {
    USABLE3("fmi3SerializedFMUStateSize");
    (void)FMUState;
    if (!size) return (fmi3Status)refuse(c, "fmi3SerializedFMUStateSize: null pointer");
    *size = instance_state_size();
    return fmi3OK;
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

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    return not_provided(instance, "fmi3EnterEventMode", "no event mode (hasEventMode is false)");
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference, size_t* nDependencies) {
    (void)valueReference; (void)nDependencies;
    return not_provided(instance, "fmi3GetNumberOfVariableDependencies", "not provided (the dependencies are in the modelDescription's ModelStructure)");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent, size_t elementIndicesOfDependent[], fmi3ValueReference independents[], size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[], size_t nDependencies) {
    (void)dependent; (void)elementIndicesOfDependent; (void)independents; (void)elementIndicesOfIndependents; (void)dependencyKinds; (void)nDependencies;
    return not_provided(instance, "fmi3GetVariableDependencies", "not provided (the dependencies are in the modelDescription's ModelStructure)");
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity; (void)nSensitivity;
    return not_provided(instance, "fmi3GetDirectionalDerivative", "not provided (providesDirectionalDerivatives is false)");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity; (void)nSensitivity;
    return not_provided(instance, "fmi3GetAdjointDerivative", "not provided (providesAdjointDerivatives is false)");
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    return not_provided(instance, "fmi3EnterConfigurationMode", "no structural parameters to configure");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    return not_provided(instance, "fmi3ExitConfigurationMode", "no structural parameters to configure");
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[]) {
    (void)valueReferences; (void)nValueReferences; (void)intervals; (void)qualifiers;
    return not_provided(instance, "fmi3GetIntervalDecimal", "no clocks");
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions; (void)qualifiers;
    return not_provided(instance, "fmi3GetIntervalFraction", "no clocks");
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Float64 shifts[]) {
    (void)valueReferences; (void)nValueReferences; (void)shifts;
    return not_provided(instance, "fmi3GetShiftDecimal", "no clocks");
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    return not_provided(instance, "fmi3GetShiftFraction", "no clocks");
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Float64 intervals[]) {
    (void)valueReferences; (void)nValueReferences; (void)intervals;
    return not_provided(instance, "fmi3SetIntervalDecimal", "no clocks");
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    return not_provided(instance, "fmi3SetIntervalFraction", "no clocks");
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Float64 shifts[]) {
    (void)valueReferences; (void)nValueReferences; (void)shifts;
    return not_provided(instance, "fmi3SetShiftDecimal", "no clocks");
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    return not_provided(instance, "fmi3SetShiftFraction", "no clocks");
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    return not_provided(instance, "fmi3EvaluateDiscreteStates", "model exchange only (this FMU implements co-simulation only)");
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean* discreteStatesNeedUpdate, fmi3Boolean* terminateSimulation, fmi3Boolean* nominalsOfContinuousStatesChanged, fmi3Boolean* valuesOfContinuousStatesChanged, fmi3Boolean* nextEventTimeDefined, fmi3Float64* nextEventTime) {
    (void)discreteStatesNeedUpdate; (void)terminateSimulation; (void)nominalsOfContinuousStatesChanged; (void)valuesOfContinuousStatesChanged; (void)nextEventTimeDefined; (void)nextEventTime;
    return not_provided(instance, "fmi3UpdateDiscreteStates", "model exchange only (this FMU implements co-simulation only)");
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    return not_provided(instance, "fmi3EnterContinuousTimeMode", "model exchange only (this FMU implements co-simulation only)");
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean* enterEventMode, fmi3Boolean* terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint; (void)enterEventMode; (void)terminateSimulation;
    return not_provided(instance, "fmi3CompletedIntegratorStep", "model exchange only (this FMU implements co-simulation only)");
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    (void)time;
    return not_provided(instance, "fmi3SetTime", "model exchange only (this FMU implements co-simulation only)");
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[], size_t nContinuousStates) {
    (void)continuousStates; (void)nContinuousStates;
    return not_provided(instance, "fmi3SetContinuousStates", "model exchange only (this FMU implements co-simulation only)");
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[], size_t nContinuousStates) {
    (void)derivatives; (void)nContinuousStates;
    return not_provided(instance, "fmi3GetContinuousStateDerivatives", "model exchange only (this FMU implements co-simulation only)");
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators) {
    (void)eventIndicators; (void)nEventIndicators;
    return not_provided(instance, "fmi3GetEventIndicators", "model exchange only (this FMU implements co-simulation only)");
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates) {
    (void)continuousStates; (void)nContinuousStates;
    return not_provided(instance, "fmi3GetContinuousStates", "model exchange only (this FMU implements co-simulation only)");
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t nContinuousStates) {
    (void)nominals; (void)nContinuousStates;
    return not_provided(instance, "fmi3GetNominalsOfContinuousStates", "model exchange only (this FMU implements co-simulation only)");
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t* nEventIndicators) {
    (void)nEventIndicators;
    return not_provided(instance, "fmi3GetNumberOfEventIndicators", "model exchange only (this FMU implements co-simulation only)");
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t* nContinuousStates) {
    (void)nContinuousStates;
    return not_provided(instance, "fmi3GetNumberOfContinuousStates", "model exchange only (this FMU implements co-simulation only)");
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    return not_provided(instance, "fmi3EnterStepMode", "step mode follows initialization directly (no event mode: hasEventMode is false)");
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues) {
    (void)valueReferences; (void)nValueReferences; (void)orders; (void)values; (void)nValues;
    return not_provided(instance, "fmi3GetOutputDerivatives", "not provided (maxOutputDerivativeOrder is 0)");
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference, fmi3Float64 activationTime) {
    (void)clockReference; (void)activationTime;
    return not_provided(instance, "fmi3ActivateModelPartition", "no clocks");
}

