/*
 * The sweep benchmark's floor (benchmarks/bench_sweep.py, peer "plain-c"): fig3's sweep points
 * without FMI, doing the work a sweep point does. For each point, from its start pose: the
 * controller reset (its hysteresis and sign rule from scratch), then the Gauss-Seidel loop of
 * plain_loop.c (the controller FMU's own model functions and generated formulas, the plant's exact
 * step), and on every recorded row (x, y, theta, u1, u2, branch at t = k h) what the sweep's row
 * needs: the goal test of fig3's [stop] (position within 1e-3, heading within 0.1 rad, the opposite
 * heading accepted; the heading error wrapped as Python's % wraps it), the stall test (u = 0 and the
 * state unchanged for 100 rows), and the statistics (the effort of u1 and u2 held over each step,
 * their extremes, the branch's switches, the path length), in the order RunStatistics adds them.
 *
 *     plain_sweep STEPS H STOP_TIME < points          a line "x0 y0 theta0" a point
 *
 * prints a line a point: status (goal reached, not converged, stalled), steps, time to goal (or
 * nan), distance, heading error, path length, max |u1|, max |u2|, effort of u2, branch switches;
 * stderr: loop_seconds <s> (all points).
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "formulas.h"
#include "model.h"
#include "plain_model.h"

#define PI 3.14159265358979323846
#define STALL_STEPS 100

/* Python's float x % y for y > 0 (the result has the divisor's sign) */
static double py_mod(double x, double y) {
    double m = fmod(x, y);
    if (m != 0.0 && m < 0.0) m += y;
    return m;
}

/* StopCondition.error and .reached (scenario/model.py) of fig3's goal (0, 0, 0) */
static int goal_reached(const double *q, double *distance, double *heading) {
    double dh = py_mod(q[2] - 0.0 + PI, 2 * PI) - PI;
    *distance = hypot(q[0] - 0.0, q[1] - 0.0);
    *heading = fabs(dh) > PI / 2 ? PI - fabs(dh) : fabs(dh); /* the opposite heading accepted */
    return *distance <= 1e-3 && *heading <= 0.1;
}

typedef struct {
    double minimum[2], maximum[2], effort[2], length, last_time, last[6];
    long switches, rows;
} Tally;

/* RunStatistics.add of one row (t, row = x, y, theta, u1, u2, branch) */
static void count(Tally *t, double time, const double *row) {
    int j;
    if (t->rows > 0) {
        const double dt = time - t->last_time;
        double d2 = 0.0, d;
        if (row[5] != t->last[5]) t->switches++;
        for (j = 0; j < 2; j++) t->effort[j] += (t->last[3 + j] * t->last[3 + j]) * dt;
        d = row[0] - t->last[0], d2 += d * d;
        d = row[1] - t->last[1], d2 += d * d;
        t->length += sqrt(d2);
    }
    for (j = 0; j < 2; j++) {
        if (row[3 + j] < t->minimum[j]) t->minimum[j] = row[3 + j];
        if (row[3 + j] > t->maximum[j]) t->maximum[j] = row[3 + j];
    }
    memcpy(t->last, row, sizeof t->last);
    t->last_time = time;
    t->rows++;
}

static double max_abs(double a, double b) { return fabs(a) > fabs(b) ? fabs(a) : fabs(b); }

int main(int argc, char **argv) {
    ModelState s, fresh;
    StepResult result;
    double q[3], next[3], real[N_VARIABLES], row[6], h, stop, start, distance = 0, heading = 0;
    int integer[N_VARIABLES], i;
    long n, k;
    if (argc != 4) {
        fprintf(stderr, "usage: plain_sweep STEPS H STOP_TIME < points\n");
        return 2;
    }
    n = atol(argv[1]);
    h = atof(argv[2]);
    stop = atof(argv[3]);
    memset(&fresh, 0, sizeof fresh);
    for (i = 0; i < N_VARIABLES; i++) { /* the FMU's start values: fig3's gains */
        fresh.real[i] = model_variables[i].start;
        fresh.integer[i] = (int)model_variables[i].start;
    }
    fresh.interface = INTERFACE_CO_SIMULATION;
    start = seconds_now();
    while (scanf("%lf %lf %lf", &q[0], &q[1], &q[2]) == 3) {
        Tally t = {{INFINITY, INFINITY}, {-INFINITY, -INFINITY}, {0, 0}, 0, 0, {0}, 0, 0};
        const char *status = "not converged";
        double last_state[3] = {0, 0, 0};
        long still = 0;
        int reached = 0;
        s = fresh;
        model_reset(&s);
        s.mode = MODE_STEP;
        model_initialization_done(&s);
        for (k = 0;; k++) { /* a row at t_k, then (short of the stop time and the goal) a step */
            const double time = k == n ? stop : (double)k * h;
            s.real[VAR_x] = q[0], model_changed(&s, VAR_x);
            s.real[VAR_y] = q[1], model_changed(&s, VAR_y);
            s.real[VAR_theta] = q[2], model_changed(&s, VAR_theta);
            model_outputs(&s, real, integer);
            row[0] = q[0], row[1] = q[1], row[2] = q[2];
            row[3] = real[VAR_u1], row[4] = real[VAR_u2], row[5] = (double)integer[VAR_branch];
            count(&t, time, row);
            reached = goal_reached(q, &distance, &heading);
            if (reached) {
                status = "goal reached";
                break;
            }
            /* GoalTest's stall count: u = 0 and the state unchanged since the row before */
            if (k > 0 && row[3] == 0 && row[4] == 0 && q[0] == last_state[0] && q[1] == last_state[1] &&
                q[2] == last_state[2]) {
                if (++still >= STALL_STEPS) {
                    status = "stalled";
                    break;
                }
            } else {
                still = 0;
            }
            memcpy(last_state, q, sizeof q);
            if (k == n) break;
            model_advance(&s, time, h, &result);
            unicycle_step(q[0], q[1], q[2], real[VAR_u1], real[VAR_u2], h, next);
            memcpy(q, next, sizeof q);
        }
        printf("%s,%ld,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%ld\n", status, t.rows - 1,
               reached ? t.last_time : NAN, distance, heading, t.length, max_abs(t.minimum[0], t.maximum[0]),
               max_abs(t.minimum[1], t.maximum[1]), t.effort[1], t.switches);
    }
    fprintf(stderr, "loop_seconds %.9f\n", seconds_now() - start);
    return 0;
}
