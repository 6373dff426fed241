/*
 * fmi3_status_shim: the x86_64-linux binary of a pythonfmu3 FMU (FMI 3.0); forwards every FMI 3.0
 * call to the pythonfmu3 binary next to it (<modelIdentifier>.pythonfmu.so) and adds one thing:
 * status. The same as fmi2_status_shim.c for FMI 2.0 (read that file first).
 *
 * pythonfmu3, a fork of pythonfmu, turns every Python exception into fmi3Fatal (cppfmu's
 * FatalError), so a pythonfmu3 FMU cannot return fmi3Error and stay usable. Our models instead log
 * a message with status fmi3Error and return normally; the shim watches the messages on their way
 * to the host's logger and returns fmi3Error for the call that logged one. At instantiation (and
 * after fmi3Reset) it tells the model that it is there (the Integer variable whose value reference
 * is in resources/dipole_shim.txt), so that without the shim the model raises instead of failing
 * silently. The inner binary is instantiated with logging on (messages with status OK reach the
 * host only when it asked for logging; warnings and errors always).
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#if defined(__clang__)
#pragma clang diagnostic push
#pragma clang diagnostic ignored "-Wstrict-prototypes"
#endif
#include "fmi3Functions.h"
#if defined(__clang__)
#pragma clang diagnostic pop
#endif
#include "shim_resources.h"

typedef struct {
    fmi3Instance inner;
    fmi3InstanceEnvironment host_environment;
    fmi3LogMessageCallback host_log;
    fmi3Status pending;        /* worst status logged during the current call */
    fmi3Boolean host_logging;  /* the host's loggingOn: OK-status messages only then */
    long reporting_vr;         /* value reference of "error_reporting", or -1 */
    long time_vr;              /* value reference of "time", or -1 */
} Shim;

static void *lib = NULL;
static char lib_error[1024] = "";

/* every FMI 3.0 function, listed once */
#define FMI3_FUNCTIONS(X) \
    X(fmi3SetDebugLogging) \
    X(fmi3InstantiateModelExchange) \
    X(fmi3InstantiateCoSimulation) \
    X(fmi3InstantiateScheduledExecution) \
    X(fmi3FreeInstance) \
    X(fmi3EnterInitializationMode) \
    X(fmi3ExitInitializationMode) \
    X(fmi3EnterEventMode) \
    X(fmi3Terminate) \
    X(fmi3Reset) \
    X(fmi3GetFloat32) \
    X(fmi3GetFloat64) \
    X(fmi3GetInt8) \
    X(fmi3GetUInt8) \
    X(fmi3GetInt16) \
    X(fmi3GetUInt16) \
    X(fmi3GetInt32) \
    X(fmi3GetUInt32) \
    X(fmi3GetInt64) \
    X(fmi3GetUInt64) \
    X(fmi3GetBoolean) \
    X(fmi3GetString) \
    X(fmi3GetBinary) \
    X(fmi3GetClock) \
    X(fmi3SetFloat32) \
    X(fmi3SetFloat64) \
    X(fmi3SetInt8) \
    X(fmi3SetUInt8) \
    X(fmi3SetInt16) \
    X(fmi3SetUInt16) \
    X(fmi3SetInt32) \
    X(fmi3SetUInt32) \
    X(fmi3SetInt64) \
    X(fmi3SetUInt64) \
    X(fmi3SetBoolean) \
    X(fmi3SetString) \
    X(fmi3SetBinary) \
    X(fmi3SetClock) \
    X(fmi3GetNumberOfVariableDependencies) \
    X(fmi3GetVariableDependencies) \
    X(fmi3GetFMUState) \
    X(fmi3SetFMUState) \
    X(fmi3FreeFMUState) \
    X(fmi3SerializedFMUStateSize) \
    X(fmi3SerializeFMUState) \
    X(fmi3DeserializeFMUState) \
    X(fmi3GetDirectionalDerivative) \
    X(fmi3GetAdjointDerivative) \
    X(fmi3EnterConfigurationMode) \
    X(fmi3ExitConfigurationMode) \
    X(fmi3GetIntervalDecimal) \
    X(fmi3GetIntervalFraction) \
    X(fmi3GetShiftDecimal) \
    X(fmi3GetShiftFraction) \
    X(fmi3SetIntervalDecimal) \
    X(fmi3SetIntervalFraction) \
    X(fmi3SetShiftDecimal) \
    X(fmi3SetShiftFraction) \
    X(fmi3EvaluateDiscreteStates) \
    X(fmi3UpdateDiscreteStates) \
    X(fmi3EnterContinuousTimeMode) \
    X(fmi3CompletedIntegratorStep) \
    X(fmi3SetTime) \
    X(fmi3SetContinuousStates) \
    X(fmi3GetContinuousStateDerivatives) \
    X(fmi3GetEventIndicators) \
    X(fmi3GetContinuousStates) \
    X(fmi3GetNominalsOfContinuousStates) \
    X(fmi3GetNumberOfEventIndicators) \
    X(fmi3GetNumberOfContinuousStates) \
    X(fmi3EnterStepMode) \
    X(fmi3GetOutputDerivatives) \
    X(fmi3DoStep) \
    X(fmi3ActivateModelPartition)


