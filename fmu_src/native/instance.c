/*
 * The FMI layer of every native FMU (co-simulation and Model Exchange), for both FMI versions (instance.h): the FMI modes,
 * values by value reference, refusals, doStep and the FMU state over the model interface of
 * model.h. The FMI layers (fmi2_functions.c, fmi3_functions.c) name the calls and convert the types.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "instance.h"

/* An FMU state, in memory and serialized: a header telling whose state it is, and the ModelState. */
#define STATE_MAGIC "DIPOLEST"
typedef struct {
    char magic[8];
    char guid[48];
    ModelState s;
} StoredState;

/* An FMU state an instance handed out: in its list until freed (a handle is &held->stored) */
typedef struct Held {
    struct Held *next;
    StoredState stored;
} Held;

static const char *MODE_NAMES[] = {"instantiated", "initialization mode", "step mode", "terminated", "event mode",
                                    "continuous-time mode"};
static const char *CATEGORIES[] = {"logAll", "logStatusWarning", "logStatusDiscard", "logStatusError",
                                   "logStatusFatal"};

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

const char *format_size(char buf[24], size_t value) {
    char digits[24];
    int n = 0, i;
    do digits[n++] = (char)('0' + (int)(value % 10)); while ((value /= 10) != 0);
    for (i = 0; i < n; i++) buf[i] = digits[n - 1 - i];
    buf[n] = '\0';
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

void require_positive(Problems *p, const ModelState *s, int index) {
    char v[32];
    double value = s->real[index];
    if (!(isfinite(value) && value > 0.0))
        add_problem(p, BIT(index), "parameter %s = %s must be a finite number > 0", model_variables[index].name,
                    format_real(v, value));
}

void require_finite(Problems *p, const ModelState *s, int index) {
    char v[32];
    if (!isfinite(s->real[index]))
        add_problem(p, BIT(index), "parameter %s = %s must be finite", model_variables[index].name,
                    format_real(v, s->real[index]));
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
static void vlog(Instance *c, Status status, const char *format, va_list ap) {
    char buf[4096];
    int n;
    if (!c->log || (status == STATUS_OK && !c->logging_on)) return;
    n = snprintf(buf, sizeof buf, "%s: ", MODEL_NAME);
    vsnprintf(buf + n, sizeof buf - (size_t)n, format, ap);
    c->log(c, status, CATEGORIES[status <= STATUS_FATAL ? status : 0], buf);
}

void log_message(Instance *c, Status status, const char *format, ...) {
    va_list ap;
    va_start(ap, format);
    vlog(c, status, format, ap);
    va_end(ap);
}

Status refuse(Instance *c, const char *format, ...) {
    va_list ap;
    va_start(ap, format);
    vlog(c, STATUS_ERROR, format, ap);
    va_end(ap);
    return STATUS_ERROR;
}

Instance *usable(void *component, const char *call) {
    Instance *c = (Instance *)component;
    if (!c) return NULL;
    if (c->fatal) {
        log_message(c, STATUS_ERROR, "%s: the instance is unusable after %sFatal (only %sFreeInstance is allowed)",
                    call, c->fmi, c->fmi);
        return NULL;
    }
    return c;
}

#define MODE_BIT(mode) (1u << (mode))
#define ANY_MODE ((1u << (LAST_MODE + 1)) - 1u)
#define EVENT MODE_BIT(MODE_EVENT)
#define CONTINUOUS MODE_BIT(MODE_CONTINUOUS_TIME)

int instance_allows(Instance *c, Call call, const char *name) {
    static const unsigned masks[] = {
        MODE_BIT(MODE_INSTANTIATED),                        /* setup experiment */
        MODE_BIT(MODE_INSTANTIATED),                        /* enter initialization */
        MODE_BIT(MODE_INITIALIZATION),                      /* exit initialization */
        MODE_BIT(MODE_STEP) | EVENT | CONTINUOUS,           /* terminate */
        ANY_MODE,                                           /* get (FMI 3.0; FMI 2.0 not when instantiated) */
        MODE_BIT(MODE_STEP) | MODE_BIT(MODE_TERMINATED),    /* status (FMI 2.0) */
        EVENT | CONTINUOUS,                                 /* enter event mode (FMI 3.0: not from event mode) */
        EVENT,                                              /* new discrete states, update discrete states */
        EVENT,                                              /* enter continuous-time mode */
        CONTINUOUS,                                         /* completed integrator step */
        EVENT | CONTINUOUS,                                 /* set time */
        CONTINUOUS,                                         /* set continuous states */
        MODE_BIT(MODE_INITIALIZATION) | EVENT | CONTINUOUS | MODE_BIT(MODE_TERMINATED), /* event indicators */
        MODE_BIT(MODE_INITIALIZATION) | EVENT | CONTINUOUS | MODE_BIT(MODE_TERMINATED), /* continuous states */
        MODE_BIT(MODE_INITIALIZATION) | EVENT | CONTINUOUS | MODE_BIT(MODE_TERMINATED), /* derivatives */
        ANY_MODE,                                           /* nominals */
    };
    unsigned mask = masks[call];
    if (call == CALL_GET && c->version == 2) mask &= ~MODE_BIT(MODE_INSTANTIATED); /* FMI 2.0: not before initialization */
    if (call == CALL_ENTER_EVENT_MODE && c->version == 3) mask &= ~EVENT;
    if (call >= CALL_ENTER_EVENT_MODE && c->s.interface != INTERFACE_MODEL_EXCHANGE) {
        refuse(c, "%s: Model Exchange only (this instance was instantiated for co-simulation)", name);
        return 0;
    }
    if (call == CALL_STATUS && c->s.interface != INTERFACE_CO_SIMULATION) {
        refuse(c, "%s: co-simulation only (this instance was instantiated for Model Exchange)", name);
        return 0;
    }
    if (mask & MODE_BIT(c->s.mode)) return 1;
    refuse(c, "%s: not allowed in %s", name, MODE_NAMES[c->s.mode]);
    return 0;
}

/* a mode call (its name without the version's prefix) allowed in the current mode, or refused */
static int allows_mode_call(Instance *c, Call call, const char *suffix) {
    char name[64];
    snprintf(name, sizeof name, "%s%s", c->fmi, suffix);
    return instance_allows(c, call, name);
}

/* -- life cycle ------------------------------------------------------------------------------ */
static void reset_state(ModelState *s) {
    const int interface = s->interface;
    int index;
    memset(s, 0, sizeof *s);
    s->interface = interface;
    for (index = 0; index < N_VARIABLES; index++) {
        if (model_variables[index].type == TYPE_REAL) s->real[index] = model_variables[index].start;
        else s->integer[index] = (int)model_variables[index].start;
    }
    s->mode = MODE_INSTANTIATED;
    model_reset(s);
}

const char *fmi_prefix(int version) { return version == 3 ? "fmi3" : "fmi2"; }

Instance *instance_new(size_t size, const char *name, int version, int interface, LogFunction log, int logging_on) {
    Instance *c = (Instance *)calloc(1, size);
    if (c) c->instance_name = (char *)malloc(strlen(name) + 1);
    if (!c || !c->instance_name) {
        free(c);
        return NULL;
    }
    strcpy(c->instance_name, name);
    c->version = version;
    c->fmi = fmi_prefix(version);
    c->log = log;
    c->logging_on = logging_on ? 1 : 0;
    c->s.interface = interface;
    reset_state(&c->s);
    return c;
}

void instance_free(Instance *c) {
    Held *h, *next;
    if (!c) return;
    for (h = (Held *)c->states; h; h = next) { /* the FMU states it still holds */
        next = h->next;
        free(h);
    }
    free(c->instance_name);
    free(c);
}

Status instance_setup_experiment(Instance *c, double start_time) {
    if (!allows_mode_call(c, CALL_SETUP_EXPERIMENT, "SetupExperiment")) return STATUS_ERROR;
    if (!isfinite(start_time)) {
        char v[32];
        return refuse(c, "fmi2SetupExperiment: the start time %s is not finite", format_real(v, start_time));
    }
    c->s.time = start_time;
    return STATUS_OK;
}

Status instance_enter_initialization(Instance *c, double start_time) {
    if (!allows_mode_call(c, CALL_ENTER_INITIALIZATION, "EnterInitializationMode")) return STATUS_ERROR;
    if (!isfinite(start_time)) {
        char v[32];
        return refuse(c, "%sEnterInitializationMode: the start time %s is not finite", c->fmi, format_real(v, start_time));
    }
    c->s.mode = MODE_INITIALIZATION;
    c->s.time = start_time;
    return STATUS_OK;
}

Status instance_exit_initialization(Instance *c) {
    Problems problems;
    char message[4096] = "";
    if (!allows_mode_call(c, CALL_EXIT_INITIALIZATION, "ExitInitializationMode")) return STATUS_ERROR;
    problems.count = 0;
    model_parameter_problems(&c->s, &problems);
    if (join_problems(&problems, 0, "", message, sizeof message)) return refuse(c, "%s", message);
    c->s.mode = c->s.interface == INTERFACE_MODEL_EXCHANGE ? MODE_EVENT : MODE_STEP;
    c->s.parameters_unchecked = 0;
    model_initialization_done(&c->s);
    return STATUS_OK;
}

Status instance_terminate(Instance *c) {
    if (!allows_mode_call(c, CALL_TERMINATE, "Terminate")) return STATUS_ERROR;
    c->s.mode = MODE_TERMINATED;
    return STATUS_OK;
}

void instance_reset(Instance *c) { reset_state(&c->s); }

/* -- values ---------------------------------------------------------------------------------- */
/* the name of a variable's type in the standard's words */
static const char *type_name(const Instance *c, int index) {
    int integer = model_variables[index].type == TYPE_INTEGER;
    if (c->version == 3) return integer ? "Int32" : "Float64";
    return integer ? "Integer" : "Real";
}

/* the index of the variable value reference vr names (model.h; none: an index past every table) */
static unsigned int index_of(unsigned int vr) { return vr - FIRST_VALUE_REFERENCE; }

static int is_local(unsigned int index) { return index >= LOCAL_BASE && index < LOCAL_BASE + N_LOCALS; }

/* 1 if value reference vr names a variable of the type wanted (want_integer 1: Integer, 0: Real, -1:
   a type the model has none of, named `want`), else refused */
static int check_reference(Instance *c, const char *call, unsigned int vr, int want_integer, const char *want) {
    unsigned int i = index_of(vr);
    if (i < N_VARIABLES && want_integer >= 0 && (model_variables[i].type == TYPE_INTEGER) == want_integer) return 1;
    if (i < N_VARIABLES)
        log_message(c, STATUS_ERROR, "%s: value reference %u is %s (%s), not %s", call, vr, type_name(c, (int)i),
                    model_variables[i].name, want);
    else if (i == N_VARIABLES && c->version == 3) /* modelDescription.xml's independent variable */
        log_message(c, STATUS_ERROR, "%s: value reference %u is time, the independent variable (read with "
                    "fmi3GetFloat64, never set), not %s", call, vr, want);
    else if (is_local(i))
        log_message(c, STATUS_ERROR, "%s: value reference %u is the local variable %s (%s, read only), not %s", call,
                    vr, local_names[i - LOCAL_BASE], c->version == 3 ? "Float64" : "Real", want);
    else
        log_message(c, STATUS_ERROR, "%s: value reference %u is no variable, not %s", call, vr, want);
    return 0;
}

/* Model Exchange's locals at the current values: a plant's derivatives, a controller's event indicators */
static void model_locals(ModelState *s, double *out) {
    model_derivatives(s, out);
    model_event_indicators(s, out + N_CONTINUOUS_STATES);
}

static int reads_an_output(const unsigned int vr[], size_t nvr) {
    size_t i;
    for (i = 0; i < nvr; i++)
        if (index_of(vr[i]) < N_VARIABLES && model_variables[index_of(vr[i])].causality == CAUSALITY_OUTPUT) return 1;
    return 0;
}

/* every value reference names a variable of the type wanted (each bad one is logged) */
static int all_references(Instance *c, const char *call, const unsigned int vr[], size_t nvr, int want_integer,
                          const char *type, int readable) {
    int ok = 1;
    size_t i;
    for (i = 0; i < nvr; i++) {
        if (readable && index_of(vr[i]) == N_VARIABLES && c->version == 3) continue; /* time (never set) */
        if (readable && is_local(index_of(vr[i]))) continue;                          /* Model Exchange's locals */
        if (!check_reference(c, call, vr[i], want_integer, type)) ok = 0;
    }
    return ok;
}

Status instance_get(Instance *c, const char *call, int want_integer, const char *type, const unsigned int vr[],
                    size_t nvr, double *real, int *integer) {
    double out_real[N_VARIABLES];
    int out_integer[N_VARIABLES];
    char n1[24];
    size_t i;
    if (nvr && (!vr || (!real && !integer))) return refuse(c, "%s: null pointer for %s values", call, format_size(n1, nvr));
    if (!instance_allows(c, CALL_GET, call)) return STATUS_ERROR;
    /* every reference is checked before any output is evaluated: a refused get changes nothing */
    if (!all_references(c, call, vr, nvr, want_integer, type, real != NULL)) return STATUS_ERROR;
    if (reads_an_output(vr, nvr)) model_outputs(&c->s, out_real, out_integer);
    for (i = 0; i < nvr; i++) {
        unsigned int r = index_of(vr[i]);
        int output;
        if (r == N_VARIABLES) { /* time (FMI 3.0) */
            real[i] = c->s.time;
            continue;
        }
        if (is_local(r)) {
            double locals[N_LOCALS + 1];
            model_locals(&c->s, locals);
            real[i] = locals[r - LOCAL_BASE];
            continue;
        }
        output = model_variables[r].causality == CAUSALITY_OUTPUT;
        if (real) real[i] = output ? out_real[r] : c->s.real[r];
        else integer[i] = output ? out_integer[r] : c->s.integer[r];
    }
    return STATUS_OK;
}

/* STATUS_OK if the variable of that index may take value now, else refused: what a set checks of the
   variable, the mode and the value alone */
static Status refusal(Instance *c, unsigned int index, double value) {
    const VariableInfo *var = &model_variables[index];
    const ModelState *s = &c->s;
    char v[32], old_text[32];
    if (var->causality == CAUSALITY_OUTPUT) return refuse(c, "output %s cannot be set", var->name);
    if (var->causality == CAUSALITY_LOCAL) return refuse(c, "local variable %s cannot be set", var->name);
    if (s->mode == MODE_TERMINATED) return refuse(c, "%s cannot be set after %sTerminate", var->name, c->fmi);
    if (MODE_INITIALIZED(s->mode) && var->causality == CAUSALITY_PARAMETER && var->variability == VARIABILITY_FIXED)
        return refuse(c, "parameter %s is fixed and cannot be set after initialization", var->name);
    if (s->mode == MODE_CONTINUOUS_TIME && var->causality != CAUSALITY_INPUT)
        return refuse(c, "parameter %s can be set in event mode only, not in continuous-time mode", var->name);
    if (var->type == TYPE_REAL && !isfinite(value))
        return refuse(c, "%s %s = %s is not finite; kept %s", var->causality == CAUSALITY_INPUT ? "input" : "parameter",
                      var->name, format_real(v, value), format_real(old_text, s->real[index]));
    return STATUS_OK;
}

static void store(ModelState *s, unsigned int index, double value) {
    if (model_variables[index].type == TYPE_REAL) s->real[index] = value;
    else s->integer[index] = (int)value;
    model_changed(s, (int)index);
}

/* set the variable of that index, as the pythonfmu FMUs' FmuModel.set */
static Status set_value(Instance *c, unsigned int index, double value) {
    const VariableInfo *var = &model_variables[index];
    ModelState *s = &c->s;
    char old_text[32];
    double old = var->type == TYPE_REAL ? s->real[index] : (double)s->integer[index];
    if (refusal(c, index, value) != STATUS_OK) return STATUS_ERROR;
    store(s, index, value);
    if (MODE_INITIALIZED(s->mode) && var->causality == CAUSALITY_PARAMETER) {
        /* a value wrong by itself is refused at once; a combination (k <= 2 k1) may be completed by
           the next value of the same call, so it is checked at the next doStep */
        Problems problems;
        char message[4096] = "";
        problems.count = 0;
        model_parameter_problems(s, &problems);
        if (join_problems(&problems, BIT(index), "", message, sizeof message)) {
            store(s, index, old);
            return refuse(c, "%s; kept %s = %s", message, var->name,
                          var->type == TYPE_REAL ? format_real(old_text, old) : (sprintf(old_text, "%d", (int)old), old_text));
        }
        s->parameters_unchecked = 1;
    }
    return STATUS_OK;
}

Status instance_set(Instance *c, const char *call, int want_integer, const char *type, const unsigned int vr[],
                    size_t nvr, const double *real, const int *integer) {
    ModelState before;
    char n1[24];
    size_t i;
    if (nvr && (!vr || (!real && !integer))) return refuse(c, "%s: null pointer for %s values", call, format_size(n1, nvr));
    if (!all_references(c, call, vr, nvr, want_integer, type, 0)) return STATUS_ERROR;
    /* all or nothing: a value refused leaves every value of the call as it was. Inputs, and parameters
       before initialization, are checked each by itself: every value is checked, then all are stored.
       A parameter after initialization is checked with the others once stored: the call runs on a
       copy of the state to return to. */
    for (i = 0; i < nvr; i++)
        if (MODE_INITIALIZED(c->s.mode) && model_variables[index_of(vr[i])].causality == CAUSALITY_PARAMETER) break;
    if (i == nvr) {
        for (i = 0; i < nvr; i++)
            if (refusal(c, index_of(vr[i]), real ? real[i] : (double)integer[i]) != STATUS_OK) return STATUS_ERROR;
        for (i = 0; i < nvr; i++) store(&c->s, index_of(vr[i]), real ? real[i] : (double)integer[i]);
        return STATUS_OK;
    }
    before = c->s;
    for (i = 0; i < nvr; i++) {
        if (set_value(c, index_of(vr[i]), real ? real[i] : (double)integer[i]) != STATUS_OK) {
            c->s = before;
            return STATUS_ERROR;
        }
    }
    return STATUS_OK;
}

Status instance_no_such_type(Instance *c, const char *call, const char *type, const unsigned int vr[], size_t nvr) {
    char n1[24];
    size_t i;
    if (nvr && !vr) return refuse(c, "%s: null pointer for %s values", call, format_size(n1, nvr));
    for (i = 0; i < nvr; i++) check_reference(c, call, vr[i], -1, type);
    return nvr ? STATUS_ERROR : STATUS_OK;
}

/* -- doStep ---------------------------------------------------------------------------------- */
Status instance_do_step(Instance *c, double t, double h) {
    StepResult result;
    Problems problems;
    char message[4096], tt[32], hh[32]; /* (message[0] set where used: an initializer would clear 4 kB a step) */
    Status before = STATUS_OK;
    /* (the numbers are formatted only for a refusal: format_real costs microseconds) */
    if (c->s.interface != INTERFACE_CO_SIMULATION)
        return refuse(c, "%sDoStep: co-simulation only (this instance was instantiated for Model Exchange)", c->fmi);
    if (c->s.mode == MODE_TERMINATED)
        return refuse(c, "doStep at t=%s after %sTerminate", format_real(tt, t), c->fmi);
    if (c->s.mode != MODE_STEP)
        return refuse(c, "doStep at t=%s before a successful initialization", format_real(tt, t));
    if (!(isfinite(t) && isfinite(h) && h > 0.0))
        return refuse(c, "doStep refused: the communication step %s at t=%s must be a finite number > 0 "
                      "(and the time finite)", format_real(hh, h), format_real(tt, t));
    result.status = STATUS_OK;
    result.message[0] = '\0';
    model_before_step(&c->s, t, h, &result);
    if (result.status != STATUS_OK) {
        log_message(c, result.status, "%s", result.message);
        if (result.status == STATUS_FATAL) c->fatal = 1;
        if (result.status != STATUS_WARNING) return result.status;
        before = STATUS_WARNING; /* a warning, and the step goes on */
    }
    if (c->s.parameters_unchecked) {
        problems.count = 0;
        message[0] = '\0';
        model_parameter_problems(&c->s, &problems);
        if (join_problems(&problems, 0, "", message, sizeof message))
            return refuse(c, "doStep at t=%s refused: %s", format_real(tt, t), message);
        c->s.parameters_unchecked = 0;
    }
    result.status = STATUS_OK;
    model_advance(&c->s, t, h, &result);
    if (result.status != STATUS_OK) {
        log_message(c, result.status, "%s", result.message);
        return result.status;
    }
    c->s.time = t + h;
    return before;
}

/* -- directional derivatives ------------------------------------------------------------------ */
/* the Jacobian's rows and columns: variable indices (model_config.h) */
static const unsigned int unknown_indices[N_UNKNOWNS] = UNKNOWNS;
static const unsigned int known_indices[N_KNOWNS] = KNOWNS;

/* the position of the variable value reference vr names in list (n indices long), or -1 */
static int position(const unsigned int *list, int n, unsigned int vr) {
    int i;
    for (i = 0; i < n; i++)
        if (list[i] == index_of(vr)) return i;
    return -1;
}

/* the name of the variable any value reference names, for a message */
static const char *any_name(unsigned int vr) {
    unsigned int i = index_of(vr);
    if (i < N_VARIABLES) return model_variables[i].name;
    if (is_local(i)) return local_names[i - LOCAL_BASE];
    return i == N_VARIABLES ? "time" : "no variable";
}

/* a continuous state's value reference (the plant's state outputs) or a derivative's */
static int model_exchange_only(unsigned int vr) {
    unsigned int i = index_of(vr);
    return is_local(i) || (N_CONTINUOUS_STATES > 0 && model_variables[i].causality == CAUSALITY_OUTPUT
                           && position(known_indices, N_KNOWNS, vr) >= 0);
}

Status instance_directional_derivative(Instance *c, const char *call, const unsigned int unknowns[], size_t n_unknowns,
                                       const unsigned int knowns[], size_t n_knowns, const double seed[],
                                       double sensitivity[], int adjoint) {
    double J[N_UNKNOWNS * N_KNOWNS];
    int rows[N_UNKNOWNS + 1], columns[N_KNOWNS + 1];
    const int me = c->s.interface == INTERFACE_MODEL_EXCHANGE;
    char n1[24], n2[24];
    size_t i, j;
    if (c->s.mode == MODE_INSTANTIATED) return refuse(c, "%s: not allowed in %s", call, MODE_NAMES[c->s.mode]);
    if ((n_unknowns && !unknowns) || (n_knowns && !knowns) || ((n_unknowns || n_knowns) && (!seed || !sensitivity)))
        return refuse(c, "%s: null pointer", call);
    if (n_unknowns > N_UNKNOWNS || n_knowns > N_KNOWNS)
        return refuse(c, "%s: %s unknowns and %s knowns, this FMU has %d and %d", call, format_size(n1, n_unknowns),
                      format_size(n2, n_knowns), N_UNKNOWNS, N_KNOWNS);
    for (i = 0; i < n_unknowns; i++) {
        rows[i] = position(unknown_indices, N_UNKNOWNS, unknowns[i]);
        if (rows[i] < 0 || (!me && is_local(index_of(unknowns[i]))))
            return refuse(c, "%s: value reference %u (%s) is not an unknown of %s (its Real outputs%s)", call,
                          unknowns[i], any_name(unknowns[i]), me ? "Model Exchange" : "co-simulation",
                          N_CONTINUOUS_STATES ? (me ? " and state derivatives" : "") : "");
    }
    for (j = 0; j < n_knowns; j++) {
        columns[j] = position(known_indices, N_KNOWNS, knowns[j]);
        if (columns[j] < 0 || (!me && model_exchange_only(knowns[j])))
            return refuse(c, "%s: value reference %u (%s) is not a known of %s (its inputs%s)", call, knowns[j],
                          any_name(knowns[j]), me ? "Model Exchange" : "co-simulation",
                          N_CONTINUOUS_STATES && me ? " and continuous states" : "");
    }
    for (j = 0; j < (adjoint ? n_unknowns : n_knowns); j++)
        if (!isfinite(seed[j])) return refuse(c, "%s: seed %s is not finite", call, format_size(n1, j));
    model_jacobian(&c->s, J);
    for (i = 0; i < n_unknowns; i++)
        for (j = 0; j < n_knowns; j++)
            if (!isfinite(J[rows[i] * N_KNOWNS + columns[j]]))
                return refuse(c, "%s: d %s / d %s does not exist at the current values (the law is not "
                              "differentiable there: r = 0, D = 0 or x1 = 0)", call, any_name(unknowns[i]),
                              any_name(knowns[j]));
    if (adjoint) {
        for (j = 0; j < n_knowns; j++) {
            double sum = 0.0;
            for (i = 0; i < n_unknowns; i++) sum += J[rows[i] * N_KNOWNS + columns[j]] * seed[i];
            sensitivity[j] = sum;
        }
    } else {
        for (i = 0; i < n_unknowns; i++) {
            double sum = 0.0;
            for (j = 0; j < n_knowns; j++) sum += J[rows[i] * N_KNOWNS + columns[j]] * seed[j];
            sensitivity[i] = sum;
        }
    }
    return STATUS_OK;
}

/* -- Model Exchange -------------------------------------------------------------------------- */
/* the call allowed in this mode (and for a Model Exchange instance), with a non-null array of exactly
   `expected` numbers, else refused */
static int allows_array(Instance *c, Call call, const char *name, const void *array, size_t n, size_t expected,
                        const char *what) {
    char n1[24], n2[24];
    if (!instance_allows(c, call, name)) return 0;
    if (n != expected) {
        refuse(c, "%s: %s %s given, this FMU has %s", name, format_size(n1, n), what, format_size(n2, expected));
        return 0;
    }
    if (n && !array) {
        refuse(c, "%s: null pointer for %s values", name, format_size(n1, n));
        return 0;
    }
    return 1;
}

Status instance_enter_event_mode(Instance *c, const char *call) {
    if (!instance_allows(c, CALL_ENTER_EVENT_MODE, call)) return STATUS_ERROR;
    c->s.mode = MODE_EVENT;
    return STATUS_OK;
}

Status instance_update_discrete_states(Instance *c, const char *call, EventUpdate *update) {
    Problems problems;
    char message[4096] = "", tt[32];
    if (!instance_allows(c, CALL_UPDATE_DISCRETE_STATES, call)) return STATUS_ERROR;
    if (!update) return refuse(c, "%s: null pointer", call);
    if (c->s.parameters_unchecked) { /* tunable parameters set in this event mode: their combination */
        problems.count = 0;
        model_parameter_problems(&c->s, &problems);
        if (join_problems(&problems, 0, "", message, sizeof message))
            return refuse(c, "%s at t=%s refused: %s", call, format_real(tt, c->s.time), message);
        c->s.parameters_unchecked = 0;
    }
    memset(update, 0, sizeof *update);
    /* one update decides the branch from the values (the decision of the decision is itself): a
       second is not needed */
    model_update_discrete_states(&c->s);
    return STATUS_OK;
}

Status instance_enter_continuous_time_mode(Instance *c, const char *call) {
    if (!instance_allows(c, CALL_ENTER_CONTINUOUS_TIME_MODE, call)) return STATUS_ERROR;
    c->s.mode = MODE_CONTINUOUS_TIME;
    return STATUS_OK;
}

Status instance_completed_integrator_step(Instance *c, const char *call, int *enter_event_mode, int *terminate) {
    if (!instance_allows(c, CALL_COMPLETED_INTEGRATOR_STEP, call)) return STATUS_ERROR;
    if (!enter_event_mode || !terminate) return refuse(c, "%s: null pointer", call);
    *terminate = 0;
    *enter_event_mode = model_discrete_states_outdated(&c->s);
    return STATUS_OK;
}

Status instance_set_time(Instance *c, const char *call, double time) {
    char v[32];
    if (!instance_allows(c, CALL_SET_TIME, call)) return STATUS_ERROR;
    if (!isfinite(time)) return refuse(c, "%s: the time %s is not finite", call, format_real(v, time));
    c->s.time = time;
    return STATUS_OK;
}

Status instance_set_continuous_states(Instance *c, const char *call, const double x[], size_t nx) {
    char v[32], n1[24];
    size_t i;
    if (!allows_array(c, CALL_SET_CONTINUOUS_STATES, call, x, nx, N_CONTINUOUS_STATES, "continuous states")) return STATUS_ERROR;
    for (i = 0; i < nx; i++) /* all or nothing */
        if (!isfinite(x[i]))
            return refuse(c, "%s refused: state %s = %s is not finite; kept the states", call, format_size(n1, i),
                          format_real(v, x[i]));
    if (nx) memcpy(model_continuous_states(&c->s), x, nx * sizeof *x);
    return STATUS_OK;
}

Status instance_get_continuous_states(Instance *c, const char *call, double x[], size_t nx) {
    if (!allows_array(c, CALL_GET_CONTINUOUS_STATES, call, x, nx, N_CONTINUOUS_STATES, "continuous states")) return STATUS_ERROR;
    if (nx) memcpy(x, model_continuous_states(&c->s), nx * sizeof *x);
    return STATUS_OK;
}

Status instance_get_nominals(Instance *c, const char *call, double x[], size_t nx) {
    size_t i;
    if (!allows_array(c, CALL_GET_NOMINALS, call, x, nx, N_CONTINUOUS_STATES, "continuous states")) return STATUS_ERROR;
    for (i = 0; i < nx; i++) x[i] = 1.0;
    return STATUS_OK;
}

Status instance_get_derivatives(Instance *c, const char *call, double dx[], size_t nx) {
    if (!allows_array(c, CALL_GET_DERIVATIVES, call, dx, nx, N_CONTINUOUS_STATES, "derivatives")) return STATUS_ERROR;
    if (nx) model_derivatives(&c->s, dx);
    return STATUS_OK;
}

Status instance_get_event_indicators(Instance *c, const char *call, double z[], size_t nz) {
    if (!allows_array(c, CALL_GET_EVENT_INDICATORS, call, z, nz, N_EVENT_INDICATORS, "event indicators")) return STATUS_ERROR;
    if (nz) model_event_indicators(&c->s, z);
    return STATUS_OK;
}

/* -- FMI 2.0's status calls ---------------------------------------------------------------- */
Status instance_status(Instance *c, const char *call, int type, int kind, double *real, int *boolean) {
    static const char *TYPES[] = {"Status", "Real", "Integer", "Boolean", "String"};
    if (!instance_allows(c, CALL_STATUS, call)) return STATUS_ERROR;
    if (type == 1 && kind == 2) { /* fmi2LastSuccessfulTime: the end of the last completed step */
        if (!real) return refuse(c, "%s: null pointer", call);
        *real = c->s.time;
        return STATUS_OK;
    }
    if (type == 3 && kind == 3) { /* fmi2Terminated: this FMU never asks to end the simulation */
        if (!boolean) return refuse(c, "%s: null pointer", call);
        *boolean = 0;
        return STATUS_OK;
    }
    log_message(c, STATUS_DISCARD, "%s: no %s status of kind %d (doStep never returns fmi2Pending: only "
                "fmi2LastSuccessfulTime (Real) and fmi2Terminated (Boolean) are available)", call, TYPES[type], kind);
    return STATUS_DISCARD;
}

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

/* the instance's record of a handle it gave out, or NULL (the pointer is compared, never read) */
static Held *held(Instance *c, const void *state) {
    Held *h;
    for (h = (Held *)c->states; h; h = h->next)
        if ((const void *)&h->stored == state) return h;
    return NULL;
}

static StoredState *new_held(Instance *c) {
    Held *h = (Held *)malloc(sizeof *h);
    if (!h) return NULL;
    h->next = (Held *)c->states;
    c->states = h;
    return &h->stored;
}

/* why a state cannot be restored (empty: it can): as FmuModel.state_problems */
static void state_problems(const StoredState *st, int interface, char *out, size_t size) {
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
    if (s->mode < MODE_INSTANTIATED || s->mode > LAST_MODE || (s->parameters_unchecked & ~1)) {
        snprintf(out, size, "no valid mode (%d)", s->mode);
        return;
    }
    if (s->interface != interface) {
        snprintf(out, size, "a state of a %s instance, this one is of %s", s->interface ? "Model Exchange" :
                 "co-simulation", interface ? "Model Exchange" : "co-simulation");
        return;
    }
    if (interface == INTERFACE_MODEL_EXCHANGE ? s->mode == MODE_STEP
                                              : s->mode == MODE_EVENT || s->mode == MODE_CONTINUOUS_TIME) {
        snprintf(out, size, "no valid mode (%d)", s->mode);
        return;
    }
    if (!isfinite(s->time)) {
        snprintf(out, size, "the time %s is not finite", format_real(v, s->time));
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

static Status not_held(Instance *c, const char *call, const void *state) {
    if (!state) return refuse(c, "%s refused: null state", call);
    return refuse(c, "%s refused: not a state this instance made (or freed already)", call);
}

Status instance_get_state(Instance *c, const char *call, void **state) {
    StoredState *st;
    if (!state) return refuse(c, "%s: null pointer", call);
    if (*state && !held(c, *state)) return not_held(c, call, *state); /* a given state is reused: ours only */
    st = *state ? (StoredState *)*state : new_held(c);
    if (!st) return refuse(c, "%s: out of memory", call);
    fill_stored(st, &c->s);
    *state = st;
    return STATUS_OK;
}

Status instance_set_state(Instance *c, const char *call, const void *state) {
    char problems[4096];
    if (!state || !held(c, state)) return not_held(c, call, state);
    state_problems((const StoredState *)state, c->s.interface, problems, sizeof problems);
    if (problems[0]) return refuse(c, "%s refused: %s", call, problems);
    c->s = ((const StoredState *)state)->s;
    model_restored(&c->s);
    return STATUS_OK;
}

Status instance_free_state(Instance *c, const char *call, void **state) {
    Held **p;
    if (!state || !*state) return STATUS_OK; /* nothing to free (the standard: ignored) */
    for (p = (Held **)&c->states; *p; p = &(*p)->next) {
        if ((void *)&(*p)->stored == *state) {
            Held *h = *p;
            *p = h->next;
            free(h);
            *state = NULL;
            return STATUS_OK;
        }
    }
    return not_held(c, call, *state);
}

Status instance_state_size(Instance *c, const char *call, const void *state, size_t *size) {
    if (!size) return refuse(c, "%s: null pointer", call);
    if (!state || !held(c, state)) return not_held(c, call, state);
    *size = sizeof(StoredState);
    return STATUS_OK;
}

Status instance_serialize_state(Instance *c, const char *call, const void *state, unsigned char *out, size_t size) {
    char n1[24], n2[24];
    if (!out) return refuse(c, "%s: null pointer", call);
    if (!state || !held(c, state)) return not_held(c, call, state);
    if (size < sizeof(StoredState))
        return refuse(c, "%s: %s bytes given, a state needs %s", call, format_size(n1, size),
                      format_size(n2, sizeof(StoredState)));
    memcpy(out, state, sizeof(StoredState));
    return STATUS_OK;
}

Status instance_deserialize_state(Instance *c, const char *call, const unsigned char *in, size_t size, void **state) {
    StoredState probe, *st;
    char n1[24], n2[24];
    if (!in || !state) return refuse(c, "%s: null pointer", call);
    if (*state && !held(c, *state)) return not_held(c, call, *state);
    if (size != sizeof(StoredState))
        return refuse(c, "%s refused: %s bytes are no serialized state of %s (one has %s bytes)", call,
                      format_size(n1, size), MODEL_NAME, format_size(n2, sizeof(StoredState)));
    memcpy(&probe, in, sizeof probe); /* its values are checked when it is set */
    if (!is_ours(&probe))
        return refuse(c, "%s refused: not a state of %s (it is of another FMU or build)", call, MODEL_NAME);
    st = *state ? (StoredState *)*state : new_held(c); /* a given state is reused */
    if (!st) return refuse(c, "%s: out of memory", call);
    *st = probe;
    *state = st;
    return STATUS_OK;
}
