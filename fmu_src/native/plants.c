/*
 * The plants, as dipole_fmu.fmu.plants.PlantModel: the state (N_STATES numbers) starts at the
 * initial-state parameters and is advanced by the plant's exact step with the inputs held.
 * model_config.h, generated from the plant's declaration, names the initial-state parameters
 * (PLANT_INITIAL), the state outputs (PLANT_STATES), the inputs (PLANT_INPUTS), the step
 * (PLANT_STEP: a formula generated from dipole_fmu/packaging/codegen.py, or the plant's own C) and,
 * where the plant declares them, what it applied of its inputs over the last step (PLANT_APPLIED,
 * held outputs) and the checks of its step parameters (PLANT_PROBLEMS); a model with fail_time and fail_mode
 * parameters injects the fault of FaultyUnicyclePlantModel (in doStep only).
 *
 * Model Exchange: the continuous states are the state, their derivatives the plant's right-hand
 * side at the current inputs (PLANT_RHS: (9), (14), or (9) through the wheel limit, whose
 * saturation is a continuous function of the inputs: no event); the applied outputs are what the
 * plant applies of the current inputs. No event indicators, no discrete states.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "formulas.h"
#include "model.h"

static const int initial[N_STATES] = PLANT_INITIAL;
static const int states[N_STATES] = PLANT_STATES;
static const int inputs[N_INPUTS] = PLANT_INPUTS;

#ifdef N_APPLIED
static const int applied[N_APPLIED] = PLANT_APPLIED_OUTPUTS;
static const double applied_initial[N_APPLIED] = PLANT_APPLIED_INITIAL;
#endif

void model_reset(ModelState *s) {
    int i;
    for (i = 0; i < N_STATES; i++) s->internal.state[i] = s->real[initial[i]];
#ifdef N_APPLIED
    memcpy(s->internal.applied, applied_initial, sizeof applied_initial);
#endif
}

void model_initialization_done(ModelState *s) { (void)s; }

void model_restored(ModelState *s) { (void)s; }

void model_parameter_problems(const ModelState *s, Problems *p) {
    int i;
    for (i = 0; i < N_STATES; i++) require_finite(p, s, initial[i]);
#ifdef PLANT_PROBLEMS
    PLANT_PROBLEMS(p, s);
#endif
}

void model_changed(ModelState *s, int index) {
    int i;
    if (MODE_INITIALIZED(s->mode)) return; /* the state moved on */
    for (i = 0; i < N_STATES; i++)
        if (index == initial[i]) s->internal.state[i] = s->real[index];
}

void model_outputs(ModelState *s, double *real, int *integer) {
    int i;
    (void)integer;
    for (i = 0; i < N_STATES; i++) real[states[i]] = s->internal.state[i];
#ifdef N_APPLIED
    if (s->interface == INTERFACE_MODEL_EXCHANGE) { /* what it applies of the inputs now */
        double now[N_APPLIED];
        PLANT_APPLIED(s, now);
        for (i = 0; i < N_APPLIED; i++) real[applied[i]] = now[i];
        return;
    }
    for (i = 0; i < N_APPLIED; i++) real[applied[i]] = s->internal.applied[i];
#endif
}

/* "[a, b, c]", as Python prints a list of floats */
static const char *format_list(char *buf, size_t size, const double *x, int n) {
    char number[32];
    size_t used = 0;
    int i;
    buf[0] = '\0';
    for (i = 0; i < n && used < size; i++)
        used += (size_t)snprintf(buf + used, size - used, "%s%s", i ? ", " : "[", format_real(number, x[i]));
    if (used < size) snprintf(buf + used, size - used, "]");
    return buf;
}

