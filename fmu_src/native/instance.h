/*
 * The FMI layer of every native FMU (co-simulation and Model Exchange), the same for FMI 2.0 and FMI 3.0 (instance.c):
 * one instance, its FMI modes, values by value reference, refusals, doStep and the FMU state,
 * over the narrow model interface of model.h. The FMI layers (fmi2_functions.c, fmi3_functions.c) are
 * thin: they name the calls of their standard, convert its types, and route messages to its
 * logger; every rule is here, once.
 *
 * The contract (the same as the pythonfmu FMUs of the same model): a refused call (a non-finite
 * input or step, a fixed parameter after initialization, a gain out of range, an invalid restored
 * state, a bad value reference, a call in the wrong mode) logs a message naming the variable or
 * the call and returns STATUS_ERROR; nothing changes, and the instance stays usable (both
 * standards also allow a reset or restoring a saved state). Only an injected fault of the
 * fault-injection plant returns STATUS_FATAL. No global mutable state: every instance is one
 * allocation.
 */
#ifndef DIPOLE_INSTANCE_H
#define DIPOLE_INSTANCE_H

#include <stddef.h>

#include "model.h"

typedef struct Instance Instance;

/* how an FMI layer hands a message to its host's logger */
typedef void (*LogFunction)(Instance *c, Status status, const char *category, const char *message);

struct Instance {
    char *instance_name;
    int version;     /* the FMI version of the layer: 2 or 3 (what differs between them is decided by it) */
    const char *fmi; /* "fmi2" or "fmi3": the prefix of the call names in messages */
    LogFunction log;
    int logging_on;
    int fatal; /* a fatal status was returned: no call is accepted but freeing the instance */
    void *states; /* the FMU states this instance handed out and has not freed (a list) */
    ModelState s;
};

/* The calls whose allowed modes the standard fixes (the Reference-FMUs' masks, co-simulation, no
   event mode): a call outside them is refused, naming the call and the mode. */
typedef enum { CALL_SETUP_EXPERIMENT, CALL_ENTER_INITIALIZATION, CALL_EXIT_INITIALIZATION, CALL_TERMINATE,
               CALL_GET, CALL_STATUS, CALL_ENTER_EVENT_MODE, CALL_UPDATE_DISCRETE_STATES,
               CALL_ENTER_CONTINUOUS_TIME_MODE, CALL_COMPLETED_INTEGRATOR_STEP, CALL_SET_TIME,
               CALL_SET_CONTINUOUS_STATES, CALL_GET_EVENT_INDICATORS, CALL_GET_CONTINUOUS_STATES,
               CALL_GET_DERIVATIVES, CALL_GET_NOMINALS } Call;
/* 1 if `call` (its full name in messages) is allowed in the current mode, else refused (0) */
int instance_allows(Instance *c, Call call, const char *name);

/* A new instance of `size` bytes (an FMI layer's own struct, whose first member is the Instance),
   zeroed, with its name copied, its values at their starts and the Interface it serves; NULL if
   out of memory. */
Instance *instance_new(size_t size, const char *name, int version, int interface, LogFunction log, int logging_on);
/* the prefix of an FMI version's call names: "fmi2" or "fmi3" */
const char *fmi_prefix(int version);
void instance_free(Instance *c);

/* a message to the host (OK messages only with logging on); the model name comes first */
void log_message(Instance *c, Status status, const char *format, ...);
/* log with STATUS_ERROR and return it */
Status refuse(Instance *c, const char *format, ...);
/* the instance, or NULL after a fatal status (refused with a message) or for a null instance */
Instance *usable(void *component, const char *call);
#define USABLE(call) Instance *c = usable(component, call); if (!c) return (int)STATUS_ERROR

/* the modes: enter and exit initialization, terminate, reset (FMI 2.0's setup experiment gives the
   start time, FMI 3.0's enter initialization) */