#define INNER(name) static name##TYPE *p_##name = NULL;
FMI3_FUNCTIONS(INNER)

#define LOAD(name) p_##name = (name##TYPE *)dlsym(lib, #name); if (!p_##name) return #name;

static const char *load_inner(void) {
    Dl_info info;
    char path[4096], *dot;
    if (lib) return NULL;
    if (!dladdr((void *)&load_inner, &info) || !info.dli_fname) return "dladdr";
    snprintf(path, sizeof path, "%s", info.dli_fname);
    dot = strrchr(path, '.');
    if (!dot || strcmp(dot, ".so")) return "own file name";
    snprintf(dot, sizeof path - (size_t)(dot - path), ".pythonfmu.so");
    lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) { snprintf(lib_error, sizeof lib_error, "%s", dlerror()); return lib_error; }
    FMI3_FUNCTIONS(LOAD)
    return NULL;
}

static void shim_log(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    Shim *s = (Shim *)env;
    if (status > s->pending) s->pending = status;
    if (status == fmi3OK && !s->host_logging) return;
    if (s->host_log) s->host_log(s->host_environment, status, category, message ? message : "");
}

static void enable_reporting(Shim *s) {
    fmi3ValueReference ref;
    fmi3Int32 on = 1;
    if (s->reporting_vr < 0) return;
    ref = (fmi3ValueReference)s->reporting_vr;
    p_fmi3SetInt32(s->inner, &ref, 1, &on, 1);
}

static fmi3Status worst(Shim *s, fmi3Status st) {
    fmi3Status p = s->pending;
    s->pending = fmi3OK;
    return st > p ? st : p;
}

#define S ((Shim *)instance)
#define CALL(expr) do { fmi3Status st_; S->pending = fmi3OK; st_ = (expr); return worst(S, st_); } while (0)

const char *fmi3GetVersion(void) { return fmi3Version; }

static void refuse_instance(fmi3InstanceEnvironment env, fmi3LogMessageCallback log, const char *message) {
    if (log) log(env, fmi3Error, "shim", message);
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    char token[128], message[1024];
    const char *err = load_inner(), *refusal = NULL;
    long vr, time_vr;
    Shim *s;
    if (err) {
        snprintf(message, sizeof message, "cannot load the pythonfmu3 binary: %s", err);
        refuse_instance(instanceEnvironment, logMessage, message);
        return NULL;
    }
    vr = read_shim_info(resourcePath, token, sizeof token, &time_vr);
    if (token[0] && (!instantiationToken || strcmp(token, instantiationToken)))
        refusal = "the instantiationToken does not match this FMU's modelDescription.xml";
    else if (!script_present(resourcePath))
        refusal = "no Python script in the resources (resourcePath wrong?)";
    if (refusal) {
        snprintf(message, sizeof message, "fmi3InstantiateCoSimulation refused: %s (given: %s)", refusal,
                 instantiationToken ? instantiationToken : "none");
        refuse_instance(instanceEnvironment, logMessage, message);
        return NULL;
    }
    s = (Shim *)calloc(1, sizeof(Shim));
    if (!s) return NULL;
    s->host_environment = instanceEnvironment;
    s->host_log = logMessage;
    s->host_logging = loggingOn;
    /* the inner binary always logs: pythonfmu drops every message otherwise, errors included */
    s->inner = p_fmi3InstantiateCoSimulation(instanceName, instantiationToken, resourcePath, visible, fmi3True,
                                             eventModeUsed, earlyReturnAllowed, requiredIntermediateVariables,
                                             nRequiredIntermediateVariables, s, shim_log, intermediateUpdate);
    if (!s->inner) { free(s); return NULL; }
    s->reporting_vr = vr;
    s->time_vr = time_vr;
    enable_reporting(s);
    s->pending = fmi3OK;
    return s;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    refuse_instance(instanceEnvironment, logMessage, "fmi3InstantiateModelExchange: co-simulation only");
    return NULL;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    refuse_instance(instanceEnvironment, logMessage, "fmi3InstantiateScheduledExecution: co-simulation only");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) {
    if (!instance) return;
    p_fmi3FreeInstance(S->inner);
    free(S);
}

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    (void)nCategories; (void)categories;
    S->host_logging = loggingOn; /* the inner binary keeps logging everything; the shim filters */
    CALL(p_fmi3SetDebugLogging(S->inner, fmi3True, 0, NULL));
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    fmi3Status st;
    S->pending = fmi3OK;
    st = p_fmi3Reset(S->inner);
    if (st <= fmi3Warning) enable_reporting(S);
    return worst(S, st);
}

