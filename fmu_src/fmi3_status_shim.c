/*
 * fmi3_status_shim: the x86_64-linux binary of a pythonfmu3 FMU (FMI 3.0); forwards the FMI 3.0
 * calls the model implements to the pythonfmu3 binary next to it (<modelIdentifier>.pythonfmu.so)
 * and answers every other call itself. The same as fmi2_status_shim.c for FMI 2.0 (read that file
 * first); the rules it keeps itself are in shim_core.h.
 *
 * pythonfmu3, a fork of pythonfmu, turns every Python exception into fmi3Fatal (cppfmu's
 * FatalError), so a pythonfmu3 FMU cannot return fmi3Error and stay usable; our models instead log
 * a message with status fmi3Error and return normally, and the shim returns fmi3Error for the call
 * that logged one. pythonfmu3 also aborts the host (std::logic_error) in every function it does not
 * implement, returns fmi3Fatal for Int64/UInt64, dereferences a null or foreign FMU state and
 * writes doStep's out-arguments unchecked: the shim refuses each of those calls with fmi3Error and
 * the native FMUs' message (the list of what is not provided is fmu_src/native/fmi3_not_provided.h,
 * shared with them), and passes only finite start times, counts that match and its own handles.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <math.h>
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
#include "shim_core.h"

static fmi3Status not_provided(fmi3Instance instance, const char *call, const char *why);
static fmi3Status no_such_type(fmi3Instance instance, const char *call, const char *type,
                               const fmi3ValueReference vr[], size_t nvr);
#include "native/fmi3_not_provided.h"

typedef struct {
    ShimCore core;
    fmi3Instance inner;
    fmi3InstanceEnvironment host_environment;
    fmi3LogMessageCallback host_log;
    fmi3Status pending;        /* worst status logged during the current call */
    fmi3Boolean host_logging;  /* the host's loggingOn: OK-status messages only then */
} Shim;

static void *lib = NULL;
static char lib_error[1024] = "";

/* the FMI 3.0 functions of the inner binary the shim calls, listed once */
#define FMI3_FUNCTIONS(X) \
    X(fmi3InstantiateCoSimulation) X(fmi3FreeInstance) X(fmi3SetDebugLogging) X(fmi3EnterInitializationMode) \
    X(fmi3ExitInitializationMode) X(fmi3Terminate) X(fmi3Reset) X(fmi3GetFloat64) X(fmi3GetInt32) \
    X(fmi3SetFloat64) X(fmi3SetInt32) X(fmi3DoStep) X(fmi3GetFMUState) X(fmi3SetFMUState) X(fmi3FreeFMUState) \
    X(fmi3SerializedFMUStateSize) X(fmi3SerializeFMUState) X(fmi3DeserializeFMUState)

#define INNER(name) static name##TYPE *p_##name = NULL;
FMI3_FUNCTIONS(INNER)

