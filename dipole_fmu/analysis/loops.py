"""The closed loops of a scenario: one of our controller FMUs driving one of our plant FMUs.

A loop is found from the FMUs' model names (:data:`dipole_fmu.fmu.models.MODELS`): a controller
and a plant of the same ``system`` connected both ways.  It carries their declarations and what the
continuous-time reference, the summary and the figures need: gains, the plant's step parameters and
initial state (the scenario's values over the FMUs' defaults) and the recorded columns of its
states, inputs and branch.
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
    controller_model, plant_model : type
        Their declarations (:class:`~dipole_fmu.fmu.controllers.ControllerModel`,
        :class:`~dipole_fmu.fmu.plants.PlantModel` subclasses).
    gains : UnicycleGains, BrockettGains or PolarGains
    x0 : tuple of float
        Initial plant state.
    states : tuple of str
        Columns of the plant state (``plant.x``, ...).
    goal : tuple of float
        The goal state (the controller's goal parameters, or the origin).
    plant_parameters : dict
        The plant's step parameters.
    """

    controller: str
    plant: str
    controller_model: type
    plant_model: type
    gains: object
    x0: tuple
    states: tuple
    goal: tuple
    plant_parameters: dict

    @property
    def position(self):
        """The columns of the plant's position states."""
        return tuple(f"{self.plant}.{s}" for s in self.plant_model.position)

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
        if cmodel is None or cmodel.role != "controller":
            continue
        for plant, pmodel in models.items():
            if (pmodel is None or pmodel.role != "plant" or pmodel.system != cmodel.system
                    or (plant, ctrl) not in linked or (ctrl, plant) not in linked):
                continue
            cvalues, pvalues = scenario.component(ctrl).start_values, scenario.component(plant).start_values
            cstart = {v.name: v.start for v in cmodel.interface if v.start is not None}
            pstart = {v.name: v.start for v in pmodel.interface if v.start is not None}
            gains = cmodel.gains_class(**{n: cvalues.get(n, cstart[n]) for n in cmodel.gain_names})
            loops.append(Loop(ctrl, plant, cmodel, pmodel, gains,
                              tuple(float(pvalues.get(n, pstart[n])) for n in pmodel.initial_parameters),
                              tuple(f"{plant}.{s}" for s in pmodel.states), cmodel.goal(gains, len(pmodel.states)),
                              {n: pvalues.get(n, pstart[n]) for n in pmodel.step_parameters}))
            break
    return loops


def statistics_columns(loops, columns):
    """Which recorded columns the run's statistics take, from the loops' declarations
    (:class:`~dipole_fmu.sim.statistics.RunStatistics`' keyword arguments): ``inputs``, the commands
    each plant is driven by (the controller's outputs of the plant's declared inputs); ``branches``,
    the controllers' ``branch``; ``paths``, each plant's declared position states (``{plant: [x,
    y]}`` for a unicycle, the whole state for the Brockett integrator); ``peaks``, the applied
    outputs a wheel-limited plant computes its peak wheel speed from. Only what is recorded."""
    inputs, branches, paths, peaks = [], [], {}, []
    for loop in loops:
        inputs += [c for c in (loop.column(v) for v in loop.plant_model.inputs) if c in columns]
        if "branch" in {v.name for v in loop.controller_model.interface} and loop.column("branch") in columns:
            branches.append(loop.column("branch"))
        if all(c in columns for c in loop.position):
            paths[loop.plant] = list(loop.position)
        if loop.plant_model.peak_wheel_speed is not None:
            wanted = [f"{loop.plant}.{n}" for n in loop.plant_model.applied_outputs]
            peaks += wanted if all(c in columns for c in wanted) else []
    return {"inputs": inputs, "branches": branches, "paths": paths, "peaks": peaks}


@dataclass
class LoopReference:
    """The continuous-time reference of a loop at the recorded times."""

    states: np.ndarray
    """Shape (len(t), number of states)."""
    inputs: np.ndarray
    """(u1, u2) along the reference, shape (len(t), 2)."""
    branches: np.ndarray


def loop_reference(loop, t):
    """:func:`~dipole_fmu.analysis.reference.closed_loop_solution` of a loop at the times ``t``."""
    from .reference import closed_loop_solution, reference_inputs

    if loop.controller_model.switching_events is None:
        raise ValueError(f"no continuous reference for {loop.controller} ({loop.controller_model.model_name}): the "
                         "reference integrates the dipole laws (12)/(13) and (17) only")
    states, branches = closed_loop_solution(loop.controller_model, loop.plant_model, loop.x0, loop.gains, t,
                                            loop.plant_parameters)
    return LoopReference(states, reference_inputs(loop.controller_model, states, branches, loop.gains), branches)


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
