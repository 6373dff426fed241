/* The branch logic of the switching laws, for the native FMUs: the same decisions as
   dipole_fmu.core.unicycle.decide_branch / next_branch and dipole_fmu.core.brockett.next_branch
   (tests/test_branch_logic.py feeds both the same long random sequences). */
#ifndef DIPOLE_BRANCH_LOGIC_H
#define DIPOLE_BRANCH_LOGIC_H

enum { BRANCH_UNSET = -1 };
enum { UNICYCLE_REGULAR = 0, UNICYCLE_BAND = 1, UNICYCLE_TURN = 2, UNICYCLE_AT_GOAL = 3 };
enum { BROCKETT_REGULAR = 0, BROCKETT_PUSH_OFF = 1 };
enum { POLAR_REGULAR = 0, POLAR_SATURATED = 1, POLAR_AT_GOAL = 2 }; /* (decided by its formula) */
enum { PAPER_HEADING = 0, EXACT_HEADING = 1 };

typedef struct {
    double epsilon, epsilon_exit, align_tol, r_stop;
    int heading_mode;
} UnicycleBranchParameters;

/* has_previous = 0: no previous decision (previous_d is ignored) */
int unicycle_decide_branch(int branch, double r, double d, double misalignment, int has_previous,
                           double previous_d, const UnicycleBranchParameters *g);

int brockett_next_branch(int branch, double x1, double x3, double band);

#endif
