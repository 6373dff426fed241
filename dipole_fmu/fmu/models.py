"""The behaviour behind each FMU, in plain Python: variables, initialization, doStep, state.

Each model wraps the math of :mod:`dipole_fmu.core` (laws) and :mod:`dipole_fmu.core.plants` and declares
its FMI variables once (:attr:`FmuModel.interface`).  The pythonfmu slaves in ``fmu_src/`` only
forward FMI calls here (:mod:`dipole_fmu.fmu.slave`), and the build writes the
modelDescription from the same declaration.

Controllers are direct feedthrough: outputs are computed from the current inputs when read,
so a getReal right after a setReal sees the new inputs.  Their only internal state is the
latched branch of the switching law, advanced in doStep.  Plants hold (x, y, theta) or
(x1, x2, x3) and advance it exactly in doStep with the inputs held.

Bundled into the FMUs: relative imports and the standard library only.
"""
from __future__ import annotations

import math

from ..core import brockett, unicycle
from ..core.problems import ParameterError, finite, raise_problems
from ..core.plants import brockett_step, unicycle_step
from .interface import (DISCRETE, ERROR_REPORTING, FIXED, INPUT, INTEGER, OUTPUT, PARAMETER, REAL, output,
                        parameter, real_input)

#: fmi2Error, for :meth:`FmuModel.refuse`
ERROR = 3
#: FMI 2.0 co-simulation modes (:attr:`FmuModel.mode`, part of the FMU state); the native FMUs'
#: ``Mode`` of fmu_src/native/model.h, with the same names in messages
INSTANTIATED, INITIALIZATION, STEP, TERMINATED = range(4)
MODE_NAMES = ("instantiated", "initialization mode", "step mode", "terminated")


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

    def __init__(self, log=None):
        #: ``log(message, status)`` of the pythonfmu slave (messages reach the host's FMI logger)
        self.log = log or (lambda message, status=None: None)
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
        """True if the FMU is in one of ``modes``; else the call is refused (fmi2Error) naming it."""
        if self.mode in modes:
            return True
        return self.refuse(f"{self.model_name}: {call}: not allowed in {MODE_NAMES[self.mode]}")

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
        if var.causality == OUTPUT:
            return self.refuse(f"{self.model_name}: output {name} cannot be set")
        if self.terminated:
            return self.refuse(f"{self.model_name}: {name} cannot be set after fmi2Terminate")
        if self.initialized and var.causality == PARAMETER and var.variability == FIXED:
            return self.refuse(f"{self.model_name}: parameter {name} is fixed and cannot be set after initialization")
        if var.type == REAL and not math.isfinite(value):
            kind = "input" if var.causality == INPUT else var.causality
            return self.refuse(f"{self.model_name}: {kind} {name} = {value!r} is not finite; "
                               f"kept {self.values[name]!r}")
        old = self.values[name]
        self.values[name] = int(value) if var.type == INTEGER else float(value)
        self.changed(name)
        if self.initialized and var.causality == PARAMETER:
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
        return self.in_mode("fmi2SetupExperiment", INSTANTIATED)

    def enter_initialization_mode(self):
        """fmi2EnterInitializationMode."""
        if self.in_mode("fmi2EnterInitializationMode", INSTANTIATED):
            self.mode = INITIALIZATION
            return True
        return False

    def exit_initialization_mode(self):
        """Check the parameters (the message names the bad ones) and leave initialization."""
        if not self.in_mode("fmi2ExitInitializationMode", INITIALIZATION):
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
            self.refuse(f"{self.model_name}: doStep at t={current_time!r} after fmi2Terminate")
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
        if self.in_mode("fmi2Terminate", INITIALIZATION, STEP):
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
            return self.refuse(f"{self.model_name}: fmi2SetFMUstate refused: " + "; ".join(problems))
        reporting = self.values.get(ERROR_REPORTING.name)
        self.values = dict(state["values"])
        self.values[ERROR_REPORTING.name] = reporting  # the shim's setting, not the saved one's
        self.changed_parameters()
        self.mode = state["mode"]
        self.parameters_unchecked = bool(state.get("parameters_unchecked", False))
        self.restore_internal(state["internal"])
        return True


