"""The controller models: the dipole laws (12)/(13) and (17) behind FMI, with the memory rule.

Controllers are direct feedthrough: outputs are computed from the current inputs when read,
so a getReal right after a setReal sees the new inputs.  Their only internal state is the
latched branch of the switching law (and the unicycle's previous D), committed in doStep by the
memory rule (docs/building.md, "When the controller commits its branch").

Bundled into the pythonfmu FMUs: relative imports and the standard library only.
"""
from __future__ import annotations

from ..core import brockett, polar, unicycle
from .interface import DISCRETE, FIXED, INTEGER, PARAMETER, local, output, parameter, real_input
from .model import FmuModel, is_finite_number


#: the inputs of a unicycle controller: the plant's pose
UNICYCLE_INPUTS = (real_input("x", "Robot position x (world frame)", "m"),
                   real_input("y", "Robot position y (world frame)", "m"),
                   real_input("theta", "Robot heading (world frame)", "rad"))
#: the poses fmpy's Cross-Check reference runs feed a unicycle controller, one per segment
POSES = ((1.0, 0.5, 0.0), (-0.6, 1.2, 2.0), (0.3, -0.8, -2.5), (-1.5, -0.4, 0.7))
GOAL_POSE = ("x_goal", "y_goal", "theta_goal")


class ControllerModel(FmuModel):
    """A controller: a law of :mod:`dipole_fmu.core` evaluated lazily at its inputs, its branch latched.

    The declaration of a controller (besides :class:`~dipole_fmu.fmu.model.FmuModel`'s) is: the law
    (:attr:`law_module`, :attr:`law`, :attr:`command_type`, :attr:`remembers`), its parameters
    (:attr:`gains_class`, :attr:`gain_names`, :attr:`problems`), :attr:`state_inputs`,
    :attr:`goal_parameters`, :attr:`switching_events` and :attr:`flow_lines`.
    """

    role = "controller"
    #: the module of the law (its BRANCH_NAMES and UNSET)
    law_module = None
    #: ``law(*state, gains, branch, **memory)``: a :attr:`command_type` (its Real outputs, then the branch)
    law = None
    #: ``law_jacobian(*state, gains, branch)``: d (u1, u2) / d state on a branch (held)
    law_jacobian = None
    command_type = None
    gains_class = None
    gain_names = ()
    #: ``problems(gains)``: the problems of a parameter set
    problems = None
    #: the inputs: the plant's state, in the order the law takes it
    state_inputs = ()
    #: the parameters that give the goal state (none: the origin)
    goal_parameters = ()
    #: ``switching_events(gains, branch, q0)`` of :mod:`dipole_fmu.core` for the continuous-time
    #: reference (None: the loop has no reference)
    switching_events = None
    #: the branch in which the loop stands still (the reference stops there), or None
    stopped_branch = None
    #: the figures draw the dipole field of its goal under the path
    flow_lines = False
    @classmethod
    def model_exchange_locals(cls):
        depends = tuple((n, "dependent") for n in cls.state_inputs)
        return tuple(local(name, f"Event indicator: {text}", unit, depends) for name, text, unit in cls.event_indicators)

    @classmethod
    def branch_names(cls):
        """The branches' names by number (the law's BRANCH_NAMES)."""
        return cls.law_module.BRANCH_NAMES

    @classmethod
    def goal(cls, gains, size):
        """The goal state (``size`` numbers) of a parameter set."""
        if not cls.goal_parameters:
            return (0.0,) * size
        return tuple(float(getattr(gains, n)) for n in cls.goal_parameters)

    #: the output of the committed evaluation the law takes at the next one (as ``previous_<name>``), or None
    remembers = None

    @classmethod
    def memory(cls, command):
        """Keyword arguments the law takes from the previous evaluation (besides the branch)."""
        return {f"previous_{cls.remembers}": getattr(command, cls.remembers)} if cls.remembers else {}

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
        # The memory rule (docs/building.md, "When the controller commits its branch"): doStep commits the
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


