/*
 * What the two controllers share (controller.c): the memory rule of dipole_fmu.fmu.controllers
 * (README, "When the controller commits its branch"). Each law (unicycle_controller.c,
 * brockett_controller.c) gives its evaluation and its outputs as a ControllerLaw, and its
 * parameter checks (model_parameter_problems).
 */
#ifndef DIPOLE_CONTROLLER_H
#define DIPOLE_CONTROLLER_H

#include "model.h"

/* One evaluation of a law: its Real outputs (u1, u2, h and, for the unicycle, D) and the branch. */
typedef struct {
    double value[4];
    int branch;
} Command;

typedef struct {
    /* the law at the current values, with the memory committed so far */
    Command (*evaluate)(const ModelState *s);
    int n_outputs;    /* Real outputs, in the order of Command.value */
    int outputs[4];   /* their value references */
    int last_branch;  /* the branches are 0 .. last_branch */
    int remembers_d;  /* value[3] is the D that the next decision compares with (the unicycle's sign rule) */
} ControllerLaw;

extern const ControllerLaw controller_law;

#endif
