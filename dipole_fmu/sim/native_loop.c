/*
 * The masters' step loop in C (dipole_fmu.sim.compiled): the master's schedule (the list of gets,
 * sets and doSteps of one step that FixedStepMaster.run's Python loop runs too) and the recorded
 * gets, on the FMUs' own function pointers. Python prepares the plan (the schedule, value
 * references, buffers, function pointers), calls run_steps for a chunk of steps, and
 * hands the rows it returns to the result writer; a status other than fmi2OK ends the chunk with
 * the step, the component and the call, which Python turns into its usual MasterError.
 *
 * FMI 2.0 and 3.0: a get, a set or a doStep is either version's function (the other pointer is
 * NULL): FMI 3.0's gets and sets take the count of values once more, its doStep reports through four
 * out-arguments (a step that returned fmi3OK without completing, terminateSimulation, earlyReturn
 * or eventHandlingNeeded, ends the chunk with status -1). The buffers hold doubles (Real, Float64),
 * 32-bit ints (FMI 2.0's Integer, Enumeration and Boolean, FMI 3.0's Int32) or bytes (fmi3Boolean);
 * an exchange between two of them converts (Boolean to Boolean across the versions).
 */
#define _POSIX_C_SOURCE 199309L /* (clock_gettime) */
#include <math.h>
#include <stdbool.h>
#include <stddef.h>
#include <string.h>
#include <time.h>

typedef void *Component;
typedef int (*GetValues)(Component, const unsigned int *, size_t, void *);
typedef int (*SetValues)(Component, const unsigned int *, size_t, const void *);
typedef int (*GetValues3)(Component, const unsigned int *, size_t, void *, size_t);
typedef int (*SetValues3)(Component, const unsigned int *, size_t, const void *, size_t);
typedef int (*DoStep)(Component, double, double, int);
typedef int (*DoStep3)(Component, double, double, bool, bool *, bool *, bool *, double *);
typedef int (*Reset)(Component);
typedef int (*SetupExperiment)(Component, int, double, double, int, double);
typedef int (*EnterInitialization)(Component);
typedef int (*EnterInitialization3)(Component, bool, double, double, bool, double);
typedef int (*ExitInitialization)(Component);

/* Generated from compiled.py (one definition for C and ctypes): a buffer's element (ELEMENTS), a
   schedule's operations (OPERATION_CODES) and the structs (STRUCTS). */
@DEFINITIONS@

#define FAIL(st, comp, which, time)                                                                          \
    do {                                                                                                     \
        failure->status = (st);                                                                              \
        failure->component = (comp);                                                                         \
        failure->call = (which);                                                                             \
        failure->t = (time);                                                                                 \
        return done;                                                                                         \
    } while (0)

/* math.pi, the double nearest pi */
#define PI 3.141592653589793

/* the stop pre-test of a row: 0 only when the goal is clearly out of reach (by a margin far above
   rounding), so the exact test (Python's) sees every row it could accept. The distance of the
   position columns (or the whole state), then with a heading column its error wrapped to [-pi, pi)
   as Python's (h - goal + pi) % (2 pi) - pi is, and the opposite-heading rule */
static int near_goal(const Plan *p, const double *row) {
    double d2 = 0.0, r, dh;
    int i;
    for (i = 0; i < p->n_near; i++) {
        double d = row[p->near_columns[i]] - p->near_goal[i];
        d2 += d * d;
    }
    if (d2 > p->near_tolerance2) return 0;
    if (p->near_heading < 0) return 1; /* (a NaN distance included) */
    r = fmod(row[p->near_heading] - p->near_heading_goal + PI, 2 * PI);
    if (r < 0) r += 2 * PI; /* Python's % takes the sign of the divisor */
    dh = fabs(r - PI);
    if (p->near_opposite && dh > PI / 2) dh = PI - dh;
    return !(dh > p->near_heading_tolerance); /* NaN included */
}

static double time_at(const Plan *p, long k) { return k == p->n ? p->stop : p->start + (double)k * p->step; }

/* element v of a buffer, as a double (a recorded value) */
static double element(const void *buf, int elem, size_t v) {
    if (elem == ELEM_DOUBLE) return ((const double *)buf)[v];
    return elem == ELEM_INT32 ? (double)((const int *)buf)[v] : (double)((const bool *)buf)[v];
}

