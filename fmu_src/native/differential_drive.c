/*
 * DifferentialDrivePlant: the C of dipole_fmu.core.plants.differential_drive_applied, _step, _rhs,
 * _applied_jacobian, _jacobian and _problems (the same operations in the same order); plants.c does the rest, as for every plant.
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

void differential_drive_rhs(double x, double y, double theta, double u1, double u2, double r, double b, double w_max,
                            int saturation, double *out) {
    double applied[5];
    differential_drive_applied(u1, u2, r, b, w_max, saturation, applied);
    unicycle_rhs(x, y, theta, applied[0], applied[1], out);
}

void differential_drive_applied_jacobian(double u1, double u2, double r, double b, double w_max, int saturation,
                                         double *out) {
    const double half = b / 2.0;
    const double w_r = (u1 + u2 * half) / r, w_l = (u1 - u2 * half) / r;
    double d_wr[2], d_wl[2], d_s[2] = {0.0, 0.0}, s = 1.0;
    const double largest = fabs(w_l) > fabs(w_r) ? fabs(w_l) : fabs(w_r);
    int j;
    d_wr[0] = 1.0 / r, d_wr[1] = half / r;
    d_wl[0] = 1.0 / r, d_wl[1] = -half / r;
    if (!(largest <= w_max)) { /* s = w_max / |w_i| of the larger wheel i */
        const int left = fabs(w_l) > fabs(w_r);
        const double w = left ? w_l : w_r;
        const double *d_w = left ? d_wl : d_wr;
        s = w_max / largest;
        for (j = 0; j < 2; j++) d_s[j] = -w_max / (largest * largest) * copysign(1.0, w) * d_w[j];
    }
    if (saturation == 0) {
        out[0] = s + u1 * d_s[0], out[1] = u1 * d_s[1];
        out[2] = u2 * d_s[0], out[3] = s + u2 * d_s[1];
        for (j = 0; j < 2; j++) {
            out[4 + j] = d_s[j];
            out[6 + j] = s * d_wr[j] + w_r * d_s[j];
            out[8 + j] = s * d_wl[j] + w_l * d_s[j];
        }
        return;
    }
    if (!(fabs(w_r) < w_max)) d_wr[0] = d_wr[1] = 0.0;
    if (!(fabs(w_l) < w_max)) d_wl[0] = d_wl[1] = 0.0;
    for (j = 0; j < 2; j++) {
        out[j] = r * (d_wr[j] + d_wl[j]) / 2.0;
        out[2 + j] = r * (d_wr[j] - d_wl[j]) / b;
        out[4 + j] = d_s[j];
        out[6 + j] = d_wr[j];
        out[8 + j] = d_wl[j];
    }
}

void differential_drive_jacobian(double x, double y, double theta, double u1, double u2, double r, double b,
                                 double w_max, int saturation, double *out) {
    double applied[5], d_applied[10], rows[15];
    int i, j;
    differential_drive_applied(u1, u2, r, b, w_max, saturation, applied);
    unicycle_jacobian(x, y, theta, applied[0], applied[1], rows);
    differential_drive_applied_jacobian(u1, u2, r, b, w_max, saturation, d_applied);
    for (i = 0; i < 3; i++) {
        for (j = 0; j < 3; j++) out[5 * i + j] = rows[5 * i + j];
        for (j = 0; j < 2; j++) out[5 * i + 3 + j] = rows[5 * i + 3] * d_applied[j] + rows[5 * i + 4] * d_applied[2 + j];
    }
}

void differential_drive_problems(Problems *p, const ModelState *s) {
    const double r = s->real[VAR_r], b = s->real[VAR_b], w_max = s->real[VAR_w_max];
    const int before = p->count;
    double wheels, turn;
    char a[32], c[32], d[32], e[32];
    require_positive(p, s, VAR_r);
    require_positive(p, s, VAR_b);
    require_positive(p, s, VAR_w_max);
    if (s->integer[VAR_saturation] != 0 && s->integer[VAR_saturation] != 1)
        add_problem(p, BIT(VAR_saturation), "parameter saturation = %d must be 0 (scale) or 1 (clip)",
                    (int)s->integer[VAR_saturation]);
    if (p->count > before) return;
    /* none for which a step of a unit command cannot be finite (as the Python, in the same words) */
    wheels = (1.0 + b / 2.0) / r;
    if (!isfinite(wheels))
        add_problem(p, BIT(VAR_r) | BIT(VAR_b), "parameters r = %s, b = %s: a command of 1 m/s and 1 rad/s turns the "
                    "wheels at (1 + b/2)/r = %s rad/s, which must be finite", format_real(a, r), format_real(c, b),
                    format_real(d, wheels));
    turn = 2.0 * r * w_max / b;
    if (s->integer[VAR_saturation] == 1 && !isfinite(turn))
        add_problem(p, BIT(VAR_r) | BIT(VAR_b) | BIT(VAR_w_max), "parameters r = %s, b = %s, w_max = %s: the clipped "
                    "wheels turn the robot at up to 2*r*w_max/b = %s rad/s, which must be finite", format_real(a, r),
                    format_real(c, b), format_real(d, w_max), format_real(e, turn));
}
