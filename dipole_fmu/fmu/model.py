"""The FMI-facing model every FMU runs: variable store, FMI modes, refusals, FMU state.

:class:`FmuModel` is what both backends implement: the pythonfmu FMUs forward every FMI call to
a subclass (:mod:`.slave`), and the native FMUs' C (``fmu_src/native/fmi2_functions.c``) follows the
same rules with the same messages (tested on both). Subclasses (:mod:`.controllers`,
:mod:`.plants`) declare their variables once (:attr:`FmuModel.interface`), from which both
modelDescriptions and the native FMUs' variable tables are written.

Bundled into the pythonfmu FMUs: relative imports and the standard library only.
"""
from __future__ import annotations

import math

from ..core.problems import raise_problems
from .interface import FIXED, INPUT, INTEGER, OUTPUT, PARAMETER, REAL

WARNING, DISCARD, ERROR, FATAL = 1, 2, 3, 4
#: the co-simulation modes (:attr:`FmuModel.mode`, part of the FMU state; FMI 3.0's without event mode); the native FMUs'
#: ``Mode`` of fmu_src/native/model.h, with the same names in messages
INSTANTIATED, INITIALIZATION, STEP, TERMINATED = range(4)
MODE_NAMES = ("instantiated", "initialization mode", "step mode", "terminated")
#: the call that restores a state, as each FMI version spells it (in messages)
SET_STATE_CALL = {"fmi2": "fmi2SetFMUstate", "fmi3": "fmi3SetFMUState"}
#: FMI 2.0's status calls by the type of their value (fmi2GetStatus, fmi2GetRealStatus, ...) and the
#: two kinds of status available (doStep never returns fmi2Pending)
STATUS_TYPES = ("Status", "Real", "Integer", "Boolean", "String")
LAST_SUCCESSFUL_TIME, TERMINATED_KIND = 2, 3


