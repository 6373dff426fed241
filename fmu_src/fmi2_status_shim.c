/*
 * fmi2_status_shim: the FMU's linux64 binary; forwards the FMI 2.0 co-simulation calls the model
 * implements to the pythonfmu binary next to it (<modelIdentifier>.pythonfmu.so), answers every
 * other call itself, and adds status.
 *
 * pythonfmu turns every Python exception into fmi2Fatal and destroys the Python object, so a
 * pythonfmu FMU cannot return fmi2Error and stay usable. Our models instead log a message with
 * status fmi2Error and return normally; the shim watches the messages on their way to the host's
 * logger and returns fmi2Error for the call that logged one. The inner binary is instantiated
 * with logging on (pythonfmu drops every message otherwise); messages with status OK reach the
 * host only when it asked for logging, warnings and errors always.
 *
 * pythonfmu also crashes the host on a call after fmi2Fatal, on a null or foreign FMU state, and
 * answers the status calls from its own bookkeeping: the shim keeps the rules of shim_core.h
 * (fatal, FMU states, serialized states), refuses Boolean and String values and what is not
 * provided (fmu_src/native/fmi2_not_provided.h, the native FMUs' list) with the native FMUs'
 * messages, and asks the model for the status calls (fmi2GetReal of a value reference of
 * dipole_fmu.fmu.forwarding.STATUS_QUERY, which no variable has and a host may not use).
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "shim_core.h"

static fmi2Status not_provided(fmi2Component instance, const char *call, const char *why);
#include "native/fmi2_not_provided.h"

/* fmi2GetReal of STATUS_QUERY + 4096 type + kind: the model answers the status call (forwarding.py) */
#define STATUS_QUERY 0xFFFF0000u

typedef struct {
    ShimCore core;
    fmi2Component inner;
    fmi2CallbackFunctions host;      /* the host's callbacks */
    fmi2CallbackFunctions own;       /* ours, given to the inner binary */
    char *name;
    fmi2Status pending;              /* worst status logged during the current call */
    fmi2Boolean host_logging;        /* the host's loggingOn: OK-status messages only then */
} Shim;

static void *lib = NULL;
static char lib_error[1024] = "";

/* the FMI 2.0 functions of the inner binary the shim calls, listed once */
#define FMI2_FUNCTIONS(X) \
    X(fmi2Instantiate) X(fmi2FreeInstance) X(fmi2SetDebugLogging) X(fmi2SetupExperiment) \
    X(fmi2EnterInitializationMode) X(fmi2ExitInitializationMode) X(fmi2Terminate) X(fmi2Reset) X(fmi2GetReal) \
    X(fmi2GetInteger) X(fmi2SetReal) X(fmi2SetInteger) X(fmi2GetFMUstate) X(fmi2SetFMUstate) X(fmi2FreeFMUstate) \
    X(fmi2SerializedFMUstateSize) X(fmi2SerializeFMUstate) X(fmi2DeSerializeFMUstate) X(fmi2DoStep)

#define INNER(name) static name##TYPE *p_##name = NULL;
FMI2_FUNCTIONS(INNER)

#define LOAD(name) \
    if (!(p_##name = (name##TYPE *)dlsym(handle, #name))) return #name; /* (not closed: unloading pythonfmu's binary is unsafe) */

static const char *load_inner_locked(void) {
    Dl_info info;
    char path[4096];
    void *handle;
    if (lib) return NULL;
    if (!dladdr((void *)&load_inner_locked, &info) || !info.dli_fname) return "dladdr";
    snprintf(path, sizeof path, "%s", info.dli_fname);
    char *dot = strrchr(path, '.');
    if (!dot || strcmp(dot, ".so")) return "own file name";
    snprintf(dot, sizeof path - (size_t)(dot - path), ".pythonfmu.so");
    handle = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!handle) { snprintf(lib_error, sizeof lib_error, "%s", dlerror()); return lib_error; }
    FMI2_FUNCTIONS(LOAD)
    shim_guard_exit(info.dli_fname, handle); /* (shim_core.h: pythonfmu's exit-time use-after-free) */
    lib = handle; /* (only once every function is there) */
    return NULL;
}

/* the inner binary, loaded at the first instantiation */
static const char *load_inner(void) { return shim_load_once(load_inner_locked); }

static const char *CATEGORIES[] = {"logAll", "logStatusWarning", "logStatusDiscard", "logStatusError",
                                   "logStatusFatal"};

static void shim_logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                        fmi2String category, fmi2String message, ...) {
    Shim *s = (Shim *)env;
    char buf[8192];
    va_list ap;
    (void)instance;
    va_start(ap, message);
    vsnprintf(buf, sizeof buf, message ? message : "", ap);
    va_end(ap);
    if (status > s->pending) s->pending = status;
    if (status == fmi2OK && !s->host_logging) return;
    if (s->host.logger) s->host.logger(s->host.componentEnvironment, s->name, status, category, "%s", buf);
}

