"""The closed loop's Jacobian at a state, from the FMUs' directional derivatives and from the
library's symbolic ones; at the goal, where none exists, the measured convergence rates.

A loop of a controller and a plant (:func:`~.loops.find_loops`) is ``dq/dt = f(q, u(y(q)))``: its
Jacobian at ``q`` is ``A = f_q + f_u u_y y_q``. :func:`fmu_linearization` takes every factor from the
native FMUs' Model Exchange interface (fmi2GetDirectionalDerivative or fmi3GetDirectionalDerivative:
the plant's state derivatives by its states and inputs, its connected outputs by its states, the
controller's connected outputs by its inputs, on the branch the controller decides at ``q``);
:func:`symbolic_linearization` takes them from the library (:mod:`dipole_fmu.core`: the generated
sympy derivatives of the same formulas). Both exist only on a branch, away from its switches and from
the goal: at the goal the laws are not differentiable (a smooth feedback cannot stabilize a
nonholonomic system, Brockett's condition, the paper's reference [1]), and
:func:`convergence_rates` measures instead how fast a run approaches it.
"""
from __future__ import annotations

import math
from ctypes import c_double
from typing import NamedTuple

import numpy as np

from ..errors import FmiCallError, UsageError
from .loops import find_loops


class Linearization(NamedTuple):
    """The closed loop's Jacobian at a state."""

    states: tuple
    """The plant's state columns (``plant.x``, ...), the rows and columns of the matrices."""
    state: tuple
    branch: int
    branch_name: str
    fmu: np.ndarray
    """From the FMUs' directional derivatives."""
    symbolic: np.ndarray
    """From the library's symbolic Jacobians."""
    across: tuple = ()
    """On a switching surface: the other branches decided next to the state (:func:`branches_beside`),
    as ``(state variable, branch name)``; the matrices are :attr:`branch`'s one side. Empty: on no surface."""

    @property
    def eigenvalues(self):
        return np.linalg.eigvals(self.fmu)

    @property
    def difference(self):
        """max |fmu - symbolic| / max(1, |symbolic|) (Frobenius norms)."""
        return float(np.linalg.norm(self.fmu - self.symbolic) / max(1.0, np.linalg.norm(self.symbolic)))


def the_loop(scenario, controller=None):
    """The loop of ``scenario`` (the one of ``controller`` if it has several)."""
    loops = find_loops(scenario)
    if controller is not None:
        loops = [lp for lp in loops if lp.controller == controller]
    if not loops:
        raise UsageError(f"{scenario.path}: no loop of ours" + (f" with controller {controller!r}" if controller else ""))
    if len(loops) > 1:
        raise UsageError(f"{scenario.path}: {len(loops)} loops ({', '.join(lp.controller for lp in loops)}): name one "
                         "with --loop")
    return loops[0]


def at_goal(loop, state):
    """Whether the state is within the controller's goal radius (where the law stops)."""
    goal = loop.goal
    position = [loop.plant_model.states.index(s) for s in loop.plant_model.position]
    radius = getattr(loop.gains, "r_stop", 0.0)
    return math.dist([state[i] for i in position], [goal[i] for i in position]) <= max(radius, 1e-12)


def symbolic_linearization(loop, state):
    """``A = f_q + f_u u_q`` from the library: the plant's :attr:`jacobian` and the controller's
    :attr:`law_jacobian` on the branch its law decides at ``state`` (from no branch)."""
    controller, plant = loop.controller_model, loop.plant_model
    command = controller.law(*state, loop.gains)
    branch = command.branch
    f = np.array(plant.jacobian(list(state), list(command[:2]), loop.plant_parameters))
    n = len(plant.states)
    return f[:, :n] + f[:, n:] @ np.array(controller.law_jacobian(*state, loop.gains, branch)), branch


#: how far beside the state (relative, at least absolute) :func:`branches_beside` looks for another branch
BESIDE = 1e-9


def branches_beside(loop, state):
    """The branches the law decides (from no branch, as at the state) a step of :data:`BESIDE` beside
    ``state`` along each state variable, where they differ from the state's own: ``(state column,
    branch number)`` pairs, empty unless the state lies on a switching surface (where the Jacobian is
    one side's)."""
    law, gains = loop.controller_model.law, loop.gains
    here = law(*state, gains).branch
    found = []
    for i, column in enumerate(loop.states):
        h = BESIDE * max(1.0, abs(state[i]))
        for sign in (-1.0, 1.0):
            q = list(state)
            q[i] += sign * h
            branch = law(*q, gains).branch
            if branch != here and (column, branch) not in found:
                found.append((column, branch))
    return found


