/* The branch logic of the switching laws (see branch_logic.h); mirrors dipole_fmu/core/unicycle.py and brockett.py. */
#include <math.h>

#include "branch_logic.h"

static int unicycle_next_branch(int branch, double r, double d, double misalignment,
                                const UnicycleBranchParameters *g) {
    if (r <= g->r_stop) return UNICYCLE_AT_GOAL;
    if (branch == UNICYCLE_AT_GOAL) branch = BRANCH_UNSET;
    if (branch == UNICYCLE_TURN || (branch == BRANCH_UNSET && g->heading_mode == EXACT_HEADING)) {
        if (fabs(misalignment) > g->align_tol) return UNICYCLE_TURN;
        branch = BRANCH_UNSET;
    }
    if (branch == UNICYCLE_BAND) return fabs(d) <= g->epsilon_exit ? UNICYCLE_BAND : UNICYCLE_REGULAR;
    return fabs(d) <= g->epsilon ? UNICYCLE_BAND : UNICYCLE_REGULAR;
}

int unicycle_decide_branch(int branch, double r, double d, double misalignment, int has_previous,
                           double previous_d, const UnicycleBranchParameters *g) {
    /* the band stepped over between two samples: D changed sign in the regular branch */
    if (branch == UNICYCLE_REGULAR && has_previous && previous_d * d < 0.0 && r > g->r_stop) return UNICYCLE_BAND;
    return unicycle_next_branch(branch, r, d, misalignment, g);
}

static int needs_push_off(double x1, double x3, double band) {
    return fabs(x1) <= band && fabs(x3) >= band * fabs(x1);
}

int brockett_next_branch(int branch, double x1, double x3, double band) {
    if (branch == BROCKETT_REGULAR)  /* latched: only x1 = 0 (or x3/x1 overflowing) ends it */
        return x1 != 0.0 && isfinite(x3 / x1) ? BROCKETT_REGULAR : BROCKETT_PUSH_OFF;
    return needs_push_off(x1, x3, band) ? BROCKETT_PUSH_OFF : BROCKETT_REGULAR;
}