#define LOAD(name) \
    if (!(p_##name = (name##TYPE *)dlsym(handle, #name))) return #name; /* (not closed: unloading pythonfmu's binary is unsafe) */

static const char *load_inner_locked(void) {
    Dl_info info;
    char path[4096], *dot;
    void *handle;
    if (lib) return NULL;
    if (!dladdr((void *)&load_inner_locked, &info) || !info.dli_fname) return "dladdr";
    snprintf(path, sizeof path, "%s", info.dli_fname);
    dot = strrchr(path, '.');
    if (!dot || strcmp(dot, ".so")) return "own file name";
    snprintf(dot, sizeof path - (size_t)(dot - path), ".pythonfmu.so");
    handle = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!handle) { snprintf(lib_error, sizeof lib_error, "%s", dlerror()); return lib_error; }
    FMI3_FUNCTIONS(LOAD)
    shim_guard_exit(info.dli_fname, handle); /* (shim_core.h: pythonfmu's exit-time use-after-free) */
    lib = handle; /* (only once every function is there) */
    return NULL;
}

/* the inner binary, loaded at the first instantiation */
static const char *load_inner(void) { return shim_load_once(load_inner_locked); }

static const char *CATEGORIES[] = {"logAll", "logStatusWarning", "logStatusDiscard", "logStatusError",
                                   "logStatusFatal"};

static void shim_log(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    Shim *s = (Shim *)env;
    if (status > s->pending) s->pending = status;
    if (status == fmi3OK && !s->host_logging) return;
    if (s->host_log) s->host_log(s->host_environment, status, category, message ? message : "");
}

/* the shim's own messages (what it refuses itself) */
static void core_log(void *shim, int status, const char *message) {
    Shim *s = (Shim *)shim;
    if (s->host_log) s->host_log(s->host_environment, (fmi3Status)status, CATEGORIES[status], message);
}

static fmi3Status worst(Shim *s, fmi3Status st) {
    fmi3Status p = s->pending;
    s->pending = fmi3OK;
    if (st >= fmi3Fatal) s->core.inner_fatal = 1;
    if (p > st) st = p;
    return (fmi3Status)shim_status(&s->core, (int)st);
}

/* the instance (else the call returns fmi3Error: a null instance, or one after fmi3Fatal) */
#define S ((Shim *)instance)
#define USABLE(call) do { if (!instance) return fmi3Error; if (!shim_usable(&S->core, "fmi3", call)) return fmi3Error; } while (0)
#define CALL(call, expr) do { fmi3Status st_; USABLE(call); S->pending = fmi3OK; st_ = (expr); return worst(S, st_); } while (0)
#define REFUSE(...) return (fmi3Status)shim_refuse(&S->core, __VA_ARGS__)

const char *fmi3GetVersion(void) { return fmi3Version; }

static void refuse_instance(fmi3InstanceEnvironment env, fmi3LogMessageCallback log, const char *model,
                            const char *message) {
    char buf[2048];
    snprintf(buf, sizeof buf, "%s: %s", model, message);
    if (log) log(env, fmi3Error, "logStatusError", buf);
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    char message[1024];
    const char *err = load_inner(), *refusal = NULL;
    Shim *s;
    ShimInfo info;
    (void)requiredIntermediateVariables;
    if (err) {
        snprintf(message, sizeof message, "cannot load the pythonfmu3 binary: %s", err);
        refuse_instance(instanceEnvironment, logMessage, "shim", message);
        return NULL;
    }
    if (!read_shim_info(resourcePath, &info))
        refusal = "no resources/dipole_shim.txt in the resources (resourcePath wrong?)";
    else if (!instantiationToken || strcmp(info.token, instantiationToken))
        refusal = "the instantiationToken does not match this FMU's modelDescription.xml";
    else if (!script_present(resourcePath))
        refusal = "no Python script in the resources (resourcePath wrong?)";
    else if (eventModeUsed)
        refusal = "eventModeUsed, but this FMU has no event mode (hasEventMode is false)";
    else if (nRequiredIntermediateVariables)
        refusal = "intermediate variables required, but this FMU provides no intermediate update";
    if (refusal) {
        snprintf(message, sizeof message, "fmi3InstantiateCoSimulation refused: %s (given: %s)", refusal,
                 instantiationToken ? instantiationToken : "none");
        refuse_instance(instanceEnvironment, logMessage, info.model[0] ? info.model : "shim", message);
        return NULL;
    }
    s = (Shim *)calloc(1, sizeof(Shim));
    if (!s) return NULL;
    s->core.info = info;
    s->core.log = core_log;
    s->core.shim = s;
    s->host_environment = instanceEnvironment;
    s->host_log = logMessage;
    s->host_logging = loggingOn;
    /* the inner binary always logs: pythonfmu drops every message otherwise, errors included */
    s->inner = p_fmi3InstantiateCoSimulation(instanceName, instantiationToken, resourcePath, visible, fmi3True,
                                             fmi3False, earlyReturnAllowed, NULL, 0, s, shim_log, intermediateUpdate);
    if (!s->inner) { free(s); return NULL; }
    s->pending = fmi3OK;
    return s;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    ShimInfo info;
    (void)instanceName; (void)instantiationToken; (void)visible; (void)loggingOn;
    read_shim_info(resourcePath, &info);
    refuse_instance(instanceEnvironment, logMessage, info.model[0] ? info.model : "shim",
                    "fmi3InstantiateModelExchange: this FMU implements co-simulation only");
    return NULL;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    ShimInfo info;
    (void)instanceName; (void)instantiationToken; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    read_shim_info(resourcePath, &info);
    refuse_instance(instanceEnvironment, logMessage, info.model[0] ? info.model : "shim",
                    "fmi3InstantiateScheduledExecution: this FMU implements co-simulation only");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) {
    ShimHeld *h, *next;
    if (!instance) return;
    for (h = S->core.states; h; h = next) {
        next = h->next;
        if (!S->core.inner_fatal) p_fmi3FreeFMUState(S->inner, &h->inner);
        free(h);
    }
    if (!S->core.inner_fatal) p_fmi3FreeInstance(S->inner); /* else its objects are released already */
    free(S);
}

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    (void)nCategories; (void)categories;
    USABLE("fmi3SetDebugLogging");
    S->host_logging = loggingOn; /* the inner binary keeps logging everything; the shim filters */
    CALL("fmi3SetDebugLogging", p_fmi3SetDebugLogging(S->inner, fmi3True, 0, NULL));
}