static void set_element(void *buf, int elem, size_t v, double value) {
    if (elem == ELEM_DOUBLE) ((double *)buf)[v] = value;
    else if (elem == ELEM_INT32) ((int *)buf)[v] = (int)value;
    else ((bool *)buf)[v] = value != 0.0;
}

/* the exchange's get, or the same values from the row recorded at t (see schedule.py: share_values) */
static int get_values(const Exchange *e, const double *recorded) {
    size_t v;
    if (!e->reuse) return e->get3 ? e->get3(e->src, e->src_vr, e->n, e->buf, e->n) : e->get(e->src, e->src_vr, e->n, e->buf);
    for (v = 0; v < e->n; v++) set_element(e->buf, e->src_elem, v, recorded[e->reuse[v]]);
    return 0;
}

/* the exchange's set, its values converted first where the destination's element differs */
static int set_values(const Exchange *e) {
    size_t v;
    if (e->dst_buf != e->buf)
        for (v = 0; v < e->n; v++) set_element(e->dst_buf, e->dst_elem, v, element(e->buf, e->src_elem, v));
    return e->set3 ? e->set3(e->dst, e->dst_vr, e->n, e->dst_buf, e->n) : e->set(e->dst, e->dst_vr, e->n, e->dst_buf);
}

/* the doStep; -1: an FMI 3.0 step returned fmi3OK without completing */
static int do_step(const Stepper *s, double t, double h) {
    int status;
    if (!s->do_step3) return s->do_step(s->c, t, h, 1);
    status = s->do_step3(s->c, t, h, true, s->event, s->terminate, s->early, s->last);
    if (status == 0 && (*s->event || *s->terminate || *s->early)) return -1;
    return status;
}

static int get_samples(const Sampler *s) {
    return s->get3 ? s->get3(s->c, s->vr, s->n, s->buf, s->n) : s->get(s->c, s->vr, s->n, s->buf);
}

/* Steps k0 .. k1 - 1 (at most `capacity`, the rows `rows` and `times` hold): row i of `rows`
   (n_columns doubles) gets the values at t_{k0 + i + 1}, and times[i] that time. Returns the steps
   completed; on a failure, failure->status says which call of step k0 + done. */
long run_steps(const Plan *p, long k0, long k1, double *rows, double *times, long capacity, Failure *failure) {
    long done = 0, k;
    int i, status;
    size_t v;
    failure->status = 0;
    failure->near = 0;
    if (k1 - k0 > capacity) k1 = k0 + capacity; /* never past the row buffer */
    for (k = k0; k < k1; k++, done++) {
        double t = time_at(p, k), t_next = time_at(p, k + 1);
        double h = k < p->n - 1 ? p->step : p->tail;
        double *row = rows + (size_t)done * (size_t)p->n_columns;
        const double *recorded = done ? row - p->n_columns : p->previous;
        times[done] = t_next;
        for (i = 0; i < p->n_operations; i++) { /* the master's schedule */
            const Operation *op = &p->operations[i];
            if (op->code == OP_STEP) {
                const Stepper *s = &p->steppers[op->index];
                if ((status = do_step(s, t, h))) FAIL(status, s->index, -1, t);
            } else if (op->code == OP_GET) {
                const Exchange *e = &p->exchanges[op->index];
                if ((status = get_values(e, recorded))) FAIL(status, e->src_index, e->get_call, t);
            } else {
                const Exchange *e = &p->exchanges[op->index];
                if ((status = set_values(e))) FAIL(status, e->dst_index, e->set_call, t);
            }
        }
        for (i = 0; i < p->n_samplers; i++) {
            const Sampler *s = &p->samplers[i];
            if (s->copy) {
                for (v = 0; v < s->n; v++) row[s->columns[v]] = element(s->copy[v], s->elem, 0);
                continue;
            }
            /* (the step itself was completed: Python counts it when the failing call is a sampler's) */
            if ((status = get_samples(s))) FAIL(status, s->index, s->get_call, t_next);
            for (v = 0; v < s->n; v++) row[s->columns[v]] = element(s->buf, s->elem, v);
        }
        if (p->n_near && near_goal(p, row)) {
            failure->near = 1;
            return done + 1;
        }
    }
    return done;
}