def provides_directional_derivatives(fmu):
    """Whether an FMU's Model Exchange interface declares directional derivatives (its
    modelDescription.xml's flag: fmpy reads FMI 2.0's, not FMI 3.0's plural one)."""
    import xml.etree.ElementTree as ET
    import zipfile

    from ..packaging.model_description import DERIVATIVE_FLAGS
    with zipfile.ZipFile(fmu) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    me = root.find("ModelExchange")
    flag = DERIVATIVE_FLAGS.get(root.get("fmiVersion"), ("providesDirectionalDerivative",))[0]
    return me is not None and me.get(flag) in ("true", "1")


def check_loop_path(scenario, loop):
    """Refuse (UsageError) a loop whose Jacobian the FMUs cannot give: its controller or plant without
    directional derivatives, or a signal between them through another component (fed by the loop and
    feeding it: its derivatives would be left out, the Jacobian wrong)."""
    components = {c.name: c for c in scenario.components}
    ends = {loop.plant: loop.controller, loop.controller: loop.plant}
    fed = set(ends)  # what the loop's values reach
    while True:
        more = {c.dst for c in scenario.connections if c.src in fed} - fed
        if not more:
            break
        fed |= more
    through = [c for c in scenario.connections if c.dst in ends and c.src != ends[c.dst] and c.src in fed]
    for name in dict.fromkeys([loop.controller, loop.plant, *(c.src for c in through)]):
        if not provides_directional_derivatives(components[name].fmu):
            via = next((c for c in through if c.src == name), None)
            where = f" (it feeds {via.dst}.{via.dst_var})" if via else ""
            raise UsageError(f"{scenario.path}: component {name}{where}: {components[name].fmu} provides no "
                             "directional derivatives (its modelDescription.xml's ModelExchange does not declare "
                             "them): no Jacobian of the loop")
    if through:
        c = through[0]
        raise UsageError(f"{scenario.path}: {c.dst}.{c.dst_var} comes from {c.src}.{c.src_var}, not from the loop's "
                         f"{ends[c.dst]}: linearize takes a loop whose controller and plant are connected directly")


def fmu_linearization(scenario, loop, state):
    """``A = f_q + f_u u_y y_q`` from the FMUs' directional derivatives, at ``state``: the loop's
    controller and plant instantiated for Model Exchange and initialized with the scenario's values,
    the plant's states set, the connected values moved, the controller's branch decided by an event
    update."""
    from ..sim.instance import MODEL_EXCHANGE, FmuInstance

    components = {c.name: c for c in scenario.components}
    into_controller = [c for c in scenario.connections if c.src == loop.plant and c.dst == loop.controller]
    into_plant = [c for c in scenario.connections if c.src == loop.controller and c.dst == loop.plant]
    made = []
    try:
        for name in (loop.controller, loop.plant):
            inst = FmuInstance(components[name].fmu, name, interface=MODEL_EXCHANGE)
            made.append(inst)
            inst.initialize(scenario.start_time, scenario.stop_time, **components[name].start_values)
        ctrl, plant = made
        for inst in made:
            inst.model_exchange("continuous-time mode")
        n = len(loop.plant_model.states)
        states = (c_double * n)(*state)
        plant.model_exchange("set states", states, n)
        for inst in made:
            inst.model_exchange("event mode")

        def move():
            for c in into_controller:
                ctrl.set(**{c.dst_var: plant.get(c.src_var)[0]})
            for c in into_plant:
                plant.set(**{c.dst_var: ctrl.get(c.src_var)[0]})
        move()
        for inst in made:
            inst.update_discrete_states()
        move()
        branch = int(ctrl.get("branch")[0])
        names = loop.plant_model.states
        f = plant.directional_derivatives([f"der({s})" for s in names], [*names, *[c.dst_var for c in into_plant]])
        y_q = plant.directional_derivatives([c.src_var for c in into_controller], list(names))
        u_y = ctrl.directional_derivatives([c.src_var for c in into_plant], [c.dst_var for c in into_controller])
        return f[:, :n] + f[:, n:] @ u_y @ y_q, branch
    finally:
        for inst in made:
            inst.free()


