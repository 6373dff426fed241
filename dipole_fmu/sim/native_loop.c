/*
 * The masters' step loop in C (dipole_fmu.sim.compiled): the same FMI calls, in the same order,
 * as FixedStepMaster.run's Python loop, on the FMUs' own function pointers. Python prepares the
 * plan (value references, buffers, function pointers), calls run_steps for a chunk of steps, and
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
#include <stdbool.h>
#include <stddef.h>

typedef void *Component;
typedef int (*GetValues)(Component, const unsigned int *, size_t, void *);
typedef int (*SetValues)(Component, const unsigned int *, size_t, const void *);
typedef int (*GetValues3)(Component, const unsigned int *, size_t, void *, size_t);
typedef int (*SetValues3)(Component, const unsigned int *, size_t, const void *, size_t);
typedef int (*DoStep)(Component, double, double, int);
typedef int (*DoStep3)(Component, double, double, bool, bool *, bool *, bool *, double *);

enum { ELEM_DOUBLE, ELEM_INT32, ELEM_BOOL }; /* a buffer's element */

typedef struct {
    GetValues get;
    SetValues set;
    GetValues3 get3; /* FMI 3.0 (get or get3 is NULL, set or set3) */
    SetValues3 set3;
    Component src, dst;
    const unsigned int *src_vr, *dst_vr;
    size_t n;
    void *buf;     /* the values got (src_elem) */
    void *dst_buf; /* the values set (dst_elem): buf itself when the elements agree */
    int src_index, dst_index; /* components, for the failure */
    int get_call, set_call;   /* indices of the calls' names, for the failure */
    const int *reuse;         /* columns of the previous row holding the values (no get needed), or NULL */
    int src_elem, dst_elem;
} Exchange;

typedef struct {
    GetValues get;
    GetValues3 get3;
    Component c;
    const unsigned int *vr;
    size_t n;
    void *buf;
    int elem;
    const int *columns;
    int index, get_call;
    const void *const *copy; /* where an exchange of this step got each value already (no get needed), or NULL */
} Sampler;

typedef struct {
    DoStep do_step;
    DoStep3 do_step3;
    Component c;
    int index;
    bool *event, *terminate, *early; /* FMI 3.0's out-arguments (Python reads them after a failure) */
    double *last;
} Stepper;

typedef struct {
    int jacobi;
    int n_components;
    const Stepper *steppers;  /* in stepping order */
    const Exchange *exchanges; /* the exchanges into each component, in stepping order */
    const int *first;          /* exchanges into steppers[i]: first[i] .. first[i + 1] - 1 */
    int n_samplers;
    const Sampler *samplers;
    int n_columns;
    double start, step, stop, tail;
    long n;                 /* steps of the run */
    const double *previous; /* the row recorded at t_k0 (what the first step's exchanges may reuse) */
    int n_near;             /* the stop pre-test: columns, goal and squared tolerance (0 columns: none) */
    const int *near_columns;
    const double *near_goal;
    double near_tolerance2;
} Plan;

typedef struct {
    int near;      /* the last row returned may reach the goal: Python's exact test decides */
    int status;    /* 0: no failure; -1: an FMI 3.0 doStep returned fmi3OK without completing its step */
    int component; /* index of the component */
    int call;      /* index of the call's name (Python's list); -1: the doStep */
    double t;
} Failure;

#define FAIL(st, comp, which, time)                                                                          \
    do {                                                                                                     \
        failure->status = (st);                                                                              \
        failure->component = (comp);                                                                         \
        failure->call = (which);                                                                             \
        failure->t = (time);                                                                                 \
        return done;                                                                                         \
    } while (0)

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

/* the exchange's get, or the same values from the row recorded at t (see FixedStepMaster._prepare) */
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

/* Steps k0 .. k1 - 1: row i of `rows` (n_columns doubles) gets the values at t_{k0 + i + 1}, and
   times[i] that time. Returns the steps completed; on a failure, failure->status says which call of
   step k0 + done. */
long run_steps(const Plan *p, long k0, long k1, double *rows, double *times, Failure *failure) {
    long done = 0, k;
    int i, j, status;
    size_t v;
    failure->status = 0;
    failure->near = 0;
    for (k = k0; k < k1; k++, done++) {
        double t = time_at(p, k), t_next = time_at(p, k + 1);
        double h = k < p->n - 1 ? p->step : p->tail;
        double *row = rows + (size_t)done * (size_t)p->n_columns;
        const double *recorded = done ? row - p->n_columns : p->previous;
        times[done] = t_next;
        if (p->jacobi) {
            int n = p->first[p->n_components];
            for (i = 0; i < n; i++) {
                const Exchange *e = &p->exchanges[i];
                if ((status = get_values(e, recorded))) FAIL(status, e->src_index, e->get_call, t);
            }
            for (i = 0; i < n; i++) {
                const Exchange *e = &p->exchanges[i];
                if ((status = set_values(e))) FAIL(status, e->dst_index, e->set_call, t);
            }
            for (i = 0; i < p->n_components; i++) {
                const Stepper *s = &p->steppers[i];
                if ((status = do_step(s, t, h))) FAIL(status, s->index, -1, t);
            }
        } else {
            for (i = 0; i < p->n_components; i++) {
                const Stepper *s = &p->steppers[i];
                for (j = p->first[i]; j < p->first[i + 1]; j++) {
                    const Exchange *e = &p->exchanges[j];
                    if ((status = get_values(e, recorded))) FAIL(status, e->src_index, e->get_call, t);
                    if ((status = set_values(e))) FAIL(status, e->dst_index, e->set_call, t);
                }
                if ((status = do_step(s, t, h))) FAIL(status, s->index, -1, t);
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
        if (p->n_near) { /* conservative: a row is handed over unless its distance is clearly too large */
            double d2 = 0.0;
            for (i = 0; i < p->n_near; i++) {
                double d = row[p->near_columns[i]] - p->near_goal[i];
                d2 += d * d;
            }
            if (!(d2 > p->near_tolerance2)) { /* NaN included */
                failure->near = 1;
                return done + 1;
            }
        }
    }
    return done;
}