/* RunStatistics.add (statistics.py) of n rows (times[i], rows + i * n_columns), the same operations
   in the same order as row by row in Python (and as its numpy add_block): the branch columns'
   changes, the effort of each input held over the step, the extremes (the first of equal values, a
   NaN remembered), the path lengths (the square root of the sum of squares, column by column) */
void count_rows(Tally *t, const double *times, const double *rows, long n) {
    long k;
    int i, j;
    for (k = 0; k < n; k++) {
        const double *row = rows + (size_t)k * (size_t)t->n_columns;
        const double *last = t->last;
        if (t->rows > 0) {
            const double dt = times[k] - t->last_time;
            for (j = 0; j < t->n_switch; j++)
                if (row[t->switch_columns[j]] != last[t->switch_columns[j]]) t->switches[j]++;
            for (j = 0; j < t->n_inputs; j++) {
                const double held = last[t->inputs[j]];
                t->effort[j] += (held * held) * dt;
            }
            for (j = 0; j < t->n_paths; j++) {
                double d2 = 0.0;
                for (i = t->path_start[j]; i < t->path_start[j + 1]; i++) {
                    const double d = row[t->path_columns[i]] - last[t->path_columns[i]];
                    d2 += d * d;
                }
                t->length[j] += sqrt(d2);
            }
        }
        for (j = 0; j < t->n_extreme; j++) {
            const double v = row[t->extreme[j]];
            if (v < t->minimum[j]) t->minimum[j] = v;
            if (v > t->maximum[j]) t->maximum[j] = v;
            if (v != v) t->nan[j] = 1;
        }
        for (i = 0; i < t->n_columns; i++) t->last[i] = row[i];
        t->last_time = times[k];
        t->rows++;
    }
}

/* GoalTest.scan (stop.py) of n rows the prefilter found far from the goal: the rows in a row whose
   state (columns `state`) equals the row before's and whose inputs are all 0, counted from *still
   (the count so far) and last (the state of the row before; none when *has_last is 0), as the test
   counts them row by row. Returns the index of the first row whose count reaches stall_steps (n:
   none), having counted the rows before it (*still, last and *has_last updated). Exact: it compares
   values, it computes none (-0.0 equals 0.0; NaN equals nothing). */
long scan_stall(const double *rows, long n, int n_columns, const int *state, int n_state, const int *inputs,
                int n_inputs, long stall_steps, long *still, double *last, int *has_last) {
    long k, count = *still;
    int i;
    for (k = 0; k < n; k++) {
        const double *row = rows + (size_t)k * (size_t)n_columns;
        int unchanged = *has_last;
        for (i = 0; unchanged && i < n_state; i++) unchanged = row[state[i]] == last[i];
        for (i = 0; unchanged && i < n_inputs; i++) unchanged = row[inputs[i]] == 0.0;
        count = unchanged ? count + 1 : 0;
        if (count >= stall_steps) return k; /* (the rows before it counted) */
        *still = count;
        for (i = 0; i < n_state; i++) last[i] = row[state[i]];
        *has_last = 1;
    }
    return n;
}

/* ---- a sweep batch's points on one set of instances (dipole_fmu.sweep.batch) ---------------- */

static double seconds_now(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t); /* (Python's time.perf_counter on Linux) */
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

/* Python's float x % y: fmod with the divisor's sign (CPython's float_rem) */
static double py_mod(double x, double y) {
    double m = fmod(x, y);
    if (m != 0.0) {
        if ((y < 0) != (m < 0)) m += y;
    } else {
        m = copysign(0.0, y);
    }
    return m;
}

/* StopCondition.reached (scenario/model.py) of a row: 1 reached, 0 not, -1 undecided: the distance
   within 1e-12 of its tolerance, where C's hypot (or a sum in another order) may round otherwise
   than Python's math.hypot: Python's path decides those. The heading's error is Python's, exactly. */