def is_finite_number(value):
    """A finite int or float (not a bool), as a restored state must hold."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


#: the default experiment of an FMU (its modelDescription's DefaultExperiment) unless its model says otherwise
DEFAULT_EXPERIMENT = {"startTime": 0.0, "stopTime": 10.0, "stepSize": 1e-3}


class FmuModel:
    """Base class: variable store, initialization, and the FMU state for get/setFMUstate.

    A model class is the model's **declaration**: the class attributes below (and those of its
    role, :class:`~dipole_fmu.fmu.controllers.ControllerModel` or
    :class:`~dipole_fmu.fmu.plants.PlantModel`) are everything the rest of the package derives
    from it: the registry (:data:`dipole_fmu.fmu.models.MODELS`), both modelDescriptions, the
    pythonfmu script, the native FMU's generated tables, the loops, figures and references.
    Subclasses implement :meth:`outputs` (dict of output values) and :meth:`advance`.
    """

    #: modelName, modelIdentifier and file name (both backends); a class without one is not a model
    model_name = ""
    description = ""
    #: the variables (:class:`~dipole_fmu.fmu.interface.Variable`), in value-reference order
    interface = ()
    #: ``"controller"`` or ``"plant"`` (set by the role's base class)
    role = ""
    #: the kinematics a controller steers or a plant follows (``"unicycle"``, ``"brockett"``): a
    #: controller and a plant of the same system, connected both ways, form a loop
    system = ""
    #: the DefaultExperiment of its modelDescription
    default_experiment = DEFAULT_EXPERIMENT
    #: built by ``dipole-fmu build`` without ``--fmu`` (the fault-injection plant is not)
    built_by_default = True
    #: its hand-written C in ``fmu_src/native/``, compiled beside the shared layer (native FMUs)
    c_sources = ()
    #: what fmpy's Cross-Check reference runs feed it: (input names, held values per segment)
    check_inputs = ((), ())

    #: Model Exchange: its event indicators, ``(name, description, unit)`` each (a controller's, in the
    #: order of its C's ``law_event_indicators``: each changes sign where the law leaves the latched
    #: branch); a plant has none
    event_indicators = ()

    @classmethod
    def model_exchange_locals(cls):
        """Model Exchange's local variables (:func:`~dipole_fmu.fmu.interface.local`; the native FMUs
        only, value references after :attr:`interface` and FMI 3.0's time): a plant's state
        derivatives, a controller's event indicators."""
        return ()

    def __init__(self, log=None, fmi="fmi2"):
        #: ``log(message, status)`` of the pythonfmu slave (messages reach the host's FMI logger)
        self.log = log or (lambda message, status=None: None)
        #: the FMI version's prefix of the call names in messages: ``"fmi2"`` or ``"fmi3"``
        self.fmi = fmi
        self.variables = {v.name: v for v in self.interface}
        self.values = {v.name: v.start for v in self.interface if v.causality != OUTPUT}
        #: the FMI mode: INSTANTIATED, INITIALIZATION, STEP or TERMINATED
        self.mode = INSTANTIATED
        #: tunable parameters were set after initialization and their combination is not checked yet
        self.parameters_unchecked = False
        #: the communication point reached (FMI 3.0's independent variable ``time``; FMI 2.0's
        #: fmi2LastSuccessfulTime): the start time, then the end of each completed doStep
        self.time = 0.0
        self.reset_internal()

    @property
    def initialized(self):
        """Initialization mode was left successfully (step mode, or terminated since)."""
        return self.mode in (STEP, TERMINATED)

    @property
    def terminated(self):
        return self.mode == TERMINATED

    def in_mode(self, call, *modes):
        """True if the FMU is in one of ``modes``; else the call (``call``: its name without the
        version's prefix) is refused (an error) naming it."""
        if self.mode in modes:
            return True
        return self.refuse(f"{self.model_name}: {self.fmi}{call}: not allowed in {MODE_NAMES[self.mode]}")

    # -- hooks -------------------------------------------------------------------------
    def reset_internal(self):
        """Reset internal state (everything not in :attr:`values`)."""

    def parameter_problems(self):
        """Problems with the current parameter values (a list of
        :class:`~dipole_fmu.core.problems.Problem`, empty if they are valid)."""
        return []

    def check_parameters(self):
        """Raise ParameterError naming every problem of the current parameter values."""
        raise_problems(self.model_name, self.parameter_problems())

    def changed(self, name):
        """Called after a variable was set."""

    def outputs(self):
        """Current output values, by name."""
        raise NotImplementedError

    def advance(self, current_time, step_size):
        """Advance the internal state over one communication step."""
        raise NotImplementedError

    def internal_state(self):
        """JSON-serializable internal state beyond :attr:`values`."""
        return {}

    def restore_internal(self, state):
        """Restore what :meth:`internal_state` returned."""

    # -- FMI-facing --------------------------------------------------------------------
    def get(self, name):
        """Value of any variable (outputs are computed)."""
        if name in self.values:
            return self.values[name]
        return self.outputs()[name]

    def refuse(self, message):
        """Refuse a call: log ``message`` with status Error (the FMU's status shim then returns
        fmi2Error or fmi3Error, and the instance stays usable); returns False."""
        self.log(message, ERROR)
        return False

    def set_all(self, pairs):
        """Set several variables (name, value) in one call, all or nothing: the first value refused
        leaves every value of the call as it was (returns False)."""
        before = (dict(self.values), self.internal_state(), self.parameters_unchecked)
        for name, value in pairs:
            if not self.set(name, value):
                self.values = before[0]
                self.changed_parameters()
                self.restore_internal(before[1])
                self.parameters_unchecked = before[2]
                return False
        return True

    def set(self, name, value):
        """Set an input or a parameter; refuses non-finite values, fixed parameters after
        initialization and tunable values outside the valid range (the old value stays)."""
        var = self.variables[name]
        causality = var.causality
        if causality == OUTPUT:
            return self.refuse(f"{self.model_name}: output {name} cannot be set")
        if self.mode == TERMINATED:
            return self.refuse(f"{self.model_name}: {name} cannot be set after {self.fmi}Terminate")
        if causality == PARAMETER and var.variability == FIXED and self.initialized:
            return self.refuse(f"{self.model_name}: parameter {name} is fixed and cannot be set after initialization")
        if var.type == REAL and not math.isfinite(value):
            kind = "input" if var.causality == INPUT else var.causality
            return self.refuse(f"{self.model_name}: {kind} {name} = {value!r} is not finite; "
                               f"kept {self.values[name]!r}")
        old = self.values[name]
        self.values[name] = int(value) if var.type == INTEGER else float(value)
        self.changed(name)
        if causality == PARAMETER and self.initialized:
            # A value that is wrong by itself is refused at once; a combination (k <= 2 k1) may be
            # completed by the next value of the same call, so it is checked at the next doStep.
            own = [p for p in self.parameter_problems() if p.names == (name,)]
            if own:
                self.values[name] = old
                self.changed(name)
                return self.refuse(f"{self.model_name}: " + "; ".join(own) + f"; kept {name} = {old!r}")
            self.parameters_unchecked = True
        return True

    def setup_experiment(self, start_time=0.0):
        """fmi2SetupExperiment: allowed only before initialization mode; gives the start time."""
        if not self.in_mode("SetupExperiment", INSTANTIATED):
            return False
        if not math.isfinite(start_time):
            return self.refuse(f"{self.model_name}: fmi2SetupExperiment: the start time {start_time!r} is not finite")
        self.time = float(start_time)
        return True

    def enter_initialization_mode(self, start_time=None):
        """fmi2EnterInitializationMode or fmi3EnterInitializationMode (FMI 3.0 gives the start time)."""
        if not self.in_mode("EnterInitializationMode", INSTANTIATED):
            return False
        if start_time is not None:
            if not math.isfinite(start_time):
                return self.refuse(f"{self.model_name}: {self.fmi}EnterInitializationMode: the start time "
                                   f"{start_time!r} is not finite")
            self.time = float(start_time)
        self.mode = INITIALIZATION
        return True

    def exit_initialization_mode(self):
        """Check the parameters (the message names the bad ones) and leave initialization."""
        if not self.in_mode("ExitInitializationMode", INITIALIZATION):
            return False
        problems = self.parameter_problems()
        if problems:
            return self.refuse(f"{self.model_name}: " + "; ".join(problems))
        self.mode = STEP
        self.parameters_unchecked = False
        self.initialization_done()
        return True

    def initialization_done(self):
        """Called once initialization mode is left successfully."""

    def do_step(self, current_time, step_size):
        """fmi2DoStep or fmi3DoStep; True if the step was made (the time is then its end).
        Refused (nothing advances, the status is that of the logged message) outside step
        mode, for a step that is not a finite number > 0, or while tunable parameters set since
        the last step form an invalid combination (the values stay, so that the host can
        correct them)."""
        if self.terminated:
            return self.refuse(f"{self.model_name}: doStep at t={current_time!r} after {self.fmi}Terminate")
        if not self.initialized:
            return self.refuse(f"{self.model_name}: doStep at t={current_time!r} before a successful initialization")
        if not (math.isfinite(current_time) and math.isfinite(step_size) and step_size > 0.0):
            return self.refuse(f"{self.model_name}: doStep refused: the communication step {step_size!r} at "
                               f"t={current_time!r} must be a finite number > 0 (and the time finite)")
        fault = self.before_step(current_time, step_size)
        if fault is not None and fault != WARNING:
            return False
        if self.parameters_unchecked:
            problems = self.parameter_problems()
            if problems:
                return self.refuse(f"{self.model_name}: doStep at t={current_time!r} refused: " + "; ".join(problems))
            self.parameters_unchecked = False
        if self.advance(current_time, step_size) is False:
            return False
        self.time = current_time + step_size
        return True

    def before_step(self, current_time, step_size):
        """A fault injected into doStep (the status of the message it logged), or None."""
        return None

    def terminate(self):
        """fmi2Terminate or fmi3Terminate (from step mode): no doStep and no set is accepted
        afterwards (until a reset)."""
        if self.in_mode("Terminate", STEP):
            self.mode = TERMINATED
            return True
        return False

    def status(self, type_index, kind):
        """FMI 2.0's status calls (``type_index`` into :data:`STATUS_TYPES`): fmi2LastSuccessfulTime
        (Real) is :attr:`time`, fmi2Terminated (Boolean) is false; every other kind is not
        available (fmi2Discard), and none is before initialization (fmi2Error)."""
        call = f"fmi2Get{'' if type_index == 0 else STATUS_TYPES[type_index]}Status"
        if not self.in_mode(call[4:], STEP, TERMINATED):
            return None
        if (type_index, kind) == (1, LAST_SUCCESSFUL_TIME):
            return self.time
        if (type_index, kind) == (3, TERMINATED_KIND):
            return False
        self.log(f"{self.model_name}: {call}: no {STATUS_TYPES[type_index]} status of kind {kind} (doStep never "
                 "returns fmi2Pending: only fmi2LastSuccessfulTime (Real) and fmi2Terminated (Boolean) are "
                 "available)", DISCARD)
        return None

    def get_state(self):
        """Snapshot for fmi2GetFMUstate (JSON-serializable, floats round-trip exactly)."""
        return {"model": self.model_name, "values": dict(self.values), "mode": self.mode, "time": self.time,
                "parameters_unchecked": self.parameters_unchecked, "internal": self.internal_state()}

    def state_problems(self, state):
        """Why ``state`` is not a snapshot of this model that :meth:`set_state` can take (a list).

        A state must come from this model (not another FMU's), hold every variable with a value
        of its type, finite Reals, and an internal state the model accepts."""
        if not isinstance(state, dict) or state.get("model") != self.model_name:
            found = state.get("model") if isinstance(state, dict) else type(state).__name__
            return [f"not a state of {self.model_name} (it is of {found!r})"]
        values = state.get("values")
        if not isinstance(values, dict) or set(values) != set(self.values):
            return ["the variables do not match"]
        problems = []
        for name, value in values.items():
            var = self.variables[name]
            ok = (isinstance(value, int) and not isinstance(value, bool) if var.type == INTEGER
                  else is_finite_number(value))
            if not ok:
                problems.append(f"{name} = {value!r} is not a valid {var.type}")
        mode = state.get("mode")
        if type(mode) is not int or mode not in range(len(MODE_NAMES)):
            problems.append(f"no valid mode ({mode!r})")
        if not is_finite_number(state.get("time")):
            problems.append(f"the time {state.get('time')!r} is not finite")
        return problems or self.internal_problems(state.get("internal")) or self._candidate_problems(values)

    def _candidate_problems(self, values):
        """The parameter problems the values of a state would have (the state is not taken yet)."""
        current = self.values
        self.values = dict(values)
        try:
            self.changed_parameters()
            return [f"its {p}" for p in self.parameter_problems()]
        finally:
            self.values = current
            self.changed_parameters()

    def changed_parameters(self):
        """Forget what was derived from the parameters (after they were replaced)."""

    def internal_problems(self, internal):
        """Problems with the internal part of a state (a list)."""
        return [] if isinstance(internal, dict) else ["no internal state"]

    def set_state(self, state):
        """Restore a snapshot taken by :meth:`get_state`; anything else is refused (fmi2Error)
        and the current state kept."""
        problems = self.state_problems(state)
        if problems:
            return self.refuse(f"{self.model_name}: {SET_STATE_CALL[self.fmi]} refused: " + "; ".join(problems))
        self.values = dict(state["values"])
        self.changed_parameters()
        self.mode = state["mode"]
        self.time = float(state["time"])
        self.parameters_unchecked = bool(state.get("parameters_unchecked", False))
        self.restore_internal(state["internal"])
        return True
