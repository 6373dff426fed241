/*
 * FMI 2.0 co-simulation functions of every native FMU, over the narrow model interface of
 * model.h (one model is compiled in beside this file).
 *
 * The same contract as the pythonfmu FMUs of the same model: refused calls (a non-finite input or
 * step, a fixed parameter after initialization, a gain out of range, an invalid restored state,
 * a bad value reference, a call in the wrong mode) log a message naming the variable or the call
 * and return fmi2Error; nothing changes, and the instance stays usable (FMI 2.0 also allows
 * fmi2Reset or restoring a saved state). Only an injected fault of the fault-injection plant
 * returns fmi2Fatal. No global mutable state: every instance is one allocation.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "model.h"

/* An FMU state, in memory and serialized: a header telling whose state it is, and the ModelState. */
#define STATE_MAGIC "DIPOLEF2"
typedef struct {
    char magic[8];
    char guid[48];
    ModelState s;
} StoredState;

typedef struct {
    char *instance_name;
    fmi2CallbackFunctions callbacks;
    int logging_on;
    int fatal; /* an fmi2Fatal was returned: no call is accepted but fmi2FreeInstance */
    ModelState s;
} Instance;

static const char *MODE_NAMES[] = {"instantiated", "initialization mode", "step mode", "terminated"};
static const char *CATEGORIES[] = {"logAll", "logStatusWarning", "logStatusDiscard", "logStatusError",
                                   "logStatusFatal", "logAll"};

/* -- shared helpers of the models ------------------------------------------------------------ */
const char *format_real(char buf[32], double value) {
    /* Python's repr: the fewest significant digits that read back as the same double, positional
       for decimal exponents in [-4, 16), else scientific; "1.0", not "1" */
    int digits, exponent;
    if (isnan(value)) return strcpy(buf, "nan");
    if (isinf(value)) return strcpy(buf, value > 0 ? "inf" : "-inf");
    for (digits = 1; digits < 17; digits++) {
        snprintf(buf, 32, "%.*e", digits - 1, value);
        if (strtod(buf, NULL) == value) break;
    }
    snprintf(buf, 32, "%.*e", digits - 1, value);
    exponent = atoi(strchr(buf, 'e') + 1);
    if (exponent >= -4 && exponent < 16) { /* else %e is already repr's form: 1.5e-05, 1e+16 */
        snprintf(buf, 32, "%.*f", digits - 1 - exponent > 0 ? digits - 1 - exponent : 0, value);
        if (!strchr(buf, '.')) strcat(buf, ".0");
    }
    return buf;
}

void add_problem(Problems *p, unsigned long names, const char *format, ...) {
    va_list ap;
    if (p->count >= MAX_PROBLEMS) return;
    p->item[p->count].names = names;
    va_start(ap, format);
    vsnprintf(p->item[p->count].text, sizeof p->item[p->count].text, format, ap);
    va_end(ap);
    p->count++;
}

void require_positive(Problems *p, const ModelState *s, int vr) {
    char v[32];
    double value = s->real[vr];
    if (!(isfinite(value) && value > 0.0))
        add_problem(p, BIT(vr), "parameter %s = %s must be a finite number > 0", model_variables[vr].name,
                    format_real(v, value));
}

void require_finite(Problems *p, const ModelState *s, int vr) {
    char v[32];
    if (!isfinite(s->real[vr]))
        add_problem(p, BIT(vr), "parameter %s = %s must be finite", model_variables[vr].name,
                    format_real(v, s->real[vr]));
}

/* the problems joined by "; " (only those whose names are exactly `only`, unless only is 0) */
static int join_problems(const Problems *p, unsigned long only, const char *prefix, char *out, size_t size) {
    int i, n = 0;
    size_t used = strlen(out);
    for (i = 0; i < p->count; i++) {
        if (only && p->item[i].names != only) continue;
        used += (size_t)snprintf(out + (used < size ? used : size - 1), used < size ? size - used : 1, "%s%s%s",
                                 n ? "; " : "", prefix, p->item[i].text);
        n++;
    }
    return n;
}

