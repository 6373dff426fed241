/*
 * fmi2_status_shim: the FMU's linux64 binary; forwards every FMI 2.0 co-simulation call to the
 * pythonfmu binary next to it (<modelIdentifier>.pythonfmu.so) and adds one thing: status.
 *
 * pythonfmu turns every Python exception into fmi2Fatal and destroys the Python object, so a
 * pythonfmu FMU cannot return fmi2Error and stay usable. Our models instead log a message with
 * status fmi2Error and return normally; the shim watches the messages on their way to the
 * host's logger and returns fmi2Error for the call that logged one. At instantiation it tells
 * the model that it is there (an Integer variable whose value reference is in
 * resources/dipole_shim.txt), so that without the shim (another platform) the model raises
 * instead of failing silently. The inner binary is instantiated with logging on (pythonfmu
 * drops every message otherwise); messages with status OK reach the host only when it asked
 * for logging, warnings and errors always.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "shim_resources.h"

typedef struct {
    fmi2Component inner;
    fmi2CallbackFunctions host;      /* the host's callbacks */
    fmi2CallbackFunctions own;       /* ours, given to the inner binary */
    char *name;
    fmi2Status pending;              /* worst status logged during the current call */
    fmi2Boolean host_logging;        /* the host's loggingOn: OK-status messages only then */
    long reporting_vr;        /* value reference of "error_reporting", or -1 */
} Shim;

static void *lib = NULL;
static char lib_error[1024] = "";

/* every FMI 2.0 co-simulation function, listed once */
#define FMI2_FUNCTIONS(X) \
    X(fmi2GetTypesPlatform) X(fmi2GetVersion) X(fmi2SetDebugLogging) X(fmi2Instantiate) X(fmi2FreeInstance) \
    X(fmi2SetupExperiment) X(fmi2EnterInitializationMode) X(fmi2ExitInitializationMode) X(fmi2Terminate) \
    X(fmi2Reset) X(fmi2GetReal) X(fmi2GetInteger) X(fmi2GetBoolean) X(fmi2GetString) X(fmi2SetReal) \
    X(fmi2SetInteger) X(fmi2SetBoolean) X(fmi2SetString) X(fmi2GetFMUstate) X(fmi2SetFMUstate) \
    X(fmi2FreeFMUstate) X(fmi2SerializedFMUstateSize) X(fmi2SerializeFMUstate) X(fmi2DeSerializeFMUstate) \
    X(fmi2GetDirectionalDerivative) X(fmi2SetRealInputDerivatives) X(fmi2GetRealOutputDerivatives) \
    X(fmi2DoStep) X(fmi2CancelStep) X(fmi2GetStatus) X(fmi2GetRealStatus) X(fmi2GetIntegerStatus) \
    X(fmi2GetBooleanStatus) X(fmi2GetStringStatus)

#define INNER(name) static name##TYPE *p_##name = NULL;
FMI2_FUNCTIONS(INNER)

#define LOAD(name) p_##name = (name##TYPE *)dlsym(lib, #name); if (!p_##name) return #name;

static const char *load_inner(void) {
    Dl_info info;
    char path[4096];
    if (lib) return NULL;
    if (!dladdr((void *)&load_inner, &info) || !info.dli_fname) return "dladdr";
    snprintf(path, sizeof path, "%s", info.dli_fname);
    char *dot = strrchr(path, '.');
    if (!dot || strcmp(dot, ".so")) return "own file name";
    snprintf(dot, sizeof path - (size_t)(dot - path), ".pythonfmu.so");
    lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) { snprintf(lib_error, sizeof lib_error, "%s", dlerror()); return lib_error; }
    FMI2_FUNCTIONS(LOAD)
    return NULL;
}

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

/* tell the model that refusals are reported as fmi2Error (at instantiation, and again after
   fmi2Reset, which makes pythonfmu create a fresh model with the variable back at 0) */
static void enable_reporting(Shim *s) {
    if (s->reporting_vr < 0) return;
    fmi2ValueReference ref = (fmi2ValueReference)s->reporting_vr;
    fmi2Integer on = 1;
    p_fmi2SetInteger(s->inner, &ref, 1, &on);
}

static fmi2Status worst(Shim *s, fmi2Status st) {
    fmi2Status p = s->pending;
    s->pending = fmi2OK;
    return st > p ? st : p;
}

