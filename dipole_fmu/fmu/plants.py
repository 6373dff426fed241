"""The plant models: the unicycle (9) and Brockett's integrator (14), stepped exactly with the
inputs held, and the fault-injection plant for the tests.

Plants hold (x, y, theta) or (x1, x2, x3) and advance it exactly in doStep.

Bundled into the pythonfmu FMUs: relative imports and the standard library only.
"""
from __future__ import annotations

import math

from ..core.plants import (brockett_jacobian, brockett_rhs, brockett_step, differential_drive_applied,
                           differential_drive_applied_jacobian, differential_drive_jacobian, differential_drive_peak,
                           differential_drive_problems, differential_drive_rhs, differential_drive_step, unicycle_jacobian,
                           unicycle_rhs, unicycle_step)
from ..core.problems import finite
from .interface import FIXED, INTEGER, PER_SECOND, local, output, parameter, real_input
from .model import FmuModel, is_finite_number


#: the held inputs fmpy's Cross-Check reference runs feed a plant, one (u1, u2) per segment
SPEEDS = ((0.5, 0.2), (-0.3, 1.0), (0.8, -0.6), (0.2, 0.0))


class PlantModel(FmuModel):
    """A plant: its state is advanced exactly by :attr:`step` over each doStep with the inputs held.

    The declaration of a plant (besides :class:`~dipole_fmu.fmu.model.FmuModel`'s) is:
    :attr:`states`, :attr:`initial_parameters`, :attr:`inputs`, :attr:`step` and
    :attr:`step_parameters`, :attr:`applied` and :attr:`applied_outputs`, :attr:`rhs`,
    :attr:`problems`, :attr:`position` and :attr:`path_plot`.
    """

    role = "plant"
    c_sources = ("plants.c",)
    check_inputs = (("u1", "u2"), SPEEDS)
    #: the state's outputs, in the order of :attr:`step`'s state arguments and results
    states = ()
    #: the parameters that give the initial state, in the same order
    initial_parameters = ()
    #: the inputs :attr:`step` takes after the state
    inputs = ("u1", "u2")
    #: the parameters :attr:`step` (and :attr:`applied`, :attr:`problems`) take after the inputs
    step_parameters = ()
    #: ``step(*state, *inputs, *step_parameters, dt)``: the state after ``dt`` with the inputs held,
    #: a function of :mod:`dipole_fmu.core.plants`; the native FMU calls the C function of its name
    step = None
    #: ``applied(*inputs, *step_parameters)``: what the plant applied of its inputs over a step (after
    #: its limits), the values of :attr:`applied_outputs`, held from the end of that step (so no
    #: output depends on an input directly); :attr:`applied_initial` before the first step; or None
    applied = None
    applied_outputs = ()
    applied_initial = ()
    #: ``problems(*step_parameters)``: the problems of the step parameters (the initial state's
    #: parameters must be finite in any case), or None
    problems = None
    #: ``peak_wheel_speed(extremes, parameters)``: the largest wheel speed the controller commanded in a
    #: run, from the extremes of :attr:`applied_outputs` (``{name: {"min", "max", "max_abs"}}``) and the
    #: plant's parameters by name; None for a plant without wheels
    peak_wheel_speed = None
    #: the C function doStep calls before its checks (the native FMU's :meth:`before_step`), or None
    c_before_step = None
    #: the continuous kinematics ``rhs(t, x, u, params)``, ``params`` the step parameters by name
    #: (the continuous-time reference of a loop)
    rhs = None
    #: ``jacobian(x, u, params)``: d rhs / d (state, inputs), rows of the state's size plus the inputs';
    #: the native FMU's directional derivatives call the C function of its name
    jacobian = None
    #: ``applied_jacobian(*inputs, *step_parameters)``: d applied / d inputs (with :attr:`applied`)
    applied_jacobian = None
    #: the states that make the position (the stop rule's position tolerance, the path)
    position = ()
    #: how a path is drawn: ``"plane"`` (the first two states, with the controller's goal and field)
    #: or ``"state space"`` (every state, in 3-D)
    path_plot = "state space"
    #: Model Exchange: what each state's derivative depends on (states and inputs by name, each with
    #: its FMI dependency kind: ``"constant"`` where the factor is a constant, else ``"dependent"``),
    #: in the order of :attr:`states`; the native FMU evaluates the C function named as :attr:`rhs`
    derivative_dependencies = ()

    @classmethod
    def model_exchange_locals(cls):
        units = {v.name: v.unit for v in cls.interface}
        return tuple(local(f"der({s})", f"Derivative of {s}", PER_SECOND[units[s]], tuple(deps.items()), s)
                     for s, deps in zip(cls.states, cls.derivative_dependencies))

    def reset_internal(self):
        self.state = [self.values[p] for p in self.initial_parameters]
        self.applied_now = list(self.applied_initial)

    def changed(self, name):
        if name in self.initial_parameters and not self.initialized:
            self.state[self.initial_parameters.index(name)] = self.values[name]

    def step_parameter_values(self):
        return [self.values[p] for p in self.step_parameters]

    def parameter_problems(self):
        problems = [p for name in self.initial_parameters for p in finite(name, self.values[name])]
        if self.problems is not None:
            problems += type(self).problems(*self.step_parameter_values())
        return problems

    def outputs(self):
        return {**dict(zip(self.states, self.state)), **dict(zip(self.applied_outputs, self.applied_now))}

    def get(self, name):
        if name in self.values:
            return self.values[name]
        if name in self.states:
            return self.state[self.states.index(name)]
        return self.applied_now[self.applied_outputs.index(name)]

    def advance(self, current_time, step_size):
        inputs = [self.values[n] for n in self.inputs]
        try:
            state = list(type(self).step(*self.state, *inputs, *self.step_parameter_values(), step_size))
        except (ValueError, OverflowError):  # math.sin(inf): "math domain error"; C gives nan
            state = [math.nan] * len(self.state)
        held = ", ".join(f"{n} = {v!r}" for n, v in zip(self.inputs, inputs))
        if not all(math.isfinite(v) for v in state):  # finite inputs, but the state overflows
            return self.refuse(f"{self.model_name}: doStep at t={current_time!r} refused: the state would not be "
                               f"finite ({state!r}) with {held} over {step_size!r} s; kept {self.state!r}")
        applied = self.applied_now
        if self.applied is not None:
            applied = list(type(self).applied(*inputs, *self.step_parameter_values()))
            if not all(math.isfinite(v) for v in applied):  # (wheel speeds beyond the doubles)
                return self.refuse(f"{self.model_name}: doStep at t={current_time!r} refused: the applied values "
                                   f"would not be finite ({applied!r}) with {held}; kept {self.state!r}")
        self.state, self.applied_now = state, applied
        return True

    def internal_state(self):
        return {"state": list(self.state), "applied": list(self.applied_now)}

    def internal_problems(self, internal):
        state = internal.get("state") if isinstance(internal, dict) else None
        if not (isinstance(state, list) and len(state) == len(self.states)
                and all(is_finite_number(v) for v in state)):
            return [f"the plant state {state!r} is not {len(self.states)} finite numbers"]
        applied = internal.get("applied", [])
        if not (isinstance(applied, list) and len(applied) == len(self.applied_outputs)
                and all(is_finite_number(v) for v in applied)):
            return [f"the applied values {applied!r} are not {len(self.applied_outputs)} finite numbers"]
        return []

    def restore_internal(self, state):
        self.state = list(state["state"])
        self.applied_now = list(state.get("applied", ()))