static int goal_reached(const Batch *b, const double *row) {
    double distance, margin;
    int i;
    if (b->goal == 1) {
        const double dh = py_mod(row[b->state[2]] - b->goal_values[2] + PI, 2 * PI) - PI;
        const double heading = b->opposite && fabs(dh) > PI / 2 ? PI - fabs(dh) : fabs(dh);
        if (!(heading <= b->heading_tolerance)) return 0; /* (NaN included) */
        distance = hypot(row[b->state[0]] - b->goal_values[0], row[b->state[1]] - b->goal_values[1]);
    } else {
        double sum = 0.0;
        for (i = 0; i < b->n_state; i++) {
            const double d = row[b->state[i]] - b->goal_values[i];
            sum += d * d;
        }
        distance = sqrt(sum);
    }
    margin = 1e-12 * b->tolerance;
    if (distance <= b->tolerance - margin) return 1;
    if (!(distance <= b->tolerance + margin)) return 0; /* (NaN included) */
    return -1;
}

static int set_start_value(const Instance *in, const Setter *s, double value) {
    double d = value;
    int i = (int)value;
    bool flag = value != 0.0;
    const void *buf = s->elem == ELEM_DOUBLE ? (const void *)&d : s->elem == ELEM_INT32 ? (const void *)&i : (const void *)&flag;
    return s->set3 ? s->set3(in->c, &s->vr, 1, buf, 1) : s->set(in->c, &s->vr, 1, buf);
}

/* the master's _initialize: each component (the scenario's order) to initialization mode with its
   start values, the connections propagated, initialization mode left (the stepping order), the
   connections propagated again; 0 or the first status that is not OK */
static int initialize(const Batch *b, const double *values) {
    const Plan *p = b->plan;
    int j, k, status, pass;
    for (j = 0; j < b->n_instances; j++) {
        const Instance *in = &b->instances[b->initialization_order[j]];
        if (in->fmi3)
            status = ((EnterInitialization3)in->enter_initialization)(in->c, false, 0.0, b->start, true, b->stop);
        else if (!(status = ((SetupExperiment)in->setup_experiment)(in->c, 0, 0.0, b->start, 1, b->stop)))
            status = ((EnterInitialization)in->enter_initialization)(in->c);
        if (status) return status;
        for (k = b->setter_start[j]; k < b->setter_start[j + 1]; k++)
            if ((status = set_start_value(in, &b->setters[k], values[k]))) return status;
    }
    for (pass = 0; pass < 2; pass++) {
        for (k = 0; k < b->n_exchanges; k++) {
            const Exchange *e = &p->exchanges[k];
            status = e->get3 ? e->get3(e->src, e->src_vr, e->n, e->buf, e->n) : e->get(e->src, e->src_vr, e->n, e->buf);
            if (status || (status = set_values(e))) return status;
        }
        for (j = 0; pass == 0 && j < b->n_instances; j++)
            if ((status = ((ExitInitialization)b->instances[j].exit_initialization)(b->instances[j].c))) return status;
    }
    return 0;
}

/* RunStatistics' accumulators from scratch */
static void clear_tally(Tally *t) {
    int j;
    t->rows = 0;
    t->last_time = 0.0;
    for (j = 0; j < t->n_inputs; j++) t->effort[j] = 0.0;
    for (j = 0; j < t->n_extreme; j++) t->minimum[j] = INFINITY, t->maximum[j] = -INFINITY, t->nan[j] = 0;
    for (j = 0; j < t->n_switch; j++) t->switches[j] = 0;
    for (j = 0; j < t->n_paths; j++) t->length[j] = 0.0;
}

/* a recorded row counted and tested as GoalTest tests it (the goal, then the stall count): the
   point's BATCH_* status when the run ends on it, else -1 */
static int row_ends(const Batch *b, double t, const double *row, long *still, double *last_state, int *has_last) {
    int i, unchanged, verdict;
    count_rows(b->tally, &t, row, 1);
    if (b->goal) {
        if ((verdict = goal_reached(b, row))) return verdict > 0 ? BATCH_GOAL_REACHED : BATCH_UNDECIDED;
        if (b->n_inputs) {
            unchanged = *has_last;
            for (i = 0; unchanged && i < b->n_state; i++) unchanged = row[b->state[i]] == last_state[i];
            for (i = 0; unchanged && i < b->n_inputs; i++) unchanged = row[b->inputs[i]] == 0.0;
            *still = unchanged ? *still + 1 : 0;
            for (i = 0; i < b->n_state; i++) last_state[i] = row[b->state[i]];
            *has_last = 1;
            if (*still >= b->stall_steps) return BATCH_STALLED;
        }
    }
    return -1;
}

