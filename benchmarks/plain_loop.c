/*
 * The benchmark's floor (benchmarks/bench_cosim.py, engine "plain-c"): the fig3 closed loop without
 * FMI. The unicycle controller's own model functions (model.h: the inputs stored, model_outputs
 * evaluating the law (12)/(13) with its hysteresis and sign rule, model_advance committing the
 * branch) and the plant's exact step (formulas.c's unicycle_step), compiled from the sources the
 * native DipoleUnicycleController FMU ships: the same generated formulas and branch logic the FMUs
 * run, so its final state equals the co-simulation's bit for bit, and the loop time is what the
 * mathematics costs. No parameter checks, no value references, no modes, no copies.
 *
 *     plain_loop STEPS H X0 Y0 THETA0     prints the final x, y, theta; stderr: loop_seconds <s>
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "formulas.h"
#include "model.h"
#include "plain_model.h"

int main(int argc, char **argv) {
    ModelState s;
    StepResult result;
    double q[3], next[3], real[N_VARIABLES], h, start;
    int integer[N_VARIABLES], i;
    long n, k;
    if (argc != 6) {
        fprintf(stderr, "usage: plain_loop STEPS H X0 Y0 THETA0\n");
        return 2;
    }
    n = atol(argv[1]);
    h = atof(argv[2]);
    q[0] = atof(argv[3]), q[1] = atof(argv[4]), q[2] = atof(argv[5]);
    memset(&s, 0, sizeof s);
    for (i = 0; i < N_VARIABLES; i++) { /* the FMU's start values: fig3's gains */
        s.real[i] = model_variables[i].start;
        s.integer[i] = (int)model_variables[i].start;
    }
    s.interface = INTERFACE_CO_SIMULATION;
    model_reset(&s);
    s.mode = MODE_STEP;
    model_initialization_done(&s);
    start = seconds_now();
    for (k = 0; k < n; k++) { /* Gauss-Seidel: the plant's state into the law, the law's command into the plant */
        s.real[VAR_x] = q[0], model_changed(&s, VAR_x);
        s.real[VAR_y] = q[1], model_changed(&s, VAR_y);
        s.real[VAR_theta] = q[2], model_changed(&s, VAR_theta);
        model_outputs(&s, real, integer);
        model_advance(&s, (double)k * h, h, &result);
        unicycle_step(q[0], q[1], q[2], real[VAR_u1], real[VAR_u2], h, next);
        memcpy(q, next, sizeof q);
    }
    fprintf(stderr, "loop_seconds %.9f\n", seconds_now() - start);
    printf("%.17g,%.17g,%.17g\n", q[0], q[1], q[2]);
    return 0;
}