class _ControllerModel(FmuModel):
    """Shared part of the controllers: lazy evaluation of the law, latched branch."""

    law = None
    gains_class = None
    state_inputs = ()
    problems = None

    @staticmethod
    def memory(command):
        """Keyword arguments the law takes from the previous evaluation (besides the branch)."""
        return {}

    def reset_internal(self):
        self.branch = self.law_module.UNSET
        self.previous = {}
        self._gains = None
        self._command = None
        #: the last command whose outputs were read since the previous doStep (None: none was)
        self._evaluated = None

    def gains(self):
        if self._gains is None:
            self._gains = self.gains_class(**{n: self.values[n] for n in self.gain_names})
        return self._gains

    def parameter_problems(self):
        return type(self).problems(self.gains())

    def changed_parameters(self):
        self._gains = None
        self._command = None

    def changed(self, name):
        self._command = None
        if self.variables[name].causality == PARAMETER:
            self._gains = None

    def command(self):
        if self._command is None:
            state = [self.values[n] for n in self.state_inputs]
            self._command = type(self).law(*state, self.gains(), self.branch, **self.previous)
        return self._command

    def initialization_done(self):
        # Outputs read in initialization mode are not committed: an importer may set the inputs
        # only after it, and doStep must then decide on those.
        self._evaluated = None

    def evaluated(self):
        """The command at the current inputs, remembered as the last one whose outputs were read."""
        self._evaluated = self.command()
        return self._evaluated

    def outputs(self):
        return self.evaluated()._asdict()

    def get(self, name):
        if name in self.values:
            return self.values[name]
        return getattr(self.evaluated(), name)

    def advance(self, current_time, step_size):
        # The memory rule (README, "When the controller commits its branch"): doStep commits the
        # branch (and D) of the last output evaluation since the previous doStep, since those are
        # the outputs the other components used over this step; if no output was read, that of
        # the current inputs.  Under Gauss-Seidel the plant has already stepped when the
        # controller steps, so its inputs hold x(k+1) while its outputs were used at x(k).
        command = self._evaluated if self._evaluated is not None else self.command()
        self.branch = command.branch
        self.previous = self.memory(command)
        self._evaluated = None
        self._command = None

    def internal_state(self):
        evaluated = None if self._evaluated is None else list(self._evaluated)
        return {"branch": self.branch, "previous": dict(self.previous), "evaluated": evaluated}

    def internal_problems(self, internal):
        branches = set(self.law_module.BRANCH_NAMES) | {self.law_module.UNSET}
        branch = internal.get("branch") if isinstance(internal, dict) else None
        if type(branch) is not int or branch not in branches:
            return [f"no valid branch ({branch!r})"]
        previous, evaluated = internal.get("previous", {}), internal.get("evaluated")
        if not isinstance(previous, dict) or not all(is_finite_number(v) for v in previous.values()):
            return ["invalid memory of the previous evaluation"]
        if evaluated is not None and not (isinstance(evaluated, list) and len(evaluated) == len(self.command_type._fields)
                                          and all(is_finite_number(v) for v in evaluated)
                                          and type(evaluated[-1]) is int and evaluated[-1] in branches):
            return ["invalid pending evaluation"]
        return []

    def restore_internal(self, state):
        self.branch = state["branch"]
        self.previous = dict(state.get("previous", {}))
        self._gains = None
        self._command = None
        evaluated = state.get("evaluated")
        self._evaluated = None if evaluated is None else self.command_type(*evaluated)