class UnicycleControllerModel(ControllerModel):
    """Dipole law (12)/(13) for the unicycle, to a goal pose (see :mod:`dipole_fmu.core.unicycle`)."""

    model_name = "DipoleUnicycleController"
    description = ("Dipole-like vector field controller for the unicycle (Panagou, Tanner, "
                   "Kyriakopoulos, eq. 12/13 corrected, u1 = tanh r), to a goal pose")
    system = "unicycle"
    c_sources = ("controller.c", "unicycle_controller.c")
    check_inputs = (("x", "y", "theta"), POSES)
    goal_parameters = GOAL_POSE
    switching_events = unicycle.switching_events
    stopped_branch = unicycle.AT_GOAL
    flow_lines = True
    law_module = unicycle
    law = unicycle.unicycle_law
    law_jacobian = unicycle.law_jacobian
    command_type = unicycle.UnicycleCommand
    remembers = "d"  # previous_d: detects D changing sign between two samples
    gains_class = unicycle.UnicycleGains
    gain_names = unicycle.UNICYCLE_GAIN_NAMES
    problems = unicycle.unicycle_gain_problems
    state_inputs = ("x", "y", "theta")
    event_indicators = (
        ("z_goal", "r - r_stop (the goal radius)", "m"),
        ("z_upper", "D - epsilon in the regular branch, D - epsilon_exit in the band, |theta_d - theta| - align_tol "
         "in the turn in place (1 at the goal)", None),
        ("z_lower", "-(D + epsilon) in the regular branch, -(D + epsilon_exit) in the band (1 otherwise)", None),
        ("z_wrap", "sin(theta_d - theta) in the band and the turn, where u2 = k (theta_d - theta) wraps (1 otherwise)",
         None))
    defaults = unicycle.UnicycleGains()
    interface = (
        *UNICYCLE_INPUTS,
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


class BrockettControllerModel(ControllerModel):
    """Dipole law (17) for Brockett's integrator (see :mod:`dipole_fmu.core.brockett`)."""

    model_name = "DipoleBrockettController"
    description = ("Dipole-like vector field switching controller (17) for Brockett's "
                   "nonholonomic integrator (Panagou, Tanner, Kyriakopoulos)")
    system = "brockett"
    c_sources = ("controller.c", "brockett_controller.c")
    check_inputs = (("x1", "x2", "x3"), ((1.0, 1.0, 1.0), (-0.5, 0.8, -0.3), (0.4, -1.2, 0.9), (1.5, 0.2, -1.1)))
    switching_events = brockett.switching_events
    law_module = brockett
    law = brockett.brockett_law
    law_jacobian = brockett.law_jacobian
    command_type = brockett.BrockettCommand
    gains_class = brockett.BrockettGains
    gain_names = brockett.BROCKETT_GAIN_NAMES
    problems = brockett.brockett_gain_problems
    state_inputs = ("x1", "x2", "x3")
    event_indicators = (("z_band", "|x1| - band in the push-off branch (1 in the regular branch)", "m"),
                        ("z_ratio", "band |x1| - |x3| in the push-off branch (1 in the regular branch)", "m2"))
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


class PolarUnicycleControllerModel(ControllerModel):
    """The classical baseline: Aicardi et al.'s polar-coordinates law, speed saturated (see
    :mod:`dipole_fmu.core.polar`); the same inputs as the dipole unicycle controller."""

    model_name = "PolarUnicycleController"
    description = ("Polar-coordinates Lyapunov controller for the unicycle (Aicardi, Casalino, Bicchi, "
                   "Balestrino 1995), forward speed saturated at u_max, to a goal pose")
    system = "unicycle"
    c_sources = ("controller.c", "polar_controller.c")
    check_inputs = (("x", "y", "theta"), POSES)
    goal_parameters = GOAL_POSE
    law_module = polar
    law = polar.polar_law
    law_jacobian = polar.law_jacobian
    command_type = polar.PolarCommand
    gains_class = polar.PolarGains
    gain_names = polar.POLAR_GAIN_NAMES
    problems = polar.polar_gain_problems
    state_inputs = ("x", "y", "theta")
    event_indicators = (("z_goal", "e - r_stop (the goal radius)", "m"),
                        ("z_saturation", "|gamma e cos(alpha)| - u_max (1 at the goal)", "m/s"),
                        ("z_alpha_wrap", "sin(alpha), where alpha wraps (1 at the goal)", None),
                        ("z_bearing_wrap", "sin(bearing), where the bearing wraps (1 at the goal)", None))
    defaults = polar.PolarGains()
    interface = (
        *UNICYCLE_INPUTS,
        parameter("gamma", "Speed gain: u1 = gamma e cos(alpha) (saturated)", "1/s", defaults.gamma),
        parameter("k", "Turn gain on alpha", "1/s", defaults.k),
        parameter("h", "Weight of the bearing in the Lyapunov function", None, defaults.h),
        parameter("u_max", "Bound of the forward speed magnitude", "m/s", defaults.u_max),
        parameter("x_goal", "Goal position x", "m", defaults.x_goal),
        parameter("y_goal", "Goal position y", "m", defaults.y_goal),
        parameter("theta_goal", "Goal heading", "rad", defaults.theta_goal),
        parameter("r_stop", "Distance to the goal within which the robot is stopped", "m", defaults.r_stop),
        output("u1", "Forward speed sat(gamma e cos(alpha), u_max)", "m/s", state_inputs, gain_names),
        output("u2", "Turn rate k alpha + (u1/e)(sin(alpha)/alpha)(alpha + h bearing)", "rad/s", state_inputs,
               gain_names),
        output("branch", "0 regular, 1 speed saturated, 2 at goal", None, state_inputs, gain_names, DISCRETE,
               INTEGER, 0, 2),
    )