#define S ((Shim *)c)
#define CALL(expr) do { S->pending = fmi2OK; fmi2Status st_ = (expr); return worst(S, st_); } while (0)

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    const char *err = load_inner();
    if (err) {
        if (functions && functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Fatal, "shim",
                              "cannot load the pythonfmu binary: %s", err);
        return NULL;
    }
    char guid[128];
    long unused, vr = read_shim_info(fmuResourceLocation, guid, sizeof guid, &unused);
    const char *refusal = NULL;
    if (guid[0] && (!fmuGUID || strcmp(guid, fmuGUID))) refusal = "the GUID does not match this FMU's modelDescription.xml";
    else if (!script_present(fmuResourceLocation)) refusal = "no Python script in the resources (fmuResourceLocation wrong?)";
    if (refusal) {
        if (functions && functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "shim",
                              "fmi2Instantiate refused: %s (GUID given: %s)", refusal, fmuGUID ? fmuGUID : "none");
        return NULL;
    }
    Shim *s = (Shim *)calloc(1, sizeof(Shim));
    if (!s) return NULL;
    s->host = *functions;
    s->own = *functions;
    s->own.logger = shim_logger;
    s->own.componentEnvironment = s;
    s->name = strdup(instanceName ? instanceName : "");
    s->host_logging = loggingOn;
    /* the inner binary always logs: pythonfmu drops every message otherwise, errors included */
    s->inner = p_fmi2Instantiate(instanceName, fmuType, fmuGUID, fmuResourceLocation, &s->own, visible, fmi2True);
    if (!s->inner) { free(s->name); free(s); return NULL; }
    s->reporting_vr = vr;
    enable_reporting(s);
    s->pending = fmi2OK;
    return s;
}

void fmi2FreeInstance(fmi2Component c) {
    if (!c) return;
    p_fmi2FreeInstance(S->inner);
    free(S->name);
    free(S);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[]) {
    (void)n; (void)cats;
    S->host_logging = on;  /* the inner binary keeps logging everything; the shim filters */
    CALL(p_fmi2SetDebugLogging(S->inner, fmi2True, 0, NULL));
}
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean td, fmi2Real tol, fmi2Real t0, fmi2Boolean sd, fmi2Real t1) {
    CALL(p_fmi2SetupExperiment(S->inner, td, tol, t0, sd, t1));
}
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { CALL(p_fmi2EnterInitializationMode(S->inner)); }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { CALL(p_fmi2ExitInitializationMode(S->inner)); }
fmi2Status fmi2Terminate(fmi2Component c) { CALL(p_fmi2Terminate(S->inner)); }
fmi2Status fmi2Reset(fmi2Component c) {
    S->pending = fmi2OK;
    fmi2Status st = p_fmi2Reset(S->inner);
    if (st <= fmi2Warning) enable_reporting(S);
    return worst(S, st);
}
fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) { CALL(p_fmi2GetReal(S->inner, vr, n, v)); }
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) { CALL(p_fmi2GetInteger(S->inner, vr, n, v)); }
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) { CALL(p_fmi2GetBoolean(S->inner, vr, n, v)); }
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) { CALL(p_fmi2GetString(S->inner, vr, n, v)); }
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) { CALL(p_fmi2SetReal(S->inner, vr, n, v)); }
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) { CALL(p_fmi2SetInteger(S->inner, vr, n, v)); }
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) { CALL(p_fmi2SetBoolean(S->inner, vr, n, v)); }
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) { CALL(p_fmi2SetString(S->inner, vr, n, v)); }
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *st) { CALL(p_fmi2GetFMUstate(S->inner, st)); }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate st) { CALL(p_fmi2SetFMUstate(S->inner, st)); }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *st) { CALL(p_fmi2FreeFMUstate(S->inner, st)); }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate st, size_t *size) { CALL(p_fmi2SerializedFMUstateSize(S->inner, st, size)); }
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate st, fmi2Byte b[], size_t size) { CALL(p_fmi2SerializeFMUstate(S->inner, st, b, size)); }
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t size, fmi2FMUstate *st) { CALL(p_fmi2DeSerializeFMUstate(S->inner, b, size, st)); }
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu, const fmi2ValueReference z[],
                                        size_t nz, const fmi2Real dz[], fmi2Real du[]) {
    CALL(p_fmi2GetDirectionalDerivative(S->inner, u, nu, z, nz, dz, du));
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer o[], const fmi2Real v[]) {
    CALL(p_fmi2SetRealInputDerivatives(S->inner, vr, n, o, v));
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer o[], fmi2Real v[]) {
    CALL(p_fmi2GetRealOutputDerivatives(S->inner, vr, n, o, v));
}
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_set) { CALL(p_fmi2DoStep(S->inner, t, h, no_set)); }
fmi2Status fmi2CancelStep(fmi2Component c) { CALL(p_fmi2CancelStep(S->inner)); }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v) { CALL(p_fmi2GetStatus(S->inner, k, v)); }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v) { CALL(p_fmi2GetRealStatus(S->inner, k, v)); }
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v) { CALL(p_fmi2GetIntegerStatus(S->inner, k, v)); }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v) { CALL(p_fmi2GetBooleanStatus(S->inner, k, v)); }
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v) { CALL(p_fmi2GetStringStatus(S->inner, k, v)); }
