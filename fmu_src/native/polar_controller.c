/*
 * PolarUnicycleController: the classical baseline, Aicardi et al.'s polar-coordinates law with the
 * forward speed saturated, as dipole_fmu.core.polar.polar_law, and its parameter checks; the memory
 * rule is controller.c's (the law itself remembers nothing). The formula and its branch are generated
 * (formulas.c, from dipole_fmu/packaging/codegen.py).
 */
#include <math.h>
#include <stdio.h>

#include "formulas.h"
#include "controller.h"

Command law_evaluate(const ModelState *s) {
    const double *v = s->real;
    double law[6]; /* e, bearing, alpha, u1, u2, branch */
    Command c;
    polar_law(v[VR_x], v[VR_y], v[VR_theta], v[VR_x_goal], v[VR_y_goal], v[VR_theta_goal], v[VR_gamma], v[VR_k],
              v[VR_h], v[VR_u_max], v[VR_r_stop], law);
    c.value[0] = law[3];
    c.value[1] = law[4];
    c.branch = (int)law[5];
    return c;
}

void model_parameter_problems(const ModelState *s, Problems *p) {
    char a[32];
    require_positive(p, s, VR_gamma);
    require_positive(p, s, VR_k);
    require_positive(p, s, VR_h);
    require_positive(p, s, VR_u_max);
    require_finite(p, s, VR_x_goal);
    require_finite(p, s, VR_y_goal);
    require_finite(p, s, VR_theta_goal);
    if (!(isfinite(s->real[VR_r_stop]) && s->real[VR_r_stop] >= 0.0))
        add_problem(p, BIT(VR_r_stop), "parameter r_stop = %s must be a finite number >= 0",
                    format_real(a, s->real[VR_r_stop]));
}
