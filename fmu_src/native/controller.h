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

/* the law at the current values, with the memory committed so far */
Command law_evaluate(const ModelState *s);

#endif