fmi3Status fmi3Reset(fmi3Instance instance) { CALL("fmi3Reset", p_fmi3Reset(S->inner)); }

/* pythonfmu3 0.3.4 drops the start time: the shim hands it to the model as its one set of `time`,
   which the model takes only right after entering initialization mode */
fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    fmi3Status st;
    USABLE("fmi3EnterInitializationMode");
    if (!isfinite(startTime))
        REFUSE("fmi3EnterInitializationMode: the start time %s is not finite",
               isnan(startTime) ? "nan" : startTime > 0 ? "inf" : "-inf");
    S->pending = fmi3OK;
    st = p_fmi3EnterInitializationMode(S->inner, toleranceDefined, tolerance, startTime, stopTimeDefined, stopTime);
    if (st <= fmi3Warning && S->pending <= fmi3Warning && S->core.info.time_vr >= 0) {
        fmi3ValueReference ref = (fmi3ValueReference)S->core.info.time_vr;
        fmi3Status set = p_fmi3SetFloat64(S->inner, &ref, 1, &startTime, 1);
        if (set > st) st = set;
    }
    return worst(S, st);
}
fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    CALL("fmi3ExitInitializationMode", p_fmi3ExitInitializationMode(S->inner));
}
fmi3Status fmi3Terminate(fmi3Instance instance) { CALL("fmi3Terminate", p_fmi3Terminate(S->inner)); }

/* -- values: Float64 and Int32 go to the model, every other type has no variable -------------- */
static int values_ok(Shim *s, const char *call, const fmi3ValueReference vr[], size_t nvr, const void *values,
                     size_t nValues) {
    if (nvr && (!vr || !values)) return shim_refuse(&s->core, "%s: null pointer for %u values", call, (unsigned)nvr), 0;
    if (nvr != nValues)
        return shim_refuse(&s->core, "%s: %u values for %u value references (every variable is a scalar)", call,
                           (unsigned)nValues, (unsigned)nvr), 0;
    return 1;
}