/* -- every other call: forwarded -------------------------------------------------------------- */
/* pythonfmu3 0.3.4 drops the start time: the shim hands it to the model as its one set of `time`,
   which the model takes only right after entering initialization mode */
fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    fmi3Status st;
    S->pending = fmi3OK;
    st = p_fmi3EnterInitializationMode(S->inner, toleranceDefined, tolerance, startTime, stopTimeDefined, stopTime);
    if (st <= fmi3Warning && S->pending <= fmi3Warning && S->time_vr >= 0) {
        fmi3ValueReference ref = (fmi3ValueReference)S->time_vr;
        fmi3Status set = p_fmi3SetFloat64(S->inner, &ref, 1, &startTime, 1);
        if (set > st) st = set;
    }
    return worst(S, st);
}
fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    CALL(p_fmi3ExitInitializationMode(S->inner));
}
fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    CALL(p_fmi3EnterEventMode(S->inner));
}
fmi3Status fmi3Terminate(fmi3Instance instance) {
    CALL(p_fmi3Terminate(S->inner));
}
fmi3Status fmi3GetFloat32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Float32 values[], size_t nValues) {
    CALL(p_fmi3GetFloat32(S->inner, valueReferences, nValueReferences, values, nValues));
}
fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Float64 values[], size_t nValues) {
    CALL(p_fmi3GetFloat64(S->inner, valueReferences, nValueReferences, values, nValues));
}
fmi3Status fmi3GetInt8(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Int8 values[], size_t nValues) {
    CALL(p_fmi3GetInt8(S->inner, valueReferences, nValueReferences, values, nValues));
}
fmi3Status fmi3GetUInt8(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3UInt8 values[], size_t nValues) {
    CALL(p_fmi3GetUInt8(S->inner, valueReferences, nValueReferences, values, nValues));
}
fmi3Status fmi3GetInt16(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Int16 values[], size_t nValues) {
    CALL(p_fmi3GetInt16(S->inner, valueReferences, nValueReferences, values, nValues));
}
fmi3Status fmi3GetUInt16(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3UInt16 values[], size_t nValues) {
    CALL(p_fmi3GetUInt16(S->inner, valueReferences, nValueReferences, values, nValues));
}
fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Int32 values[], size_t nValues) {
    CALL(p_fmi3GetInt32(S->inner, valueReferences, nValueReferences, values, nValues));
}
fmi3Status fmi3GetUInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3UInt32 values[], size_t nValues) {
    CALL(p_fmi3GetUInt32(S->inner, valueReferences, nValueReferences, values, nValues));
}
fmi3Status fmi3GetInt64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Int64 values[], size_t nValues) {
    CALL(p_fmi3GetInt64(S->inner, valueReferences, nValueReferences, values, nValues));
}
fmi3Status fmi3GetUInt64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3UInt64 values[], size_t nValues) {
    CALL(p_fmi3GetUInt64(S->inner, valueReferences, nValueReferences, values, nValues));
}
fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Boolean values[], size_t nValues) {
    CALL(p_fmi3GetBoolean(S->inner, valueReferences, nValueReferences, values, nValues));
}
fmi3Status fmi3GetString(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3String values[], size_t nValues) {
    CALL(p_fmi3GetString(S->inner, valueReferences, nValueReferences, values, nValues));
}
fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, size_t valueSizes[], fmi3Binary values[], size_t nValues) {
    CALL(p_fmi3GetBinary(S->inner, valueReferences, nValueReferences, valueSizes, values, nValues));
}
fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Clock values[]) {
    CALL(p_fmi3GetClock(S->inner, valueReferences, nValueReferences, values));
}
fmi3Status fmi3SetFloat32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Float32 values[], size_t nValues) {
    CALL(p_fmi3SetFloat32(S->inner, valueReferences, nValueReferences, values, nValues));
}
fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Float64 values[], size_t nValues) {
    CALL(p_fmi3SetFloat64(S->inner, valueReferences, nValueReferences, values, nValues));
}
fmi3Status fmi3SetInt8(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Int8 values[], size_t nValues) {
    CALL(p_fmi3SetInt8(S->inner, valueReferences, nValueReferences, values, nValues));
}
fmi3Status fmi3SetUInt8(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3UInt8 values[], size_t nValues) {
    CALL(p_fmi3SetUInt8(S->inner, valueReferences, nValueReferences, values, nValues));
}
fmi3Status fmi3SetInt16(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Int16 values[], size_t nValues) {
    CALL(p_fmi3SetInt16(S->inner, valueReferences, nValueReferences, values, nValues));
}
fmi3Status fmi3SetUInt16(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3UInt16 values[], size_t nValues) {
    CALL(p_fmi3SetUInt16(S->inner, valueReferences, nValueReferences, values, nValues));
}
fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Int32 values[], size_t nValues) {
    CALL(p_fmi3SetInt32(S->inner, valueReferences, nValueReferences, values, nValues));
}
fmi3Status fmi3SetUInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3UInt32 values[], size_t nValues) {
    CALL(p_fmi3SetUInt32(S->inner, valueReferences, nValueReferences, values, nValues));
}
fmi3Status fmi3SetInt64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Int64 values[], size_t nValues) {
    CALL(p_fmi3SetInt64(S->inner, valueReferences, nValueReferences, values, nValues));
}
fmi3Status fmi3SetUInt64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3UInt64 values[], size_t nValues) {
    CALL(p_fmi3SetUInt64(S->inner, valueReferences, nValueReferences, values, nValues));
}
fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Boolean values[], size_t nValues) {
    CALL(p_fmi3SetBoolean(S->inner, valueReferences, nValueReferences, values, nValues));
}
fmi3Status fmi3SetString(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3String values[], size_t nValues) {
    CALL(p_fmi3SetString(S->inner, valueReferences, nValueReferences, values, nValues));
}
fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const size_t valueSizes[], const fmi3Binary values[], size_t nValues) {
    CALL(p_fmi3SetBinary(S->inner, valueReferences, nValueReferences, valueSizes, values, nValues));
}
fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Clock values[]) {
    CALL(p_fmi3SetClock(S->inner, valueReferences, nValueReferences, values));
}
fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference, size_t* nDependencies) {
    CALL(p_fmi3GetNumberOfVariableDependencies(S->inner, valueReference, nDependencies));
}
fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent, size_t elementIndicesOfDependent[], fmi3ValueReference independents[], size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[], size_t nDependencies) {
    CALL(p_fmi3GetVariableDependencies(S->inner, dependent, elementIndicesOfDependent, independents, elementIndicesOfIndependents, dependencyKinds, nDependencies));
}
fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState* FMUState) {
    CALL(p_fmi3GetFMUState(S->inner, FMUState));
}
fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    CALL(p_fmi3SetFMUState(S->inner, FMUState));
}
fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState* FMUState) {
    CALL(p_fmi3FreeFMUState(S->inner, FMUState));
}
fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t* size) {
    CALL(p_fmi3SerializedFMUStateSize(S->inner, FMUState, size));
}
fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[], size_t size) {
    CALL(p_fmi3SerializeFMUState(S->inner, FMUState, serializedState, size));
}
fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size, fmi3FMUState* FMUState) {
    CALL(p_fmi3DeserializeFMUState(S->inner, serializedState, size, FMUState));
}
fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    CALL(p_fmi3GetDirectionalDerivative(S->inner, unknowns, nUnknowns, knowns, nKnowns, seed, nSeed, sensitivity, nSensitivity));
}
fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    CALL(p_fmi3GetAdjointDerivative(S->inner, unknowns, nUnknowns, knowns, nKnowns, seed, nSeed, sensitivity, nSensitivity));
}
fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    CALL(p_fmi3EnterConfigurationMode(S->inner));
}
fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    CALL(p_fmi3ExitConfigurationMode(S->inner));
}
fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[]) {
    CALL(p_fmi3GetIntervalDecimal(S->inner, valueReferences, nValueReferences, intervals, qualifiers));
}
fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[]) {
    CALL(p_fmi3GetIntervalFraction(S->inner, valueReferences, nValueReferences, counters, resolutions, qualifiers));
}
fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Float64 shifts[]) {
    CALL(p_fmi3GetShiftDecimal(S->inner, valueReferences, nValueReferences, shifts));
}
fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    CALL(p_fmi3GetShiftFraction(S->inner, valueReferences, nValueReferences, counters, resolutions));
}
fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Float64 intervals[]) {
    CALL(p_fmi3SetIntervalDecimal(S->inner, valueReferences, nValueReferences, intervals));
}
fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    CALL(p_fmi3SetIntervalFraction(S->inner, valueReferences, nValueReferences, counters, resolutions));
}
fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Float64 shifts[]) {
    CALL(p_fmi3SetShiftDecimal(S->inner, valueReferences, nValueReferences, shifts));
}
fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    CALL(p_fmi3SetShiftFraction(S->inner, valueReferences, nValueReferences, counters, resolutions));
}
fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    CALL(p_fmi3EvaluateDiscreteStates(S->inner));
}
fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean* discreteStatesNeedUpdate, fmi3Boolean* terminateSimulation, fmi3Boolean* nominalsOfContinuousStatesChanged, fmi3Boolean* valuesOfContinuousStatesChanged, fmi3Boolean* nextEventTimeDefined, fmi3Float64* nextEventTime) {
    CALL(p_fmi3UpdateDiscreteStates(S->inner, discreteStatesNeedUpdate, terminateSimulation, nominalsOfContinuousStatesChanged, valuesOfContinuousStatesChanged, nextEventTimeDefined, nextEventTime));
}
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    CALL(p_fmi3EnterContinuousTimeMode(S->inner));
}
fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean* enterEventMode, fmi3Boolean* terminateSimulation) {
    CALL(p_fmi3CompletedIntegratorStep(S->inner, noSetFMUStatePriorToCurrentPoint, enterEventMode, terminateSimulation));
}
fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    CALL(p_fmi3SetTime(S->inner, time));
}
fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[], size_t nContinuousStates) {
    CALL(p_fmi3SetContinuousStates(S->inner, continuousStates, nContinuousStates));
}
fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[], size_t nContinuousStates) {
    CALL(p_fmi3GetContinuousStateDerivatives(S->inner, derivatives, nContinuousStates));
}
fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators) {
    CALL(p_fmi3GetEventIndicators(S->inner, eventIndicators, nEventIndicators));
}
fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates) {
    CALL(p_fmi3GetContinuousStates(S->inner, continuousStates, nContinuousStates));
}
fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t nContinuousStates) {
    CALL(p_fmi3GetNominalsOfContinuousStates(S->inner, nominals, nContinuousStates));
}
fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t* nEventIndicators) {
    CALL(p_fmi3GetNumberOfEventIndicators(S->inner, nEventIndicators));
}
fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t* nContinuousStates) {
    CALL(p_fmi3GetNumberOfContinuousStates(S->inner, nContinuousStates));
}
fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    CALL(p_fmi3EnterStepMode(S->inner));
}
fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues) {
    CALL(p_fmi3GetOutputDerivatives(S->inner, valueReferences, nValueReferences, orders, values, nValues));
}
fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint, fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean* eventHandlingNeeded, fmi3Boolean* terminateSimulation, fmi3Boolean* earlyReturn, fmi3Float64* lastSuccessfulTime) {
    CALL(p_fmi3DoStep(S->inner, currentCommunicationPoint, communicationStepSize, noSetFMUStatePriorToCurrentPoint, eventHandlingNeeded, terminateSimulation, earlyReturn, lastSuccessfulTime));
}
fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference, fmi3Float64 activationTime) {
    CALL(p_fmi3ActivateModelPartition(S->inner, clockReference, activationTime));
}