def linearize(scenario, state, controller=None):
    """The :class:`Linearization` of a scenario's loop at ``state`` (FMUs and library); a
    :class:`~dipole_fmu.errors.UsageError` at the goal or where a derivative does not exist."""
    loop = the_loop(scenario, controller)
    state = tuple(float(v) for v in state)
    if len(state) != len(loop.plant_model.states):
        raise UsageError(f"--at: {len(state)} numbers, the state of {loop.plant} has {len(loop.plant_model.states)} "
                         f"({', '.join(loop.plant_model.states)})")
    if at_goal(loop, state):
        raise NotDifferentiable(loop, "the state is at the goal")
    check_loop_path(scenario, loop)
    try:
        fmu, branch = fmu_linearization(scenario, loop, state)
    except FmiCallError as exc:
        raise NotDifferentiable(loop, str(exc)) from None
    symbolic, symbolic_branch = symbolic_linearization(loop, state)
    if symbolic_branch != branch:  # (the FMU's and the library's decisions are the same: tested)
        raise RuntimeError(f"the FMU decides branch {branch}, the library {symbolic_branch}")
    names = loop.controller_model.branch_names()
    across = tuple((column, names.get(b, str(b))) for column, b in branches_beside(loop, state))
    return Linearization(loop.states, state, branch, names.get(branch, str(branch)), fmu, symbolic, across)


class NotDifferentiable(Exception):
    """No Jacobian at the state (the goal, or a derivative that does not exist there)."""

    def __init__(self, loop, why):
        super().__init__(why)
        self.loop = loop


class Rate(NamedTuple):
    """A fitted exponential decay ``|q| ~ exp(-rate t)`` of one quantity along a run."""

    name: str
    rate: float
    start: float
    end: float


#: the rates are fitted where the fitted quantity lies in [FIT_LOW, FIT_HIGH] and the distance r to the
#: goal is at most FIT_HIGH: near the goal, where the decay is the linear one
FIT_LOW, FIT_HIGH = 1e-7, 1e-2


def _fit(name, t, value, near):
    """The decay rate of ``value`` over where it lies in [FIT_LOW, FIT_HIGH] and ``near`` holds (a
    least-squares line through log |value|), or None."""
    value = np.abs(np.asarray(value, dtype=float))
    inside = (value >= FIT_LOW) & (value <= FIT_HIGH) & near
    if inside.sum() < 10:
        return None
    slope = np.polyfit(t[inside], np.log(value[inside]), 1)[0]
    return Rate(name, float(-slope), float(t[inside][0]), float(t[inside][-1]))


def convergence_rates(t, data, loop):
    """The measured decay rates along a run (its times and columns by name) of the distance to the
    goal r, the heading error (the goal heading or its opposite, whichever is nearer: the paper's law
    arrives at either) and the output h, each fitted where it lies in [FIT_LOW, FIT_HIGH] while r is
    at most FIT_HIGH (near the goal: a heading error that small far from it decays otherwise), up to
    where r falls below 1e-8."""
    t = np.asarray(t, dtype=float)
    position = [loop.plant_model.states.index(s) for s in loop.plant_model.position]
    q = np.column_stack([data[c] for c in loop.states])
    r = np.sqrt(sum((q[:, i] - loop.goal[i]) ** 2 for i in position))
    # (up to where r is 1e-8: the law stops the robot within its r_stop, and its heading with it)
    end = int(np.argmax(r < 1e-8)) if (r < 1e-8).any() else len(t)
    t, q, r = t[:end], q[:end], r[:end]
    data = {name: np.asarray(values)[:end] for name, values in data.items()}
    near = r <= FIT_HIGH
    rates = [_fit("r", t, r, near)]
    if loop.plant_model.path_plot == "plane":
        error = np.mod(q[:, 2] - loop.goal[2] + np.pi, 2 * np.pi) - np.pi
        rates.append(_fit("heading error", t, np.minimum(np.abs(error), np.pi - np.abs(error)), near))
    if loop.column("h") in data:
        rates.append(_fit("h", t, data[loop.column("h")], near))
    return [rate for rate in rates if rate is not None]