/* -- logging and refusals -------------------------------------------------------------------- */
static void log_message(Instance *c, fmi2Status status, const char *format, ...) {
    char buf[4096];
    int n;
    va_list ap;
    if (!c->callbacks.logger || (status == fmi2OK && !c->logging_on)) return;
    n = snprintf(buf, sizeof buf, "%s: ", MODEL_NAME);
    va_start(ap, format);
    vsnprintf(buf + n, sizeof buf - (size_t)n, format, ap);
    va_end(ap);
    c->callbacks.logger(c->callbacks.componentEnvironment, c->instance_name, status,
                        CATEGORIES[status <= fmi2Fatal ? status : 0], "%s", buf);
}

#define REFUSE(c, ...) (log_message((c), fmi2Error, __VA_ARGS__), fmi2Error)

/* the instance, or NULL (after fmi2Fatal, logged) */
static Instance *usable(fmi2Component component, const char *call) {
    Instance *c = (Instance *)component;
    if (!c) return NULL;
    if (c->fatal) {
        log_message(c, fmi2Error, "%s: the instance is unusable after fmi2Fatal (only fmi2FreeInstance is allowed)",
                    call);
        return NULL;
    }
    return c;
}

#define USABLE(call) Instance *c = usable(component, call); if (!c) return fmi2Error

static fmi2Status wrong_mode(Instance *c, const char *call) {
    return REFUSE(c, "%s: not allowed in %s", call, MODE_NAMES[c->s.mode]);
}

/* -- life cycle ------------------------------------------------------------------------------ */
static void reset_state(ModelState *s) {
    int vr;
    memset(s, 0, sizeof *s);
    for (vr = 0; vr < N_VARIABLES; vr++) {
        if (model_variables[vr].type == TYPE_REAL) s->real[vr] = model_variables[vr].start;
        else s->integer[vr] = (fmi2Integer)model_variables[vr].start;
    }
    s->integer[VR_error_reporting] = 1; /* refused calls are reported as fmi2Error */
    s->mode = MODE_INSTANTIATED;
    model_reset(s);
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
    Instance probe, *c;
    const char *name = instanceName ? instanceName : "";
    (void)fmuResourceLocation;
    (void)visible;
    memset(&probe, 0, sizeof probe);
    probe.instance_name = (char *)name;
    if (functions) probe.callbacks = *functions;
    if (fmuType != fmi2CoSimulation) {
        log_message(&probe, fmi2Error, "fmi2Instantiate: this FMU implements co-simulation only");
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, MODEL_GUID) != 0) {
        log_message(&probe, fmi2Error, "fmi2Instantiate refused: the GUID does not match this FMU's "
                    "modelDescription.xml (GUID given: %s, this binary's: %s)", fmuGUID ? fmuGUID : "none", MODEL_GUID);
        return NULL;
    }
    c = (Instance *)calloc(1, sizeof *c);
    if (c) c->instance_name = (char *)malloc(strlen(name) + 1);
    if (!c || !c->instance_name) {
        free(c);
        log_message(&probe, fmi2Error, "fmi2Instantiate: out of memory");
        return NULL;
    }
    strcpy(c->instance_name, name);
    c->callbacks = probe.callbacks;
    c->logging_on = loggingOn ? 1 : 0;
    reset_state(&c->s);
    return c;
}