#: a unicycle plant's initial pose (its parameters) and its pose (its outputs)
POSE_START = (parameter("x0", "Initial position x", "m", 0.1, FIXED),
              parameter("y0", "Initial position y", "m", 0.5, FIXED),
              parameter("theta0", "Initial heading", "rad", -math.pi / 2, FIXED))
POSE_OUTPUTS = (output("x", "Position x", "m", (), ("x0",)),
                output("y", "Position y", "m", (), ("y0",)),
                output("theta", "Heading (not wrapped)", "rad", (), ("theta0",)))


class UnicyclePlantModel(PlantModel):
    """Unicycle kinematics (9), integrated exactly under held inputs (see :mod:`dipole_fmu.core.plants`)."""

    model_name = "UnicyclePlant"
    system = "unicycle"
    description = "Unicycle kinematics (9), solved exactly over each step with the inputs held"
    states = ("x", "y", "theta")
    initial_parameters = ("x0", "y0", "theta0")
    step = unicycle_step
    rhs = unicycle_rhs
    jacobian = unicycle_jacobian
    derivative_dependencies = ({"theta": "dependent", "u1": "dependent"}, {"theta": "dependent", "u1": "dependent"},
                               {"u2": "constant"})
    position = ("x", "y")
    path_plot = "plane"
    interface = (
        real_input("u1", "Forward speed", "m/s"),
        real_input("u2", "Turn rate", "rad/s"),
        *POSE_START,
        *POSE_OUTPUTS,
    )


