/*
 * What the controllers share (controller.c): the memory rule of dipole_fmu.fmu.controllers
 * (README, "When the controller commits its branch"). Each law (unicycle_controller.c,
 * brockett_controller.c, polar_controller.c) gives its evaluation (law_evaluate) and its parameter
 * checks (model_parameter_problems); what its outputs are comes from its declaration
 * (model_config.h: N_COMMAND, COMMAND_OUTPUTS, LAST_BRANCH, COMMAND_MEMORY).
 */
#ifndef DIPOLE_CONTROLLER_H
#define DIPOLE_CONTROLLER_H

#include "model.h"

/* One evaluation of a law: its Real outputs (in the order of COMMAND_OUTPUTS) and the branch. */
typedef struct {
    double value[N_COMMAND];
    int branch;
} Command;

/* the law at the current values: hold 0, its branch decided from the latched one with the memory
   committed so far (co-simulation, and Model Exchange's event mode); hold 1, on the latched branch
   (Model Exchange between events: the branch changes only at an event) */
Command law_evaluate(const ModelState *s, int hold);
/* Model Exchange: the N_EVENT_INDICATORS event indicators of the latched branch (each changes
   sign where the law would leave it; 1 where none applies) */
void law_event_indicators(const ModelState *s, double *z);
/* the law's Jacobian on `branch` (held): its N_COMMAND Real outputs by its inputs, row by row */
void law_jacobian(const ModelState *s, int branch, double *J);
/* rows of derivatives by a goal-frame pose (n rows of 3) as rows by the world pose: the goal frame
   is the world's rotated by theta_goal (as dipole_fmu.core.unicycle.rows_to_world) */
void to_world(const double *rows, int n, double theta_goal, double *out);

#endif
