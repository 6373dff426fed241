/*
 * The controllers' part of the model interface (model.h), the same for both laws: outputs are
 * evaluated when read and remembered as the pending evaluation; doStep commits the branch (and
 * D) of the last outputs read since the previous doStep, or of the current values if none was
 * read (the memory rule, as dipole_fmu.fmu.controllers).
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "branch_logic.h"
#include "controller.h"

void model_reset(ModelState *s) {
    s->internal.branch = BRANCH_UNSET;
    s->internal.has_previous = 0;
    s->internal.has_pending = 0;
    s->internal.fresh = 0;
}

void model_changed(ModelState *s, int vr) {
    (void)vr;
    s->internal.fresh = 0;
}

void model_outputs(ModelState *s, double *real, int *integer) {
    ModelInternal *in = &s->internal;
    int i;
    if (!(in->has_pending && in->fresh)) { /* else nothing was set since the last evaluation */
        Command c = controller_law.evaluate(s);
        in->has_pending = in->fresh = 1; /* doStep commits the branch of the last outputs read */
        memcpy(in->pending, c.value, sizeof c.value);
        in->pending_branch = c.branch;
    }
    for (i = 0; i < controller_law.n_outputs; i++) real[controller_law.outputs[i]] = in->pending[i];
    integer[VR_branch] = in->pending_branch;
}

void model_before_step(const ModelState *s, double t, double h, StepResult *result) {
    (void)s; (void)t; (void)h; (void)result;
}

void model_advance(ModelState *s, double t, double h, StepResult *result) {
    ModelInternal *in = &s->internal;
    Command c;
    (void)t; (void)h; (void)result;
    if (in->has_pending) {
        memcpy(c.value, in->pending, sizeof c.value);
        c.branch = in->pending_branch;
    } else {
        c = controller_law.evaluate(s);
    }
    in->branch = c.branch;
    if (controller_law.remembers_d) {
        in->previous_d = c.value[3];
        in->has_previous = 1;
    }
    in->has_pending = in->fresh = 0;
}

static int valid_branch(int branch) { return branch >= BRANCH_UNSET && branch <= controller_law.last_branch; }

void model_internal_problems(const ModelState *s, char *message, size_t size) {
    const ModelInternal *in = &s->internal;
    int i;
    message[0] = '\0';
    if (!valid_branch(in->branch)) {
        snprintf(message, size, "no valid branch (%d)", in->branch);
    } else if ((in->has_previous & ~1) || (in->has_previous && !isfinite(in->previous_d))) {
        snprintf(message, size, "invalid memory of the previous evaluation");
    } else if (in->has_pending & ~1) {
        snprintf(message, size, "invalid pending evaluation");
    } else if (in->has_pending) {
        for (i = 0; i < controller_law.n_outputs; i++)
            if (!isfinite(in->pending[i])) break;
        if (i < controller_law.n_outputs || !valid_branch(in->pending_branch) || in->pending_branch == BRANCH_UNSET)
            snprintf(message, size, "invalid pending evaluation");
    }
}