/* Points after points on the batch's instances: each reset, initialized with its `values` (a row of
   n_setters a point), recorded at t0 and stepped by run_steps to its stop time, its goal or its
   stall, or until its time limit, its rows counted and tested as the Python path does it. A point's
   outcome in out[i], its last row, tallies (effort, extremes, switches, path lengths) in the out_
   arrays at row i. Returns the points done: fewer than n_points after one whose FMI call failed
   (its status BATCH_FAILED, *failure the loop's): its instances must be reset or made anew before
   the rest; failure->component is -1 when the failing call was the reset's, the initialization's or
   the first row's. */
long run_batch(const Batch *b, const double *values, long n_points, Outcome *out, double *out_rows, double *out_effort,
               double *out_minimum, double *out_maximum, int *out_nan, long *out_switches, double *out_length,
               Failure *failure) {
    const Plan *p = b->plan;
    Tally *t = b->tally;
    const size_t nc = (size_t)p->n_columns;
    long point;
    int i, j;
    for (point = 0; point < n_points; point++) {
        Outcome *o = &out[point];
        const double started = seconds_now(), deadline = started + b->timeout;
        double last_state[16], loop_started;
        long still = 0, k = 0;
        int has_last = 0, status = 0, ended = -1;
        o->status = BATCH_FAILED, o->rows = 0, o->last_time = b->start, o->loop = 0.0;
        failure->status = 0;
        for (j = 0; !status && j < b->n_instances; j++)
            status = ((Reset)b->instances[j].reset)(b->instances[j].c);
        if (!status) status = initialize(b, values + (size_t)point * (size_t)b->n_setters);
        for (i = 0; !status && i < p->n_samplers; i++) { /* the row at t0 (every value got) */
            const Sampler *s = &p->samplers[i];
            size_t v;
            if ((status = get_samples(s))) break;
            for (v = 0; v < s->n; v++) b->previous[s->columns[v]] = element(s->buf, s->elem, v);
        }
        if (status) { /* (reset, initialization or the row at t0: which component's call is not said) */
            failure->status = status;
            failure->component = -1;
            o->wall = seconds_now() - started;
            return point + 1;
        }
        clear_tally(t);
        ended = row_ends(b, p->start, b->previous, &still, last_state, &has_last);
        loop_started = seconds_now();
        while (ended < 0 && k < p->n) {
            long asked, done;
            if (seconds_now() >= deadline) {
                ended = BATCH_TIMEOUT;
                break;
            }
            asked = p->n - k < b->capacity ? p->n - k : b->capacity;
            done = run_steps(p, k, k + asked, b->rows, b->times, b->capacity, failure);
            for (i = 0; ended < 0 && i < done; i++)
                ended = row_ends(b, b->times[i], b->rows + (size_t)i * nc, &still, last_state, &has_last);
            if (ended < 0 && failure->status) {
                o->rows = t->rows, o->last_time = t->last_time;
                o->loop = seconds_now() - loop_started;
                o->wall = seconds_now() - started;
                return point + 1;
            }
            if (done) memcpy(b->previous, b->rows + (size_t)(done - 1) * nc, nc * sizeof(double));
            k += done;
        }
        o->status = ended < 0 ? BATCH_COMPLETED : ended;
        o->rows = t->rows, o->last_time = t->last_time;
        memcpy(out_rows + (size_t)point * nc, t->last, nc * sizeof(double));
        for (j = 0; j < t->n_inputs; j++) out_effort[(size_t)point * (size_t)t->n_inputs + (size_t)j] = t->effort[j];
        for (j = 0; j < t->n_extreme; j++) {
            const size_t at = (size_t)point * (size_t)t->n_extreme + (size_t)j;
            out_minimum[at] = t->minimum[j], out_maximum[at] = t->maximum[j], out_nan[at] = t->nan[j];
        }
        for (j = 0; j < t->n_switch; j++) out_switches[(size_t)point * (size_t)t->n_switch + (size_t)j] = t->switches[j];
        for (j = 0; j < t->n_paths; j++) out_length[(size_t)point * (size_t)t->n_paths + (size_t)j] = t->length[j];
        o->loop = seconds_now() - loop_started;
        o->wall = seconds_now() - started;
    }
    return n_points;
}