class BrockettPlantModel(PlantModel):
    """Brockett's nonholonomic integrator (14), integrated exactly under held inputs (see :mod:`dipole_fmu.core.plants`)."""

    model_name = "BrockettPlant"
    system = "brockett"
    description = "Brockett's nonholonomic integrator (14), solved exactly over each step with the inputs held"
    states = ("x1", "x2", "x3")
    initial_parameters = ("x1_0", "x2_0", "x3_0")
    step = brockett_step
    rhs = brockett_rhs
    jacobian = brockett_jacobian
    derivative_dependencies = ({"u1": "constant"}, {"u2": "constant"},
                               {"x1": "dependent", "x2": "dependent", "u1": "dependent", "u2": "dependent"})
    position = ("x1", "x2", "x3")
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
    fmi2Warning) and steps on, ``2`` returns fmi2Discard and ``3`` fmi2Error (each with a logged
    message, the step not made), ``4`` fmi2Fatal (after which the instance only takes being freed),
    ``5`` aborts the process (an FMU that takes its host down: what a sweep's worker must survive).
    """

    model_name = "FaultyUnicyclePlant"
    built_by_default = False
    c_sources = ("plants.c", "fault_injection.c")
    c_before_step = "fault_before_step"
    check_inputs = ((), ())
    description = "Unicycle kinematics (9) that fails on purpose at fail_time (fault injection for tests)"
    interface = UnicyclePlantModel.interface + (
        parameter("fail_time", "Time at which doStep fails", "s", 1.0, FIXED),
        parameter("fail_mode", "1: doStep warns (fmi2Warning); 2: returns fmi2Discard; 3: fmi2Error; "
                  "4: fmi2Fatal; 5: aborts the process", None, 2, FIXED, INTEGER, 1, 5),
    )

    def before_step(self, current_time, step_size):
        # (called in step mode only, for a valid step)
        if current_time + step_size > self.values["fail_time"] * (1 + 1e-12):
            message = f"{self.model_name}: injected fault in doStep at t={current_time!r}"
            mode = self.values["fail_mode"]
            if mode == 5:
                import os
                os.abort()
            self.log(message, mode)
            return mode
        return None


class DifferentialDrivePlantModel(PlantModel):
    """A differential-drive robot with a wheel-speed limit: the unicycle (9) driven through two
    wheels (see :func:`dipole_fmu.core.plants.differential_drive_applied`)."""

    model_name = "DifferentialDrivePlant"
    system = "unicycle"
    description = ("Differential-drive robot: the unicycle (9) through two wheels limited to w_max (scaled or "
                   "clipped), solved exactly over each step with the applied speeds held")
    c_sources = ("plants.c", "differential_drive.c")
    states = ("x", "y", "theta")
    initial_parameters = ("x0", "y0", "theta0")
    step_parameters = ("r", "b", "w_max", "saturation")
    step = differential_drive_step
    applied = differential_drive_applied
    applied_outputs = ("v", "omega", "s", "w_R", "w_L")
    applied_initial = (0.0, 0.0, 1.0, 0.0, 0.0)
    problems = differential_drive_problems
    rhs = differential_drive_rhs
    jacobian = differential_drive_jacobian
    applied_jacobian = differential_drive_applied_jacobian
    derivative_dependencies = ({"theta": "dependent", "u1": "dependent", "u2": "dependent"},
                               {"theta": "dependent", "u1": "dependent", "u2": "dependent"},
                               {"u1": "dependent", "u2": "dependent"})
    peak_wheel_speed = differential_drive_peak
    position = ("x", "y")
    path_plot = "plane"
    interface = (
        real_input("u1", "Commanded forward speed", "m/s"),
        real_input("u2", "Commanded turn rate", "rad/s"),
        *POSE_START,
        parameter("r", "Wheel radius", "m", 0.05, FIXED),
        parameter("b", "Axle length (distance between the wheels)", "m", 0.3, FIXED),
        parameter("w_max", "Largest wheel speed magnitude", "rad/s", 20.0, FIXED),
        parameter("saturation", "0: scale both wheels by one factor (the path kept); 1: clip each wheel (the "
                  "curvature changes)", None, 0, FIXED, INTEGER, 0, 1),
        *POSE_OUTPUTS,
        # (co-simulation: over the last step, held from its end; Model Exchange: now, algebraic in the inputs)
        output("v", "Forward speed applied (over the last step in co-simulation)", "m/s", ("u1", "u2")),
        output("omega", "Turn rate applied (over the last step in co-simulation)", "rad/s", ("u1", "u2")),
        output("s", "Factor min(1, w_max / max(|w_R|, |w_L|)) of the commanded wheel speeds (over the last step in "
               "co-simulation; 1: the limit did not bind)", None, ("u1", "u2")),
        output("w_R", "Right wheel speed applied (over the last step in co-simulation)", "rad/s", ("u1", "u2")),
        output("w_L", "Left wheel speed applied (over the last step in co-simulation)", "rad/s", ("u1", "u2")),
    )