void fmi2FreeInstance(fmi2Component component) {
    Instance *c = (Instance *)component;
    if (!c) return;
    free(c->instance_name);
    free(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component component, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    USABLE("fmi2SetupExperiment");
    (void)toleranceDefined; (void)tolerance; (void)startTime; (void)stopTimeDefined; (void)stopTime;
    if (c->s.mode != MODE_INSTANTIATED) return wrong_mode(c, "fmi2SetupExperiment");
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component component) {
    USABLE("fmi2EnterInitializationMode");
    if (c->s.mode != MODE_INSTANTIATED) return wrong_mode(c, "fmi2EnterInitializationMode");
    c->s.mode = MODE_INITIALIZATION;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component component) {
    Problems problems;
    char message[4096] = "";
    USABLE("fmi2ExitInitializationMode");
    if (c->s.mode != MODE_INITIALIZATION) return wrong_mode(c, "fmi2ExitInitializationMode");
    problems.count = 0;
    model_parameter_problems(&c->s, &problems);
    if (join_problems(&problems, 0, "", message, sizeof message)) return REFUSE(c, "%s", message);
    c->s.mode = MODE_STEP;
    c->s.parameters_unchecked = 0;
    /* outputs read in initialization mode are not committed: the importer may set the inputs
       after it, and doStep decides on those */
    c->s.internal.has_pending = 0;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component component) {
    USABLE("fmi2Terminate");
    if (c->s.mode != MODE_INITIALIZATION && c->s.mode != MODE_STEP) return wrong_mode(c, "fmi2Terminate");
    c->s.mode = MODE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component component) {
    USABLE("fmi2Reset");
    reset_state(&c->s);
    return fmi2OK;
}

/* -- values ---------------------------------------------------------------------------------- */
static const char *TYPE_NAMES[] = {"Real", "Integer"};

/* 1 if vr names a variable of the type `want` ("Real", "Integer", "Boolean", "String"), else refused */
static int check_reference(Instance *c, const char *call, fmi2ValueReference vr, const char *want) {
    const char *what = vr < N_VARIABLES ? TYPE_NAMES[model_variables[vr].type] : "no variable";
    /* Real, Integer, Boolean and String differ in their first letter (no strcmp on every value) */
    if (vr < N_VARIABLES && what[0] == want[0]) return 1;
    if (vr < N_VARIABLES)
        log_message(c, fmi2Error, "%s: value reference %u is %s (%s), not %s", call, (unsigned)vr, what,
                    model_variables[vr].name, want);
    else
        log_message(c, fmi2Error, "%s: value reference %u is %s, not %s", call, (unsigned)vr, what, want);
    return 0;
}

static int reads_an_output(const fmi2ValueReference vr[], size_t nvr) {
    size_t i;
    for (i = 0; i < nvr; i++)
        if (vr[i] < N_VARIABLES && model_variables[vr[i]].causality == CAUSALITY_OUTPUT) return 1;
    return 0;
}

static fmi2Status get_values(Instance *c, const char *call, const char *type, const fmi2ValueReference vr[],
                             size_t nvr, fmi2Real *real, fmi2Integer *integer) {
    fmi2Real out_real[N_VARIABLES];
    fmi2Integer out_integer[N_VARIABLES];
    fmi2Status status = fmi2OK;
    size_t i;
    if (nvr && (!vr || (!real && !integer))) return REFUSE(c, "%s: null pointer for %u values", call, (unsigned)nvr);
    if (reads_an_output(vr, nvr)) model_outputs(&c->s, out_real, out_integer);
    for (i = 0; i < nvr; i++) {
        fmi2ValueReference r = vr[i];
        int output;
        if (!check_reference(c, call, r, type)) {
            status = fmi2Error;
            continue;
        }
        output = model_variables[r].causality == CAUSALITY_OUTPUT;
        if (real) real[i] = output ? out_real[r] : c->s.real[r];
        else integer[i] = output ? out_integer[r] : c->s.integer[r];
    }
    return status;
}

/* set one variable, as the pythonfmu FMUs' FmuModel.set */
static fmi2Status set_value(Instance *c, fmi2ValueReference vr, double value) {
    const VariableInfo *var = &model_variables[vr];
    ModelState *s = &c->s;
    char v[32], old_text[32];
    double old = var->type == TYPE_REAL ? s->real[vr] : (double)s->integer[vr];
    if (var->causality == CAUSALITY_OUTPUT) return REFUSE(c, "output %s cannot be set", var->name);
    if (var->causality == CAUSALITY_LOCAL) return REFUSE(c, "local variable %s cannot be set", var->name);
    if (s->mode == MODE_TERMINATED) return REFUSE(c, "%s cannot be set after fmi2Terminate", var->name);
    if (s->mode == MODE_STEP && var->causality == CAUSALITY_PARAMETER && var->variability == VARIABILITY_FIXED)
        return REFUSE(c, "parameter %s is fixed and cannot be set after initialization", var->name);
    if (var->type == TYPE_REAL && !isfinite(value))
        return REFUSE(c, "%s %s = %s is not finite; kept %s", var->causality == CAUSALITY_INPUT ? "input" : "parameter",
                      var->name, format_real(v, value), format_real(old_text, old));
    if (var->type == TYPE_REAL) s->real[vr] = value;
    else s->integer[vr] = (fmi2Integer)value;
    model_changed(s, (int)vr);
    if (s->mode == MODE_STEP && var->causality == CAUSALITY_PARAMETER) {
        /* a value wrong by itself is refused at once; a combination (k <= 2 k1) may be completed by
           the next value of the same call, so it is checked at the next doStep */
        Problems problems;
        char message[4096] = "";
        problems.count = 0;
        model_parameter_problems(s, &problems);
        if (join_problems(&problems, BIT(vr), "", message, sizeof message)) {
            if (var->type == TYPE_REAL) s->real[vr] = old;
            else s->integer[vr] = (fmi2Integer)old;
            model_changed(s, (int)vr);
            return REFUSE(c, "%s; kept %s = %s", message, var->name,
                          var->type == TYPE_REAL ? format_real(old_text, old) : (sprintf(old_text, "%d", (int)old), old_text));
        }
        s->parameters_unchecked = 1;
    }
    return fmi2OK;
}

static fmi2Status set_values(Instance *c, const char *call, const char *type, const fmi2ValueReference vr[],
                             size_t nvr, const fmi2Real *real, const fmi2Integer *integer) {
    fmi2Status status = fmi2OK;
    size_t i;
    if (nvr && (!vr || (!real && !integer))) return REFUSE(c, "%s: null pointer for %u values", call, (unsigned)nvr);
    for (i = 0; i < nvr; i++) {
        fmi2Status one;
        if (!check_reference(c, call, vr[i], type)) {
            status = fmi2Error;
            continue;
        }
        one = set_value(c, vr[i], real ? real[i] : (double)integer[i]);
        if (one > status) status = one;
    }
    return status;
}

fmi2Status fmi2GetReal(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    USABLE("fmi2GetReal");
    return get_values(c, "fmi2GetReal", "Real", vr, nvr, value, NULL);
}

fmi2Status fmi2GetInteger(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    USABLE("fmi2GetInteger");
    return get_values(c, "fmi2GetInteger", "Integer", vr, nvr, NULL, value);
}

fmi2Status fmi2SetReal(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    USABLE("fmi2SetReal");
    return set_values(c, "fmi2SetReal", "Real", vr, nvr, value, NULL);
}

fmi2Status fmi2SetInteger(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    USABLE("fmi2SetInteger");
    return set_values(c, "fmi2SetInteger", "Integer", vr, nvr, NULL, value);
}

/* no Boolean or String variables: any value reference is refused */
static fmi2Status no_such_type(fmi2Component component, const char *call, const char *type,
                               const fmi2ValueReference vr[], size_t nvr) {
    size_t i;
    USABLE(call);
    if (nvr && !vr) return REFUSE(c, "%s: null pointer for %u values", call, (unsigned)nvr);
    for (i = 0; i < nvr; i++) check_reference(c, call, vr[i], type);
    return nvr ? fmi2Error : fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    (void)value;
    return no_such_type(component, "fmi2GetBoolean", "Boolean", vr, nvr);
}

fmi2Status fmi2GetString(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    (void)value;
    return no_such_type(component, "fmi2GetString", "String", vr, nvr);
}

fmi2Status fmi2SetBoolean(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    (void)value;
    return no_such_type(component, "fmi2SetBoolean", "Boolean", vr, nvr);
}

fmi2Status fmi2SetString(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    (void)value;
    return no_such_type(component, "fmi2SetString", "String", vr, nvr);
}

/* -- doStep ---------------------------------------------------------------------------------- */
fmi2Status fmi2DoStep(fmi2Component component, fmi2Real t, fmi2Real h, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    StepResult result;
    Problems problems;
    char message[4096] = "", tt[32], hh[32];
    fmi2Status before = fmi2OK;
    USABLE("fmi2DoStep");
    (void)noSetFMUStatePriorToCurrentPoint;
    result.status = fmi2OK;
    result.message[0] = '\0';
    model_before_step(&c->s, t, h, &result);
    if (result.status != fmi2OK) {
        log_message(c, result.status, "%s", result.message);
        if (result.status == fmi2Fatal) c->fatal = 1;
        if (result.status != fmi2Warning) return result.status;
        before = fmi2Warning; /* a warning, and the step goes on */
    }
    /* (the numbers are formatted only for a refusal: format_real costs microseconds) */
    if (c->s.mode == MODE_TERMINATED) return REFUSE(c, "doStep at t=%s after fmi2Terminate", format_real(tt, t));
    if (c->s.mode != MODE_STEP)
        return REFUSE(c, "doStep at t=%s before a successful initialization", format_real(tt, t));
    if (!(isfinite(t) && isfinite(h) && h > 0.0))
        return REFUSE(c, "doStep refused: the communication step %s at t=%s must be a finite number > 0 "
                      "(and the time finite)", format_real(hh, h), format_real(tt, t));
    if (c->s.parameters_unchecked) {
        problems.count = 0;
        model_parameter_problems(&c->s, &problems);
        if (join_problems(&problems, 0, "", message, sizeof message))
            return REFUSE(c, "doStep at t=%s refused: %s", format_real(tt, t), message);
        c->s.parameters_unchecked = 0;
    }
    result.status = fmi2OK;
    model_advance(&c->s, t, h, &result);
    if (result.status != fmi2OK) {
        log_message(c, result.status, "%s", result.message);
        return result.status;
    }
    return before;
}

fmi2Status fmi2CancelStep(fmi2Component component) {
    USABLE("fmi2CancelStep");
    return REFUSE(c, "fmi2CancelStep: doStep is never asynchronous here (canRunAsynchronuously is false)");
}

static fmi2Status not_provided(fmi2Component component, const char *call, const char *why) {
    USABLE(call);
    return REFUSE(c, "%s: %s", call, why);
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component component, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    return not_provided(component, "fmi2GetDirectionalDerivative", "not provided (providesDirectionalDerivative is false)");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    return not_provided(component, "fmi2SetRealInputDerivatives", "not provided (canInterpolateInputs is false)");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    return not_provided(component, "fmi2GetRealOutputDerivatives", "not provided (maxOutputDerivativeOrder is 0)");
}

static fmi2Status no_status(fmi2Component component, const char *call) {
    USABLE(call);
    return REFUSE(c, "%s: doStep is never asynchronous here, there is no pending status", call);
}

#define NO_STATUS(name, type)                                                     \
    fmi2Status name(fmi2Component component, const fmi2StatusKind s, type *value) { \
        (void)s;                                                                    \
        (void)value;                                                                \
        return no_status(component, #name);                                         \
    }
NO_STATUS(fmi2GetStatus, fmi2Status)
NO_STATUS(fmi2GetRealStatus, fmi2Real)
NO_STATUS(fmi2GetIntegerStatus, fmi2Integer)
NO_STATUS(fmi2GetBooleanStatus, fmi2Boolean)
NO_STATUS(fmi2GetStringStatus, fmi2String)

/* -- FMU state ------------------------------------------------------------------------------- */
static void fill_stored(StoredState *st, const ModelState *s) {
    memset(st, 0, sizeof *st);
    memcpy(st->magic, STATE_MAGIC, sizeof st->magic);
    strncpy(st->guid, MODEL_GUID, sizeof st->guid - 1);
    st->s = *s;
}

static int is_ours(const StoredState *st) {
    return memcmp(st->magic, STATE_MAGIC, sizeof st->magic) == 0 && strncmp(st->guid, MODEL_GUID, sizeof st->guid) == 0;
}

/* why a state cannot be restored (empty: it can): as FmuModel.state_problems */
static void state_problems(const StoredState *st, char *out, size_t size) {
    const ModelState *s = &st->s;
    char v[32];
    int vr;
    size_t used;
    Problems problems;
    out[0] = '\0';
    if (!is_ours(st)) {
        snprintf(out, size, "not a state of %s (it is of another FMU or build)", MODEL_NAME);
        return;
    }
    if (s->mode < MODE_INSTANTIATED || s->mode > MODE_TERMINATED || (s->parameters_unchecked & ~1)) {
        snprintf(out, size, "no valid mode (%d)", s->mode);
        return;
    }
    for (vr = 0; vr < N_VARIABLES; vr++) {
        used = strlen(out);
        if (model_variables[vr].type == TYPE_REAL && model_variables[vr].causality != CAUSALITY_OUTPUT
            && !isfinite(s->real[vr]))
            snprintf(out + used, size - used, "%s%s = %s is not a valid Real", used ? "; " : "",
                     model_variables[vr].name, format_real(v, s->real[vr]));
    }
    if (out[0]) return;
    model_internal_problems(s, out, size);
    if (out[0]) return;
    problems.count = 0;
    model_parameter_problems(s, &problems);
    join_problems(&problems, 0, "its ", out, size);
}

fmi2Status fmi2GetFMUstate(fmi2Component component, fmi2FMUstate *FMUstate) {
    StoredState *st;
    USABLE("fmi2GetFMUstate");
    if (!FMUstate) return REFUSE(c, "fmi2GetFMUstate: null pointer");
    st = *FMUstate ? (StoredState *)*FMUstate : (StoredState *)malloc(sizeof *st); /* a given state is reused */
    if (!st) return REFUSE(c, "fmi2GetFMUstate: out of memory");
    fill_stored(st, &c->s);
    *FMUstate = st;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component component, fmi2FMUstate FMUstate) {
    char problems[4096];
    USABLE("fmi2SetFMUstate");
    if (!FMUstate) return REFUSE(c, "fmi2SetFMUstate refused: null state");
    state_problems((const StoredState *)FMUstate, problems, sizeof problems);
    if (problems[0]) return REFUSE(c, "fmi2SetFMUstate refused: %s", problems);
    c->s = ((const StoredState *)FMUstate)->s;
    c->s.integer[VR_error_reporting] = 1;
    c->s.internal.fresh = 0; /* outputs are evaluated anew, not taken from the state */
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component component, fmi2FMUstate *FMUstate) {
    USABLE("fmi2FreeFMUstate");
    if (FMUstate) {
        free(*FMUstate);
        *FMUstate = NULL;
    }
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component component, fmi2FMUstate FMUstate, size_t *size) {
    USABLE("fmi2SerializedFMUstateSize");
    (void)FMUstate;
    if (!size) return REFUSE(c, "fmi2SerializedFMUstateSize: null pointer");
    *size = sizeof(StoredState);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component component, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                 size_t size) {
    USABLE("fmi2SerializeFMUstate");
    if (!FMUstate || !serializedState) return REFUSE(c, "fmi2SerializeFMUstate: null pointer");
    if (size < sizeof(StoredState))
        return REFUSE(c, "fmi2SerializeFMUstate: %u bytes given, a state needs %u", (unsigned)size,
                      (unsigned)sizeof(StoredState));
    memcpy(serializedState, FMUstate, sizeof(StoredState));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component component, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    StoredState *st;
    USABLE("fmi2DeSerializeFMUstate");
    if (!serializedState || !FMUstate) return REFUSE(c, "fmi2DeSerializeFMUstate: null pointer");
    if (size != sizeof(StoredState))
        return REFUSE(c, "fmi2DeSerializeFMUstate refused: %u bytes are no serialized state of %s (one has %u bytes)",
                      (unsigned)size, MODEL_NAME, (unsigned)sizeof(StoredState));
    st = (StoredState *)malloc(sizeof *st);
    if (!st) return REFUSE(c, "fmi2DeSerializeFMUstate: out of memory");
    memcpy(st, serializedState, sizeof *st); /* its values are checked when it is set */
    if (!is_ours(st)) {
        free(st);
        return REFUSE(c, "fmi2DeSerializeFMUstate refused: not a state of %s (it is of another FMU or build)",
                      MODEL_NAME);
    }
    if (*FMUstate) { /* a given state is reused */
        memcpy(*FMUstate, st, sizeof *st);
        free(st);
    } else {
        *FMUstate = st;
    }
    return fmi2OK;
}