#define FORWARDED(name, T, qualifier)                                                                          \
    fmi3Status name(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, \
                    qualifier T values[], size_t nValues) {                                                    \
        USABLE(#name);                                                                                          \
        if (!values_ok(S, #name, valueReferences, nValueReferences, values, nValues)) return fmi3Error;         \
        CALL(#name, p_##name(S->inner, valueReferences, nValueReferences, values, nValues));                    \
    }
FORWARDED(fmi3GetFloat64, fmi3Float64, )
FORWARDED(fmi3GetInt32, fmi3Int32, )
FORWARDED(fmi3SetFloat64, fmi3Float64, const)
FORWARDED(fmi3SetInt32, fmi3Int32, const)

/* (fmi3_not_provided.h defines their get and set over this) */
static fmi3Status no_such_type(fmi3Instance instance, const char *call, const char *type,
                               const fmi3ValueReference vr[], size_t nvr) {
    USABLE(call);
    return (fmi3Status)shim_no_such_type(&S->core, call, type, vr, nvr);
}

/* -- doStep: pythonfmu3 writes the out-arguments unchecked, the shim gives it its own ---------- */
fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint, fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    fmi3Boolean event = fmi3False, terminate = fmi3False, early = fmi3False;
    fmi3Float64 last = currentCommunicationPoint;
    fmi3Status st;
    USABLE("fmi3DoStep");
    S->pending = fmi3OK;
    st = worst(S, p_fmi3DoStep(S->inner, currentCommunicationPoint, communicationStepSize,
                               noSetFMUStatePriorToCurrentPoint, &event, &terminate, &early, &last));
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    if (lastSuccessfulTime)
        *lastSuccessfulTime = st <= fmi3Warning ? currentCommunicationPoint + communicationStepSize
                                                : currentCommunicationPoint;
    return st;
}

static void free_inner(void *shim, void **inner) {
    p_fmi3FreeFMUState(((Shim *)shim)->inner, (fmi3FMUState *)inner);
}

/* -- FMU states: the shim's handles around pythonfmu3's -------------------------------------- */
fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    fmi3FMUState inner = NULL;
    ShimHeld *h;
    fmi3Status st;
    USABLE("fmi3GetFMUState");
    if (!FMUState) REFUSE("fmi3GetFMUState: null pointer");
    h = *FMUState ? shim_held(&S->core, *FMUState) : NULL;
    if (*FMUState && !h) return (fmi3Status)shim_not_held(&S->core, "fmi3GetFMUState", *FMUState);
    S->pending = fmi3OK;
    st = worst(S, p_fmi3GetFMUState(S->inner, &inner));
    if (st > fmi3Warning) return st;
    if (!shim_keep(&S->core, (void **)FMUState, inner, free_inner)) REFUSE("fmi3GetFMUState: out of memory");
    return st;
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    ShimHeld *h;
    USABLE("fmi3SetFMUState");
    h = shim_held(&S->core, FMUState);
    if (!h) return (fmi3Status)shim_not_held(&S->core, "fmi3SetFMUState", FMUState);
    CALL("fmi3SetFMUState", p_fmi3SetFMUState(S->inner, h->inner));
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    ShimHeld *h;
    fmi3Status st;
    USABLE("fmi3FreeFMUState");
    if (!FMUState || !*FMUState) return fmi3OK; /* nothing to free (the standard: ignored) */
    h = shim_held(&S->core, *FMUState);
    if (!h) return (fmi3Status)shim_not_held(&S->core, "fmi3FreeFMUState", *FMUState);
    S->pending = fmi3OK;
    st = worst(S, p_fmi3FreeFMUState(S->inner, &h->inner));
    shim_release(&S->core, h);
    *FMUState = NULL;
    return st;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size) {
    ShimHeld *h;
    fmi3Status st;
    size_t inner = 0;
    USABLE("fmi3SerializedFMUStateSize");
    if (!size) REFUSE("fmi3SerializedFMUStateSize: null pointer");
    h = shim_held(&S->core, FMUState);
    if (!h) return (fmi3Status)shim_not_held(&S->core, "fmi3SerializedFMUStateSize", FMUState);
    S->pending = fmi3OK;
    st = worst(S, p_fmi3SerializedFMUStateSize(S->inner, h->inner, &inner));
    if (st <= fmi3Warning) *size = inner + sizeof(ShimStateHeader);
    return st;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[], size_t size) {
    ShimHeld *h;
    ShimStateHeader header;
    size_t inner = 0;
    fmi3Status st;
    USABLE("fmi3SerializeFMUState");
    if (!serializedState) REFUSE("fmi3SerializeFMUState: null pointer");
    h = shim_held(&S->core, FMUState);
    if (!h) return (fmi3Status)shim_not_held(&S->core, "fmi3SerializeFMUState", FMUState);
    S->pending = fmi3OK;
    st = worst(S, p_fmi3SerializedFMUStateSize(S->inner, h->inner, &inner));
    if (st > fmi3Warning) return st;
    if (size < inner + sizeof header)
        REFUSE("fmi3SerializeFMUState: %u bytes given, a state needs %u", (unsigned)size,
               (unsigned)(inner + sizeof header));
    shim_state_header(&S->core, &header, inner);
    memcpy(serializedState, &header, sizeof header);
    CALL("fmi3SerializeFMUState", p_fmi3SerializeFMUState(S->inner, h->inner, serializedState + sizeof header, inner));
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
    fmi3FMUState inner = NULL;
        fmi3Status st;
    USABLE("fmi3DeserializeFMUState");
    if (!serializedState || !FMUState) REFUSE("fmi3DeserializeFMUState: null pointer");
    if (*FMUState && !shim_held(&S->core, *FMUState))
        return (fmi3Status)shim_not_held(&S->core, "fmi3DeserializeFMUState", *FMUState);
    if (!shim_state_bytes(&S->core, "fmi3DeserializeFMUState", serializedState, size)) return fmi3Error;
    S->pending = fmi3OK;
    st = worst(S, p_fmi3DeserializeFMUState(S->inner, serializedState + sizeof(ShimStateHeader),
                                            size - sizeof(ShimStateHeader), &inner));
    if (st > fmi3Warning) return st;
    if (!shim_keep(&S->core, (void **)FMUState, inner, free_inner))
        REFUSE("fmi3DeserializeFMUState: out of memory");
    return st;
}

/* -- what this FMU does not provide: the native FMUs' list and messages ------------------------ */
static fmi3Status not_provided(fmi3Instance instance, const char *call, const char *why) {
    USABLE(call);
    REFUSE("%s: %s", call, why);
}
