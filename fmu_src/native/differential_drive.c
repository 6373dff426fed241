/*
 * DifferentialDrivePlant: the C of dipole_fmu.core.plants.differential_drive_applied, _step and
 * _problems (the same operations in the same order); plants.c does the rest, as for every plant.
 */
#include <math.h>
#include <stdio.h>

#include "formulas.h"
#include "model.h"

void differential_drive_applied(double u1, double u2, double r, double b, double w_max, int saturation, double *out) {
    const double half_turn = u2 * b / 2.0;
    double w_r = (u1 + half_turn) / r, w_l = (u1 - half_turn) / r;
    const double largest = fabs(w_l) > fabs(w_r) ? fabs(w_l) : fabs(w_r);
    const double s = largest <= w_max ? 1.0 : w_max / largest;
    if (saturation == 0) { /* scale */
        out[0] = s * u1;
        out[1] = s * u2;
        out[3] = s * w_r;
        out[4] = s * w_l;
    } else { /* clip */
        w_r = w_r < w_max ? w_r : w_max;
        w_r = w_r > -w_max ? w_r : -w_max;
        w_l = w_l < w_max ? w_l : w_max;
        w_l = w_l > -w_max ? w_l : -w_max;
        out[0] = r * (w_r + w_l) / 2.0;
        out[1] = r * (w_r - w_l) / b;
        out[3] = w_r;
        out[4] = w_l;
    }
    out[2] = s;
}

void differential_drive_step(double x, double y, double theta, double u1, double u2, double r, double b, double w_max,
                             int saturation, double dt, double *out) {
    double applied[5];
    differential_drive_applied(u1, u2, r, b, w_max, saturation, applied);
    unicycle_step(x, y, theta, applied[0], applied[1], dt, out);
}

void differential_drive_problems(Problems *p, const ModelState *s) {
    require_positive(p, s, VR_r);
    require_positive(p, s, VR_b);
    require_positive(p, s, VR_w_max);
    if (s->integer[VR_saturation] != 0 && s->integer[VR_saturation] != 1)
        add_problem(p, BIT(VR_saturation), "parameter saturation = %d must be 0 (scale) or 1 (clip)",
                    (int)s->integer[VR_saturation]);
}
