/*
 * DipoleUnicycleController: the dipole law (12)/(13) for the unicycle, as
 * dipole_fmu.core.unicycle.unicycle_law, and its parameter checks; the memory rule is
 * controller.c's. The formulas are generated (formulas.c, from dipole_fmu/packaging/codegen.py); the
 * branch decision is branch_logic.c.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "branch_logic.h"
#include "formulas.h"
#include "controller.h"

Command law_evaluate(const ModelState *s) {
    const double *v = s->real;
    UnicycleBranchParameters g;
    double geometry[7], u2[1]; /* r, phi, theta, h, D, theta_d - theta, tanh r (goal frame) */
    Command c;
    g.epsilon = v[VR_epsilon];
    g.epsilon_exit = v[VR_epsilon_exit];
    g.align_tol = v[VR_align_tol];
    g.r_stop = v[VR_r_stop];
    g.heading_mode = s->integer[VR_heading_mode];
    unicycle_geometry(v[VR_x], v[VR_y], v[VR_theta], v[VR_x_goal], v[VR_y_goal], v[VR_theta_goal], geometry);
    c.value[2] = geometry[3]; /* h */
    c.value[3] = geometry[4]; /* D */
    c.branch = unicycle_decide_branch(s->internal.branch, geometry[0], geometry[4], geometry[5],
                                      s->internal.has_previous, s->internal.previous, &g);
    if (c.branch == UNICYCLE_REGULAR) {
        c.value[0] = geometry[6];
        unicycle_regular_u2(geometry[0], geometry[1], geometry[2], geometry[3], geometry[4], v[VR_k], u2);
        c.value[1] = u2[0];
    } else if (c.branch == UNICYCLE_BAND || c.branch == UNICYCLE_TURN) {
        c.value[0] = c.branch == UNICYCLE_BAND ? geometry[6] : 0.0;
        unicycle_turn_u2(geometry[5], v[VR_k], u2);
        c.value[1] = u2[0];
    } else {
        c.value[0] = c.value[1] = 0.0;
    }
    return c;
}

void model_parameter_problems(const ModelState *s, Problems *p) {
    const double *v = s->real;
    char a[32], b[32];
    int before = p->count;
    require_positive(p, s, VR_k);
    require_positive(p, s, VR_epsilon);
    require_positive(p, s, VR_epsilon_exit);
    if (p->count == before && !(v[VR_epsilon_exit] < 2.0))
        add_problem(p, BIT(VR_epsilon_exit), "parameter epsilon_exit = %s must be < 2 (|D| = 2|F| >= 2 on the "
                    "flow lines must lie outside the band)", format_real(a, v[VR_epsilon_exit]));
    else if (p->count == before && !(v[VR_epsilon] < v[VR_epsilon_exit]))
        add_problem(p, BIT(VR_epsilon) | BIT(VR_epsilon_exit), "parameters epsilon = %s, epsilon_exit = %s: need "
                    "epsilon < epsilon_exit (the band is left only beyond where it is entered)",
                    format_real(a, v[VR_epsilon]), format_real(b, v[VR_epsilon_exit]));
    require_finite(p, s, VR_x_goal);
    require_finite(p, s, VR_y_goal);
    require_finite(p, s, VR_theta_goal);
    if (s->integer[VR_heading_mode] != PAPER_HEADING && s->integer[VR_heading_mode] != EXACT_HEADING)
        add_problem(p, BIT(VR_heading_mode), "parameter heading_mode = %d must be 0 (paper) or 1 (exact heading)",
                    (int)s->integer[VR_heading_mode]);
    if (!(0.0 < v[VR_align_tol] && v[VR_align_tol] < 1.5707963267948966))
        add_problem(p, BIT(VR_align_tol), "parameter align_tol = %s must be in (0, pi/2)", format_real(a, v[VR_align_tol]));
    if (!(isfinite(v[VR_r_stop]) && v[VR_r_stop] >= 0.0))
        add_problem(p, BIT(VR_r_stop), "parameter r_stop = %s must be a finite number >= 0", format_real(a, v[VR_r_stop]));
}