/* the shim's own messages (what it refuses itself) */
static void core_log(void *shim, int status, const char *message) {
    Shim *s = (Shim *)shim;
    if (s->host.logger) s->host.logger(s->host.componentEnvironment, s->name, (fmi2Status)status, CATEGORIES[status],
                                       "%s", message);
}

static fmi2Status worst(Shim *s, fmi2Status st) {
    fmi2Status p = s->pending;
    s->pending = fmi2OK;
    if (st >= fmi2Fatal) s->core.inner_fatal = 1;
    if (p > st) st = p;
    return (fmi2Status)shim_status(&s->core, (int)st);
}

#define S ((Shim *)c)
#define USABLE(call) do { if (!c) return fmi2Error; if (!shim_usable(&S->core, "fmi2", call)) return fmi2Error; } while (0)
#define CALL(call, expr) do { USABLE(call); S->pending = fmi2OK; fmi2Status st_ = (expr); return worst(S, st_); } while (0)
#define REFUSE(...) return (fmi2Status)shim_refuse(&S->core, __VA_ARGS__)

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    const char *err = load_inner(), *refusal = NULL;
    char inner_location[4096];
    ShimInfo info;
    if (err) {
        if (functions && functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Fatal, "shim",
                              "cannot load the pythonfmu binary: %s", err);
        return NULL;
    }
    if (!functions) return NULL;  /* (the standard requires the callbacks) */
    if (!read_shim_info(fmuResourceLocation, &info))
        refusal = "no resources/dipole_shim.txt (fmuResourceLocation wrong?)";
    else if (fmuType != fmi2CoSimulation) refusal = "this FMU implements co-simulation only";
    else if (!fmuGUID || strcmp(info.token, fmuGUID)) refusal = "the GUID does not match this FMU's modelDescription.xml";
    else if (!script_present(fmuResourceLocation)) refusal = "no Python script in the resources (fmuResourceLocation wrong?)";
    else if (!inner_resource_uri(fmuResourceLocation, inner_location, sizeof inner_location))
        refusal = "fmuResourceLocation is longer than 4,096 characters";
    if (refusal) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                              "%s: fmi2Instantiate refused: %s (GUID given: %s)", info.model[0] ? info.model : "shim",
                              refusal, fmuGUID ? fmuGUID : "none");
        return NULL;
    }
    Shim *s = (Shim *)calloc(1, sizeof(Shim));
    if (!s) return NULL;
    s->core.info = info;
    s->core.log = core_log;
    s->core.shim = s;
    s->host = *functions;
    s->own = *functions;
    s->own.logger = shim_logger;
    s->own.componentEnvironment = s;
    s->name = strdup(instanceName ? instanceName : "");
    s->host_logging = loggingOn;
    /* the inner binary always logs: pythonfmu drops every message otherwise, errors included */
    s->inner = p_fmi2Instantiate(instanceName, fmuType, fmuGUID, inner_location, &s->own, visible, fmi2True);
    if (!s->inner) { free(s->name); free(s); return NULL; }
    s->pending = fmi2OK;
    return s;
}

void fmi2FreeInstance(fmi2Component c) {
    ShimHeld *h, *next;
    if (!c) return;
    for (h = S->core.states; h; h = next) {
        next = h->next;
        if (!S->core.inner_fatal) p_fmi2FreeFMUstate(S->inner, &h->inner);
        free(h);
    }
    if (!S->core.inner_fatal) p_fmi2FreeInstance(S->inner); /* else its objects are released already */
    free(S->name);
    free(S);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[]) {
    (void)n; (void)cats;
    USABLE("fmi2SetDebugLogging");
    S->host_logging = on;  /* the inner binary keeps logging everything; the shim filters */
    CALL("fmi2SetDebugLogging", p_fmi2SetDebugLogging(S->inner, fmi2True, 0, NULL));
}
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean td, fmi2Real tol, fmi2Real t0, fmi2Boolean sd, fmi2Real t1) {
    CALL("fmi2SetupExperiment", p_fmi2SetupExperiment(S->inner, td, tol, t0, sd, t1));
}
fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    CALL("fmi2EnterInitializationMode", p_fmi2EnterInitializationMode(S->inner));
}
fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    CALL("fmi2ExitInitializationMode", p_fmi2ExitInitializationMode(S->inner));
}
fmi2Status fmi2Terminate(fmi2Component c) { CALL("fmi2Terminate", p_fmi2Terminate(S->inner)); }
fmi2Status fmi2Reset(fmi2Component c) { CALL("fmi2Reset", p_fmi2Reset(S->inner)); }