class UnicycleControllerModel(_ControllerModel):
    """Dipole law (12)/(13) for the unicycle, to a goal pose (see :mod:`dipole_fmu.core.unicycle`)."""

    model_name = "DipoleUnicycleController"
    description = ("Dipole-like vector field controller for the unicycle (Panagou, Tanner, "
                   "Kyriakopoulos, eq. 12/13 corrected, u1 = tanh r), to a goal pose")
    system = "unicycle"
    law_module = unicycle
    law = unicycle.unicycle_law
    command_type = unicycle.UnicycleCommand

    @staticmethod
    def memory(command):
        return {"previous_d": command.d}  # detects D changing sign between two samples
    gains_class = unicycle.UnicycleGains
    gain_names = unicycle.UNICYCLE_GAIN_NAMES
    problems = unicycle.unicycle_gain_problems
    state_inputs = ("x", "y", "theta")
    defaults = unicycle.UnicycleGains()
    interface = (
        real_input("x", "Robot position x (world frame)", "m"),
        real_input("y", "Robot position y (world frame)", "m"),
        real_input("theta", "Robot heading (world frame)", "rad"),
        parameter("k", "Decay rate of the output h (dh/dt = -k h)", "1/s", defaults.k),
        parameter("epsilon", "Band |D| <= epsilon where the switching branch of (13) is used", None,
                  defaults.epsilon),
        parameter("epsilon_exit", "The band branch, once entered, is left when |D| > epsilon_exit",
                  None, defaults.epsilon_exit),
        parameter("x_goal", "Goal position x", "m", defaults.x_goal),
        parameter("y_goal", "Goal position y", "m", defaults.y_goal),
        parameter("theta_goal", "Goal heading", "rad", defaults.theta_goal),
        parameter("heading_mode", "0: paper's law (arrives at theta_goal or theta_goal+pi); "
                  "1: turn in place first, arrive at theta_goal", None, defaults.heading_mode, FIXED,
                  INTEGER, 0, 1),
        parameter("align_tol", "Heading tolerance that ends the turn-in-place phase", "rad",
                  defaults.align_tol),
        parameter("r_stop", "Distance to the goal within which the robot is stopped", "m",
                  defaults.r_stop),
        output("u1", "Forward speed u1 = tanh r", "m/s", state_inputs, gain_names),
        output("u2", "Turn rate from (12) or the switching branch of (13)", "rad/s", state_inputs, gain_names),
        output("h", "Output h = 0.5[3 sin(2phi - theta) - sin theta] in the goal frame", None, state_inputs,
               gain_names),
        output("d", "Denominator D = 3cos(2phi - theta) + cos theta of (12)", None, state_inputs, gain_names),
        output("branch", "Active branch: 0 regular (12), 1 band (13), 2 turn in place, 3 at goal",
               None, state_inputs, gain_names, DISCRETE, INTEGER, 0, 3),
    )


class BrockettControllerModel(_ControllerModel):
    """Dipole law (17) for Brockett's integrator (see :mod:`dipole_fmu.core.brockett`)."""

    model_name = "DipoleBrockettController"
    description = ("Dipole-like vector field switching controller (17) for Brockett's "
                   "nonholonomic integrator (Panagou, Tanner, Kyriakopoulos)")
    system = "brockett"
    law_module = brockett
    law = brockett.brockett_law
    command_type = brockett.BrockettCommand
    gains_class = brockett.BrockettGains
    gain_names = brockett.BROCKETT_GAIN_NAMES
    problems = brockett.brockett_gain_problems
    state_inputs = ("x1", "x2", "x3")
    defaults = brockett.BrockettGains()
    interface = (
        real_input("x1", "State x1", "m"),
        real_input("x2", "State x2", "m"),
        real_input("x3", "State x3", "m2"),
        parameter("k", "Decay rate of h = x1 x3; must exceed 2*k1", "1/s", defaults.k),
        parameter("k1", "Decay rate of x1, u1 = -k1 x1", "1/s", defaults.k1),
        parameter("k2", "Gain of the x1 = 0 branch, u2 = -k2 x2", "1/s", defaults.k2),
        parameter("k3", "Gain of the x1 = 0 branch, u1 = -k3 x3", "1/(m.s)", defaults.k3),
        parameter("band", "Half-width of the band around x1 = 0 (latched push-off branch)", "m",
                  defaults.band),
        output("u1", "Input u1 of (17a)", "m/s", state_inputs, gain_names),
        output("u2", "Input u2 of (17b)", "m/s", state_inputs, gain_names),
        output("h", "Output h = x1 x3", "m2", ("x1", "x3")),
        output("branch", "Active branch: 0 regular (x1 != 0), 1 push-off (x1 = 0 band)", None, state_inputs,
               gain_names, DISCRETE, INTEGER, 0, 1),
    )


class _PlantModel(FmuModel):
    """Shared part of the plants: state = outputs, initial state from parameters."""

    state_outputs = ()
    initial_parameters = ()
    inputs = ("u1", "u2")
    step = None

    def reset_internal(self):
        self.state = [self.values[p] for p in self.initial_parameters]

    def changed(self, name):
        if not self.initialized and name in self.initial_parameters:
            self.state[self.initial_parameters.index(name)] = self.values[name]

    def parameter_problems(self):
        return [p for name in self.initial_parameters for p in finite(name, self.values[name])]

    def outputs(self):
        return dict(zip(self.state_outputs, self.state))

    def get(self, name):
        if name in self.values:
            return self.values[name]
        return self.state[self.state_outputs.index(name)]

    def advance(self, current_time, step_size):
        u1, u2 = self.values["u1"], self.values["u2"]
        state = list(type(self).step(*self.state, u1, u2, step_size))
        if not all(math.isfinite(v) for v in state):  # finite inputs, but the state overflows
            self.refuse(f"{self.model_name}: doStep at t={current_time!r} refused: the state would not be finite "
                        f"({state!r}) with u1 = {u1!r}, u2 = {u2!r} over {step_size!r} s; kept {self.state!r}")
            return
        self.state = state

    def internal_state(self):
        return {"state": list(self.state)}

    def internal_problems(self, internal):
        state = internal.get("state") if isinstance(internal, dict) else None
        if not (isinstance(state, list) and len(state) == len(self.state_outputs)
                and all(is_finite_number(v) for v in state)):
            return [f"the plant state {state!r} is not {len(self.state_outputs)} finite numbers"]
        return []

    def restore_internal(self, state):
        self.state = list(state["state"])