void model_advance(ModelState *s, double t, double h, StepResult *result) {
    double next[N_STATES];
    double *x = s->internal.state;
    char tt[32], hh[32], n[256], o[256], held[256], number[32];
    size_t used = 0;
    int i;
    PLANT_STEP(x, s, h, next);
    held[0] = '\0';
    for (i = 0; i < N_INPUTS && used < sizeof held; i++)
        used += (size_t)snprintf(held + used, sizeof held - used, "%s%s = %s", i ? ", " : "",
                                 model_variables[inputs[i]].name, format_real(number, s->real[inputs[i]]));
    for (i = 0; i < N_STATES; i++)
        if (!isfinite(next[i])) break;
    if (i < N_STATES) { /* finite inputs, the state overflows */
        result->status = STATUS_ERROR;
        snprintf(result->message, sizeof result->message, "doStep at t=%s refused: the state would not be finite "
                 "(%s) with %s over %s s; kept %s", format_real(tt, t), format_list(n, sizeof n, next, N_STATES),
                 held, format_real(hh, h), format_list(o, sizeof o, x, N_STATES));
        return;
    }
#ifdef N_APPLIED
    {
        double now[N_APPLIED];
        PLANT_APPLIED(s, now);
        for (i = 0; i < N_APPLIED; i++)
            if (!isfinite(now[i])) break;
        if (i < N_APPLIED) { /* wheel speeds beyond the doubles */
            result->status = STATUS_ERROR;
            snprintf(result->message, sizeof result->message, "doStep at t=%s refused: the applied values would not "
                     "be finite (%s) with %s; kept %s", format_real(tt, t), format_list(n, sizeof n, now, N_APPLIED),
                     held, format_list(o, sizeof o, x, N_STATES));
            return;
        }
        memcpy(s->internal.applied, now, sizeof now);
    }
#endif
    memcpy(x, next, sizeof next);
}

void model_before_step(const ModelState *s, double t, double h, StepResult *result) {
#ifdef PLANT_BEFORE_STEP
    PLANT_BEFORE_STEP(s, t, h, result);
#else
    (void)s; (void)t; (void)h; (void)result;
#endif
}

void model_internal_problems(const ModelState *s, char *message, size_t size) {
    char n[256];
    const double *x = s->internal.state;
    int i;
    message[0] = '\0';
    for (i = 0; i < N_STATES; i++)
        if (!isfinite(x[i])) break;
    if (i < N_STATES) {
        snprintf(message, size, "the plant state %s is not %d finite numbers", format_list(n, sizeof n, x, N_STATES),
                 N_STATES);
        return;
    }
#ifdef N_APPLIED
    for (i = 0; i < N_APPLIED; i++)
        if (!isfinite(s->internal.applied[i])) break;
    if (i < N_APPLIED)
        snprintf(message, size, "the applied values %s are not %d finite numbers",
                 format_list(n, sizeof n, s->internal.applied, N_APPLIED), N_APPLIED);
#endif
}

/* -- directional derivatives ------------------------------------------------------------------ */
/* rows: the N_STATES derivatives, the N_STATES state outputs, the applied outputs; columns: the
   states, then the inputs. What the plant applies depends on its inputs in Model Exchange only (in
   co-simulation it is held from the last step). */
void model_jacobian(ModelState *s, double *J) {
    const int n = N_STATES + N_INPUTS;
    int i, j;
    PLANT_JACOBIAN(s->internal.state, s, J);
    for (i = 0; i < N_STATES; i++)
        for (j = 0; j < n; j++) J[(N_STATES + i) * n + j] = i == j ? 1.0 : 0.0;
#ifdef N_APPLIED
    {
        double applied[N_APPLIED * N_INPUTS];
        const int me = s->interface == INTERFACE_MODEL_EXCHANGE;
        PLANT_APPLIED_JACOBIAN(s, applied);
        for (i = 0; i < N_APPLIED; i++)
            for (j = 0; j < n; j++)
                J[(2 * N_STATES + i) * n + j] = me && j >= N_STATES ? applied[i * N_INPUTS + j - N_STATES] : 0.0;
    }
#endif
}

/* -- Model Exchange -------------------------------------------------------------------------- */
double *model_continuous_states(ModelState *s) { return s->internal.state; }

void model_derivatives(ModelState *s, double *dx) { PLANT_RHS(s->internal.state, s, dx); }

void model_event_indicators(ModelState *s, double *z) { (void)s; (void)z; }

int model_update_discrete_states(ModelState *s) {
    (void)s;
    return 0;
}

int model_discrete_states_outdated(ModelState *s) {
    (void)s;
    return 0;
}