/* -- values: Real and Integer go to the model, Boolean and String have no variable ------------ */
static int references_ok(Shim *s, const char *call, const fmi2ValueReference vr[], size_t n, const void *v,
                         const char *type) {
    size_t i;
    int ok = 1;
    if (n && (!vr || !v)) return shim_refuse(&s->core, "%s: null pointer for %u values", call, (unsigned)n), 0;
    for (i = 0; i < n; i++)
        if (vr[i] >= STATUS_QUERY) { /* the model's status queries are the shim's own */
            shim_bad_reference(&s->core, call, vr[i], type);
            ok = 0;
        }
    return ok;
}

#define FORWARDED(name, T, qualifier, type)                                                              \
    fmi2Status name(fmi2Component c, const fmi2ValueReference vr[], size_t n, qualifier T v[]) {         \
        USABLE(#name);                                                                                    \
        if (!references_ok(S, #name, vr, n, v, type)) return fmi2Error;                                   \
        CALL(#name, p_##name(S->inner, vr, n, v));                                                        \
    }
FORWARDED(fmi2GetReal, fmi2Real, , "Real")
FORWARDED(fmi2GetInteger, fmi2Integer, , "Integer")
FORWARDED(fmi2SetReal, fmi2Real, const, "Real")
FORWARDED(fmi2SetInteger, fmi2Integer, const, "Integer")

#define NO_SUCH_TYPE(name, type, value_type)                                                           \
    fmi2Status name(fmi2Component c, const fmi2ValueReference vr[], size_t n, value_type v[]) {         \
        (void)v;                                                                                        \
        USABLE(#name);                                                                                  \
        return (fmi2Status)shim_no_such_type(&S->core, #name, type, vr, n);                             \
    }
NO_SUCH_TYPE(fmi2GetBoolean, "Boolean", fmi2Boolean)
NO_SUCH_TYPE(fmi2GetString, "String", fmi2String)
NO_SUCH_TYPE(fmi2SetBoolean, "Boolean", const fmi2Boolean)
NO_SUCH_TYPE(fmi2SetString, "String", const fmi2String)

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_set) {
    CALL("fmi2DoStep", p_fmi2DoStep(S->inner, t, h, no_set));
}

/* -- the status calls: the model answers (type: 0 Status, 1 Real, 2 Integer, 3 Boolean, 4 String) -- */
static fmi2Status status_call(Shim *s, const char *call, int type, fmi2StatusKind kind, fmi2Real *value) {
    fmi2ValueReference vr = STATUS_QUERY + 4096u * (unsigned)type + ((unsigned)kind < 4096u ? (unsigned)kind : 4095u);
    fmi2Real answer = 0.0;
    fmi2Status st;
    s->pending = fmi2OK;
    st = worst(s, p_fmi2GetReal(s->inner, &vr, 1, &answer));
    if (st == fmi2OK && !value) return (fmi2Status)shim_refuse(&s->core, "%s: null pointer", call);
    if (st == fmi2OK) *value = answer;
    return st;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v) {
    (void)v;
    USABLE("fmi2GetStatus");
    return status_call(S, "fmi2GetStatus", 0, k, NULL);
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v) {
    USABLE("fmi2GetRealStatus");
    return status_call(S, "fmi2GetRealStatus", 1, k, v);
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v) {
    (void)v;
    USABLE("fmi2GetIntegerStatus");
    return status_call(S, "fmi2GetIntegerStatus", 2, k, NULL);
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v) {
    fmi2Real answer = 0.0;
    fmi2Status st;
    USABLE("fmi2GetBooleanStatus");
    st = status_call(S, "fmi2GetBooleanStatus", 3, k, v ? &answer : NULL);
    if (st == fmi2OK) *v = answer != 0.0 ? fmi2True : fmi2False;
    return st;
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v) {
    (void)v;
    USABLE("fmi2GetStringStatus");
    return status_call(S, "fmi2GetStringStatus", 4, k, NULL);
}

static void free_inner(void *shim, void **inner) {
    p_fmi2FreeFMUstate(((Shim *)shim)->inner, (fmi2FMUstate *)inner);
}

/* -- FMU states: the shim's handles around pythonfmu's ----------------------------------------- */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
    fmi2FMUstate inner = NULL;
    ShimHeld *h;
    fmi2Status st;
    USABLE("fmi2GetFMUstate");
    if (!state) REFUSE("fmi2GetFMUstate: null pointer");
    h = *state ? shim_held(&S->core, *state) : NULL;
    if (*state && !h) return (fmi2Status)shim_not_held(&S->core, "fmi2GetFMUstate", *state);
    S->pending = fmi2OK;
    st = worst(S, p_fmi2GetFMUstate(S->inner, &inner));
    if (st > fmi2Warning) return st;
    if (!shim_keep(&S->core, (void **)state, inner, free_inner)) REFUSE("fmi2GetFMUstate: out of memory");
    return st;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    ShimHeld *h;
    USABLE("fmi2SetFMUstate");
    h = shim_held(&S->core, state);
    if (!h) return (fmi2Status)shim_not_held(&S->core, "fmi2SetFMUstate", state);
    CALL("fmi2SetFMUstate", p_fmi2SetFMUstate(S->inner, h->inner));
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) {
    ShimHeld *h;
    fmi2Status st;
    USABLE("fmi2FreeFMUstate");
    if (!state || !*state) return fmi2OK; /* nothing to free (the standard: ignored) */
    h = shim_held(&S->core, *state);
    if (!h) return (fmi2Status)shim_not_held(&S->core, "fmi2FreeFMUstate", *state);
    S->pending = fmi2OK;
    st = worst(S, p_fmi2FreeFMUstate(S->inner, &h->inner));
    shim_release(&S->core, h);
    *state = NULL;
    return st;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size) {
    ShimHeld *h;
    fmi2Status st;
    size_t inner = 0;
    USABLE("fmi2SerializedFMUstateSize");
    if (!size) REFUSE("fmi2SerializedFMUstateSize: null pointer");
    h = shim_held(&S->core, state);
    if (!h) return (fmi2Status)shim_not_held(&S->core, "fmi2SerializedFMUstateSize", state);
    S->pending = fmi2OK;
    st = worst(S, p_fmi2SerializedFMUstateSize(S->inner, h->inner, &inner));
    if (st <= fmi2Warning) *size = inner + sizeof(ShimStateHeader);
    return st;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size) {
    ShimHeld *h;
    ShimStateHeader header;
    size_t inner = 0;
    fmi2Status st;
    USABLE("fmi2SerializeFMUstate");
    if (!bytes) REFUSE("fmi2SerializeFMUstate: null pointer");
    h = shim_held(&S->core, state);
    if (!h) return (fmi2Status)shim_not_held(&S->core, "fmi2SerializeFMUstate", state);
    S->pending = fmi2OK;
    st = worst(S, p_fmi2SerializedFMUstateSize(S->inner, h->inner, &inner));
    if (st > fmi2Warning) return st;
    if (size < inner + sizeof header)
        REFUSE("fmi2SerializeFMUstate: %u bytes given, a state needs %u", (unsigned)size, (unsigned)(inner + sizeof header));
    shim_state_header(&S->core, &header, inner);
    memcpy(bytes, &header, sizeof header);
    CALL("fmi2SerializeFMUstate", p_fmi2SerializeFMUstate(S->inner, h->inner, bytes + sizeof header, inner));
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate *state) {
    fmi2FMUstate inner = NULL;
    fmi2Status st;
    USABLE("fmi2DeSerializeFMUstate");
    if (!bytes || !state) REFUSE("fmi2DeSerializeFMUstate: null pointer");
    if (*state && !shim_held(&S->core, *state))
        return (fmi2Status)shim_not_held(&S->core, "fmi2DeSerializeFMUstate", *state);
    if (!shim_state_bytes(&S->core, "fmi2DeSerializeFMUstate", (const unsigned char *)bytes, size)) return fmi2Error;
    S->pending = fmi2OK;
    st = worst(S, p_fmi2DeSerializeFMUstate(S->inner, bytes + sizeof(ShimStateHeader), size - sizeof(ShimStateHeader),
                                            &inner));
    if (st > fmi2Warning) return st;
    if (!shim_keep(&S->core, (void **)state, inner, free_inner))
        REFUSE("fmi2DeSerializeFMUstate: out of memory");
    return st;
}

/* -- what this FMU does not provide: the native FMUs' list and messages ------------------------ */
static fmi2Status not_provided(fmi2Component c, const char *call, const char *why) {
    USABLE(call);
    REFUSE("%s: %s", call, why);
}

