"""The closed loops of a scenario: one of our controller FMUs driving one of our plant FMUs.

A loop is found from the FMUs' model names (:data:`dipole_fmu.fmu.models.MODELS`): a controller
and a plant of the same ``system`` connected both ways.  It carries what the continuous-time
reference, the summary and the figures need: gains and initial state (the scenario's values
over the FMUs' defaults) and the recorded columns of its states, inputs and branch.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Loop:
    """A controller-plant loop of a scenario.

    Attributes
    ----------
    controller, plant : str
        Component names.
    system : str
        ``"unicycle"`` or ``"brockett"`` (a key of :data:`dipole_fmu.analysis.reference.SYSTEMS`).
    gains : UnicycleGains or BrockettGains
    x0 : tuple of float
        Initial plant state.
    states : tuple of str
        Columns of the plant state (``plant.x``, ...).
    goal : tuple of float
        The goal state (for the unicycle the goal pose, for Brockett the origin).
    """

    controller: str
    plant: str
    system: str
    gains: object
    x0: tuple
    states: tuple
    goal: tuple

    def column(self, variable):
        """The column of a controller output (``u1``, ``u2``, ``branch``)."""
        return f"{self.controller}.{variable}"


def find_loops(scenario):
    """Every loop of ours in ``scenario``, in the order of the controllers.

    Returns
    -------
    list of Loop
    """
    from ..fmu.models import MODELS

    models = {c.name: MODELS.get(scenario.descriptions[c.name].modelName) for c in scenario.components}
    linked = {(c.src, c.dst) for c in scenario.connections}
    loops = []
    for ctrl, cmodel in models.items():
        if cmodel is None or getattr(cmodel, "gains_class", None) is None:
            continue
        for plant, pmodel in models.items():
            if (pmodel is None or not getattr(pmodel, "state_outputs", ()) or pmodel.system != cmodel.system
                    or (plant, ctrl) not in linked or (ctrl, plant) not in linked):
                continue
            cvalues, pvalues = scenario.component(ctrl).start_values, scenario.component(plant).start_values
            cstart = {v.name: v.start for v in cmodel.interface if v.start is not None}
            pstart = {v.name: v.start for v in pmodel.interface if v.start is not None}
            gains = cmodel.gains_class(**{n: cvalues.get(n, cstart[n]) for n in cmodel.gain_names})
            goal = (gains.x_goal, gains.y_goal, gains.theta_goal) if cmodel.system == "unicycle" else (0.0, 0.0, 0.0)
            loops.append(Loop(ctrl, plant, cmodel.system, gains,
                              tuple(float(pvalues.get(n, pstart[n])) for n in pmodel.initial_parameters),
                              tuple(f"{plant}.{s}" for s in pmodel.state_outputs), goal))
            break
    return loops


@dataclass
class LoopReference:
    """The continuous-time reference of a loop at the recorded times."""

    states: np.ndarray
    """Shape (len(t), 3)."""
    inputs: np.ndarray
    """(u1, u2) along the reference, shape (len(t), 2)."""
    branches: np.ndarray


def loop_reference(loop, t):
    """:func:`~dipole_fmu.analysis.reference.closed_loop_solution` of a loop at the times ``t``."""
    from ..core.brockett import BrockettGains
    from ..core.unicycle import UnicycleGains
    from .reference import closed_loop_solution, reference_inputs

    if not isinstance(loop.gains, (UnicycleGains, BrockettGains)):
        raise ValueError(f"no continuous reference for {loop.controller} ({type(loop.gains).__name__}): the reference "
                         "integrates the dipole laws (12)/(13) and (17) only")
    states, branches = closed_loop_solution(loop.system, loop.x0, loop.gains, t)
    return LoopReference(states, reference_inputs(loop.system, states, branches, loop.gains), branches)


def deviation(loop, reference, data):
    """Largest deviation of the co-simulation from the reference, per recorded column.

    Returns
    -------
    dict
        ``{column: max |co-simulation - reference|}`` for the plant states and, where recorded,
        the controller's u1 and u2.
    """
    out = {}
    for i, col in enumerate(loop.states):
        if col in data:
            out[col] = float(np.max(np.abs(data[col] - reference.states[:, i])))
    for i, var in enumerate(("u1", "u2")):
        col = loop.column(var)
        if col in data:
            out[col] = float(np.max(np.abs(data[col] - reference.inputs[:, i])))
    return out