Status instance_setup_experiment(Instance *c, double start_time);
Status instance_enter_initialization(Instance *c, double start_time);
Status instance_exit_initialization(Instance *c);
Status instance_terminate(Instance *c);
void instance_reset(Instance *c);

/* values of one type ("Real" or "Integer" by the model's declaration; `type` names it in
   messages as the standard does): real or integer is the array, the other NULL */
Status instance_get(Instance *c, const char *call, int want_integer, const char *type, const unsigned int vr[],
                    size_t nvr, double *real, int *integer);
Status instance_set(Instance *c, const char *call, int want_integer, const char *type, const unsigned int vr[],
                    size_t nvr, const double *real, const int *integer);
/* a type the model has no variable of: any value reference is refused */
Status instance_no_such_type(Instance *c, const char *call, const char *type, const unsigned int vr[], size_t nvr);

Status instance_do_step(Instance *c, double t, double h);

/* Directional derivatives (FMI 2.0's fmi2GetDirectionalDerivative, FMI 3.0's
   fmi3GetDirectionalDerivative and, with adjoint 1, fmi3GetAdjointDerivative): sensitivity =
   J seed (adjoint: J^T seed) of the unknowns by the knowns (model_jacobian): outputs by inputs, and
   in Model Exchange also the state derivatives, and the states as knowns. The seed has one value
   per known (adjoint: per unknown), the sensitivity one per unknown (adjoint: per known). */
Status instance_directional_derivative(Instance *c, const char *call, const unsigned int unknowns[], size_t n_unknowns,
                                       const unsigned int knowns[], size_t n_knowns, const double seed[],
                                       double sensitivity[], int adjoint);

/* Model Exchange (an instance of INTERFACE_MODEL_EXCHANGE; `call` names the call in messages). After
   initialization the instance is in event mode; an event update decides the discrete states (the
   controllers' branch) from the current values, and reports what FMI 2.0's fmi2EventInfo and FMI
   3.0's fmi3UpdateDiscreteStates report (no time events, no state reinitialization). */
typedef struct {
    int discrete_states_need_update, terminate_simulation, nominals_changed, values_changed, next_event_time_defined;
    double next_event_time;
} EventUpdate;
Status instance_enter_event_mode(Instance *c, const char *call);
Status instance_update_discrete_states(Instance *c, const char *call, EventUpdate *update);
Status instance_enter_continuous_time_mode(Instance *c, const char *call);
Status instance_completed_integrator_step(Instance *c, const char *call, int *enter_event_mode, int *terminate);
Status instance_set_time(Instance *c, const char *call, double time);
Status instance_set_continuous_states(Instance *c, const char *call, const double x[], size_t nx);
Status instance_get_continuous_states(Instance *c, const char *call, double x[], size_t nx);
Status instance_get_nominals(Instance *c, const char *call, double x[], size_t nx);
Status instance_get_derivatives(Instance *c, const char *call, double dx[], size_t nx);
Status instance_get_event_indicators(Instance *c, const char *call, double z[], size_t nz);

/* fmi2GetStatus and its kin (FMI 2.0): `type` 0 Status, 1 Real, 2 Integer, 3 Boolean, 4 String; only
   fmi2LastSuccessfulTime (Real) and fmi2Terminated (Boolean) are available, as doStep never
   returns fmi2Pending */
Status instance_status(Instance *c, const char *call, int type, int kind, double *real, int *boolean);

/* FMU states: a copy of the ModelState behind a header (whose state it is), held by the instance
   that made it until freed (a pointer it did not hand out is refused, never read); `call` names
   the call */
Status instance_get_state(Instance *c, const char *call, void **state);
Status instance_set_state(Instance *c, const char *call, const void *state);
Status instance_free_state(Instance *c, const char *call, void **state);
Status instance_state_size(Instance *c, const char *call, const void *state, size_t *size);
Status instance_serialize_state(Instance *c, const char *call, const void *state, unsigned char *out, size_t size);
Status instance_deserialize_state(Instance *c, const char *call, const unsigned char *in, size_t size, void **state);

#endif
