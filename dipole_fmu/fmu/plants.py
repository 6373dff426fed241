"""The plant models: the unicycle (9) and Brockett's integrator (14), stepped exactly with the
inputs held, and the fault-injection plant for the tests.

Plants hold (x, y, theta) or (x1, x2, x3) and advance it exactly in doStep.

Bundled into the pythonfmu FMUs: relative imports and the standard library only.
"""
from __future__ import annotations

import math

from ..core.plants import brockett_step, unicycle_step
from ..core.problems import finite
from .interface import FIXED, INTEGER, output, parameter, real_input
from .model import FmuModel, is_finite_number


class _PlantModel(FmuModel):
    """Shared part of the plants: state = outputs, initial state from parameters."""

    state_outputs = ()
    initial_parameters = ()
    inputs = ("u1", "u2")
    step = None

    def reset_internal(self):
        self.state = [self.values[p] for p in self.initial_parameters]

    def changed(self, name):
        if name in self.initial_parameters and not self.initialized:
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
        try:
            state = list(type(self).step(*self.state, u1, u2, step_size))
        except (ValueError, OverflowError):  # math.sin(inf): "math domain error"; C gives nan
            state = [math.nan] * len(self.state)
        if not all(math.isfinite(v) for v in state):  # finite inputs, but the state overflows
            return self.refuse(f"{self.model_name}: doStep at t={current_time!r} refused: the state would not be "
                               f"finite ({state!r}) with u1 = {u1!r}, u2 = {u2!r} over {step_size!r} s; "
                               f"kept {self.state!r}")
        self.state = state
        return True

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
    fmi2Warning) and steps on, ``2`` returns fmi2Discard and ``3`` fmi2Error (each with a logged
    message, the step not made), ``4`` fmi2Fatal (after which the instance only takes being freed),
    ``5`` aborts the process (an FMU that takes its host down: what a sweep's worker must survive).
    """

    model_name = "FaultyUnicyclePlant"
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
