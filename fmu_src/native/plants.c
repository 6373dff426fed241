/*
 * The plants: UnicyclePlant (9), BrockettPlant (14) and the fault-injection FaultyUnicyclePlant,
 * as dipole_fmu.fmu.models._PlantModel. model_config.h (generated from the model's declaration)
 * names the plant's initial-state parameters (PLANT_INITIAL), its state outputs (PLANT_OUTPUTS)
 * and its exact step (PLANT_STEP, a formula generated from dipole_fmu/build/codegen.py); a model with
 * fail_time and fail_mode parameters injects the fault of FaultyUnicyclePlantModel.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include "formulas.h"
#include "model.h"

static const int initial[3] = PLANT_INITIAL;
static const int outputs[3] = PLANT_OUTPUTS;

void model_reset(ModelState *s) {
    int i;
    for (i = 0; i < 3; i++) s->internal.plant[i] = s->real[initial[i]];
}

void model_parameter_problems(const ModelState *s, Problems *p) {
    int i;
    for (i = 0; i < 3; i++) require_finite(p, s, initial[i]);
}

void model_changed(ModelState *s, int vr) {
    int i;
    if (s->mode == MODE_STEP || s->mode == MODE_TERMINATED) return; /* the state moved on */
    for (i = 0; i < 3; i++)
        if (vr == initial[i]) s->internal.plant[i] = s->real[vr];
}

void model_outputs(ModelState *s, double *real, int *integer) {
    int i;
    (void)integer;
    for (i = 0; i < 3; i++) real[outputs[i]] = s->internal.plant[i];
}

static const char *format_state(char buf[128], const double *x) {
    char a[32], b[32], c[32];
    snprintf(buf, 128, "[%s, %s, %s]", format_real(a, x[0]), format_real(b, x[1]), format_real(c, x[2]));
    return buf;
}

void model_advance(ModelState *s, double t, double h, StepResult *result) {
    double next[3], u1 = s->real[VR_u1], u2 = s->real[VR_u2];
    double *x = s->internal.plant;
    char tt[32], hh[32], a[32], b[32], n[128], o[128];
    PLANT_STEP(x[0], x[1], x[2], u1, u2, h, next);
    if (!(isfinite(next[0]) && isfinite(next[1]) && isfinite(next[2]))) { /* finite inputs, the state overflows */
        result->status = STATUS_ERROR;
        snprintf(result->message, sizeof result->message, "doStep at t=%s refused: the state would not be finite "
                 "(%s) with u1 = %s, u2 = %s over %s s; kept %s", format_real(tt, t), format_state(n, next),
                 format_real(a, u1), format_real(b, u2), format_real(hh, h), format_state(o, x));
        return;
    }
    x[0] = next[0];
    x[1] = next[1];
    x[2] = next[2];
}

void model_before_step(const ModelState *s, double t, double h, StepResult *result) {
#ifdef VR_fail_mode
    /* FaultyUnicyclePlant: fail in the doStep that reaches fail_time; fail_mode 1 warns and steps
       on, 2 returns fmi2Discard, 4 fmi2Fatal (pythonfmu turns the Python model's exception into
       fmi2Fatal), 5 aborts the process (as the Python model); any other mode fmi2Error */
    char tt[32];
    int mode = s->integer[VR_fail_mode];
    if ((s->mode == MODE_STEP || s->mode == MODE_TERMINATED) && t + h > s->real[VR_fail_time] * (1 + 1e-12)) {
        if (mode == 5) abort();
        result->status = mode == 1 ? STATUS_WARNING : mode == 2 ? STATUS_DISCARD : mode == 4 ? STATUS_FATAL : STATUS_ERROR;
        snprintf(result->message, sizeof result->message, "injected fault in doStep at t=%s", format_real(tt, t));
    }
#else
    (void)s; (void)t; (void)h; (void)result;
#endif
}

void model_internal_problems(const ModelState *s, char *message, size_t size) {
    char n[128];
    const double *x = s->internal.plant;
    message[0] = '\0';
    if (!(isfinite(x[0]) && isfinite(x[1]) && isfinite(x[2])))
        snprintf(message, size, "the plant state %s is not 3 finite numbers", format_state(n, x));
}
