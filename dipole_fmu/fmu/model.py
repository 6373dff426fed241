"""The FMI-facing model every FMU runs: variable store, FMI modes, refusals, FMU state.

:class:`FmuModel` is what both backends implement: the pythonfmu FMUs forward every FMI call to
a subclass (:mod:`.slave`), and the native FMUs' C (``fmu_src/native/fmi2_cosim.c``) follows the
same rules with the same messages (tested on both). Subclasses (:mod:`.controllers`,
:mod:`.plants`) declare their variables once (:attr:`FmuModel.interface`), from which both
modelDescriptions and the native FMUs' variable tables are written.

Bundled into the pythonfmu FMUs: relative imports and the standard library only.
"""
from __future__ import annotations

import math

from ..core.problems import ParameterError, raise_problems
from .interface import ERROR_REPORTING, FIXED, INPUT, INTEGER, OUTPUT, PARAMETER, REAL

ERROR = 3
#: the co-simulation modes (:attr:`FmuModel.mode`, part of the FMU state; FMI 3.0's without event mode); the native FMUs'
#: ``Mode`` of fmu_src/native/model.h, with the same names in messages
INSTANTIATED, INITIALIZATION, STEP, TERMINATED = range(4)
MODE_NAMES = ("instantiated", "initialization mode", "step mode", "terminated")
#: the call that restores a state, as each FMI version spells it (in messages)
SET_STATE_CALL = {"fmi2": "fmi2SetFMUstate", "fmi3": "fmi3SetFMUState"}


def is_finite_number(value):
    """A finite int or float (not a bool), as a restored state must hold."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


class FmuModel:
    """Base class: variable store, initialization, and the FMU state for get/setFMUstate.

    Subclasses set :attr:`model_name`, :attr:`description`, :attr:`interface` and implement
    :meth:`outputs` (dict of output values) and :meth:`advance`.
    """

    model_name = ""
    description = ""
    interface = ()
    #: the closed-loop system a controller or plant belongs to (a key of
    #: :data:`dipole_fmu.analysis.reference.SYSTEMS`): a controller and a plant of the same system form a loop
    system = ""

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if "interface" in cls.__dict__ and ERROR_REPORTING not in cls.interface:
            cls.interface = cls.interface + (ERROR_REPORTING,)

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
        """Refuse a call: log ``message`` with fmi2Error status (the FMU's shim then returns
        fmi2Error and the instance stays usable), or, without the shim, raise (fmi2Fatal)."""
        if self.values.get(ERROR_REPORTING.name):
            self.log(message, ERROR)
            return False
        raise ParameterError(message)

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

    def setup_experiment(self):
        """fmi2SetupExperiment: allowed only before initialization mode."""
        return self.in_mode("SetupExperiment", INSTANTIATED)

    def enter_initialization_mode(self):
        """fmi2EnterInitializationMode or fmi3EnterInitializationMode."""
        if self.in_mode("EnterInitializationMode", INSTANTIATED):
            self.mode = INITIALIZATION
            return True
        return False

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
        """fmi2DoStep; returns True (fmi2OK).  Refused (nothing advances) before a successful
        initialization, or while tunable parameters set since the last step form an invalid
        combination (the values stay, so that the host can correct them)."""
        if self.terminated:
            self.refuse(f"{self.model_name}: doStep at t={current_time!r} after {self.fmi}Terminate")
            return True
        if not self.initialized:
            self.refuse(f"{self.model_name}: doStep at t={current_time!r} before a successful initialization")
            return True
        if not (math.isfinite(current_time) and math.isfinite(step_size) and step_size > 0.0):
            self.refuse(f"{self.model_name}: doStep refused: the communication step {step_size!r} at "
                        f"t={current_time!r} must be a finite number > 0 (and the time finite)")
            return True
        if self.parameters_unchecked:
            problems = self.parameter_problems()
            if problems:
                self.refuse(f"{self.model_name}: doStep at t={current_time!r} refused: " + "; ".join(problems))
                return True
            self.parameters_unchecked = False
        self.advance(current_time, step_size)
        return True

    def terminate(self):
        """fmi2Terminate (from initialization or step mode): no doStep and no set is accepted
        afterwards (until fmi2Reset)."""
        if self.in_mode("Terminate", INITIALIZATION, STEP):
            self.mode = TERMINATED

    def get_state(self):
        """Snapshot for fmi2GetFMUstate (JSON-serializable, floats round-trip exactly)."""
        return {"model": self.model_name, "values": dict(self.values), "mode": self.mode,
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
        reporting = self.values.get(ERROR_REPORTING.name)
        self.values = dict(state["values"])
        self.values[ERROR_REPORTING.name] = reporting  # the shim's setting, not the saved one's
        self.changed_parameters()
        self.mode = state["mode"]
        self.parameters_unchecked = bool(state.get("parameters_unchecked", False))
        self.restore_internal(state["internal"])
        return True