class UnicyclePlantModel(_PlantModel):
    """Unicycle kinematics (9), integrated exactly under held inputs."""

    model_name = "UnicyclePlant"
    system = "unicycle"
    description = "Unicycle kinematics (9), solved exactly over each step with the inputs held"
    state_outputs = ("x", "y", "theta")
    initial_parameters = ("x0", "y0", "theta0")
    step = unicycle_step
    interface = (
        real_input("u1", "Forward speed", "m/s"),
        real_input("u2", "Turn rate", "rad/s"),
        parameter("x0", "Initial position x", "m", 0.1, FIXED),
        parameter("y0", "Initial position y", "m", 0.5, FIXED),
        parameter("theta0", "Initial heading", "rad", -math.pi / 2, FIXED),
        output("x", "Position x", "m", (), ("x0",)),
        output("y", "Position y", "m", (), ("y0",)),
        output("theta", "Heading (not wrapped)", "rad", (), ("theta0",)),
    )


class BrockettPlantModel(_PlantModel):
    """Brockett's nonholonomic integrator (14), integrated exactly under held inputs."""

    model_name = "BrockettPlant"
    system = "brockett"
    description = "Brockett's nonholonomic integrator (14), solved exactly over each step with the inputs held"
    state_outputs = ("x1", "x2", "x3")
    initial_parameters = ("x1_0", "x2_0", "x3_0")
    step = brockett_step
    interface = (
        real_input("u1", "Input u1", "m/s"),
        real_input("u2", "Input u2", "m/s"),
        parameter("x1_0", "Initial x1", "m", 1.0, FIXED),
        parameter("x2_0", "Initial x2", "m", 1.0, FIXED),
        parameter("x3_0", "Initial x3", "m2", 1.0, FIXED),
        output("x1", "State x1", "m", (), ("x1_0",)),
        output("x2", "State x2", "m", (), ("x2_0",)),
        output("x3", "State x3", "m2", (), ("x3_0",)),
    )


class FaultyUnicyclePlantModel(UnicyclePlantModel):
    """Fault injection: the unicycle plant, failing in the doStep that reaches ``fail_time``.

    For testing masters and importers: ``fail_mode = 1`` logs a warning (the status shim returns
    fmi2Warning) and steps on, ``2`` returns fmi2Discard (with a logged message), ``4`` raises,
    which pythonfmu turns into fmi2Fatal.
    """

    model_name = "FaultyUnicyclePlant"
    description = "Unicycle kinematics (9) that fails on purpose at fail_time (fault injection for tests)"
    interface = UnicyclePlantModel.interface + (
        parameter("fail_time", "Time at which doStep fails", "s", 1.0, FIXED),
        parameter("fail_mode", "1: doStep warns (fmi2Warning); 2: returns fmi2Discard; 4: raises (fmi2Fatal)",
                  None, 2, FIXED, INTEGER, 1, 4),
    )

    def do_step(self, current_time, step_size):
        if self.initialized and current_time + step_size > self.values["fail_time"] * (1 + 1e-12):
            message = f"{self.model_name}: injected fault in doStep at t={current_time!r}"
            mode = self.values["fail_mode"]
            if mode == 4:
                raise RuntimeError(message)
            self.log(message, mode)
            if mode == 1:
                return super().do_step(current_time, step_size)
            return False
        return super().do_step(current_time, step_size)


#: Model classes by FMU model name.
MODELS = {m.model_name: m for m in
          (UnicycleControllerModel, UnicyclePlantModel, BrockettControllerModel, BrockettPlantModel,
           FaultyUnicyclePlantModel)}
