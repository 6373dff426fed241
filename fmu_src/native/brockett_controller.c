/*
 * DipoleBrockettController: the switching law (17) with the latched band around x1 = 0, as
 * dipole_fmu.core.brockett.brockett_law and the memory rule of dipole_fmu.fmu.models. The
 * formulas are generated (formulas.c, from dipole_fmu/build/codegen.py); the branch decision is
 * branch_logic.c.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "branch_logic.h"
#include "formulas.h"
#include "model.h"

typedef struct {
    double out[3]; /* u1, u2, h */
    int branch;
} Command;

static Command evaluate(const ModelState *s) {
    const fmi2Real *v = s->real;
    Command c;
    c.branch = brockett_next_branch(s->internal.branch, v[VR_x1], v[VR_x3], v[VR_band]);
    if (c.branch == BROCKETT_REGULAR) brockett_regular(v[VR_x1], v[VR_x2], v[VR_x3], v[VR_k], v[VR_k1], c.out);
    else brockett_push_off(v[VR_x1], v[VR_x2], v[VR_x3], v[VR_k2], v[VR_k3], c.out);
    return c;
}

void model_reset(ModelState *s) {
    s->internal.branch = BRANCH_UNSET;
    s->internal.has_previous = 0;
    s->internal.has_pending = 0;
    s->internal.fresh = 0;
}

void model_parameter_problems(const ModelState *s, Problems *p) {
    char a[32], b[32];
    int before = p->count;
    require_positive(p, s, VR_k);
    require_positive(p, s, VR_k1);
    require_positive(p, s, VR_k2);
    require_positive(p, s, VR_k3);
    require_positive(p, s, VR_band);
    if (p->count == before && !(s->real[VR_k] > 2.0 * s->real[VR_k1]))
        add_problem(p, BIT(VR_k) | BIT(VR_k1), "parameters k = %s, k1 = %s: k must be > 2*k1, otherwise x3/x1, u2 "
                    "and x2 grow like exp((2*k1 - k) t)", format_real(a, s->real[VR_k]), format_real(b, s->real[VR_k1]));
}

void model_changed(ModelState *s, int vr) {
    (void)vr;
    s->internal.fresh = 0;
}

void model_outputs(ModelState *s, fmi2Real *real, fmi2Integer *integer) {
    ModelInternal *in = &s->internal;
    if (!(in->has_pending && in->fresh)) { /* else nothing was set since the last evaluation */
        Command c = evaluate(s);
        in->has_pending = in->fresh = 1; /* doStep commits the branch of the last outputs read */
        memcpy(in->pending, c.out, sizeof c.out);
        in->pending[3] = 0.0;
        in->pending_branch = c.branch;
    }
    real[VR_u1] = in->pending[0];
    real[VR_u2] = in->pending[1];
    real[VR_h] = in->pending[2];
    integer[VR_branch] = in->pending_branch;
}

void model_before_step(const ModelState *s, double t, double h, StepResult *result) {
    (void)s; (void)t; (void)h; (void)result;
}

void model_advance(ModelState *s, double t, double h, StepResult *result) {
    (void)t; (void)h; (void)result;
    s->internal.branch = s->internal.has_pending ? s->internal.pending_branch : evaluate(s).branch;
    s->internal.has_pending = s->internal.fresh = 0;
}

static int valid_branch(int branch) { return branch >= BRANCH_UNSET && branch <= BROCKETT_PUSH_OFF; }

void model_internal_problems(const ModelState *s, char *message, size_t size) {
    const ModelInternal *in = &s->internal;
    int i;
    message[0] = '\0';
    if (!valid_branch(in->branch)) {
        snprintf(message, size, "no valid branch (%d)", in->branch);
    } else if (in->has_pending & ~1) {
        snprintf(message, size, "invalid pending evaluation");
    } else if (in->has_pending) {
        for (i = 0; i < 3; i++)
            if (!isfinite(in->pending[i])) break;
        if (i < 3 || !valid_branch(in->pending_branch) || in->pending_branch == BRANCH_UNSET)
            snprintf(message, size, "invalid pending evaluation");
    }
}
