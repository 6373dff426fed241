"""A co-simulation system: named FMU instances, their start values, and output -> input connections."""
from __future__ import annotations

from dataclasses import dataclass, field
from graphlib import CycleError, TopologicalSorter
from pathlib import Path
from ..errors import SystemDefinitionError


@dataclass(frozen=True)
class Component:
    """One FMU instance.

    Attributes
    ----------
    name : str
        Instance name, unique in the system.
    fmu : pathlib.Path
        The .fmu file.
    start_values : dict
        Parameter and start values by variable name, set during initialization.
    """

    name: str
    fmu: Path
    start_values: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Connection:
    """``src_component.src_variable -> dst_component.dst_variable``."""

    src: str
    src_var: str
    dst: str
    dst_var: str

    def __str__(self):
        return f"{self.src}.{self.src_var} -> {self.dst}.{self.dst_var}"


def feedthrough(model_description):
    """Inputs each output depends on directly, from ModelStructure/Outputs.

    Returns
    -------
    dict
        Output name -> set of input names (all inputs where ``dependencies`` is absent, as
        FMI 2.0 and 3.0 prescribe).
    """
    inputs = {v.name for v in model_description.modelVariables if v.causality == "input"}
    deps = {}
    for unknown in model_description.outputs:
        if unknown.dependencies is None:
            deps[unknown.variable.name] = set(inputs)
        else:
            deps[unknown.variable.name] = {d.name for d in unknown.dependencies if d.causality == "input"}
    return deps


def stepping_order(names, connections, descriptions):
    """Gauss-Seidel order: a component goes after every component that feeds it through an
    input on which one of its connected outputs depends directly.

    Components whose outputs depend on no input come first. A cycle of direct dependencies
    is an algebraic loop: reported, not guessed.

    Parameters
    ----------
    names : list of str
        Components in declaration order (ties keep this order).
    connections : list of Connection
    descriptions : dict
        Component name -> fmpy ModelDescription.

    Returns
    -------
    list of str
    """
    ft = {n: feedthrough(descriptions[n]) for n in names}
    # only the outputs that feed another component order the components (an output no one reads,
    # such as the wheel plant's applied speeds, adds no dependency)
    connected = {n: {c.src_var for c in connections if c.src == n} for n in names}
    direct_inputs = {n: set().union(set(), *(deps for out, deps in ft[n].items() if out in connected[n])) for n in names}
    before = {n: set() for n in names}
    for c in connections:
        if c.dst_var in direct_inputs[c.dst] and c.src != c.dst:
            before[c.dst].add(c.src)
        elif c.dst_var in direct_inputs[c.dst]:
            raise SystemDefinitionError(f"algebraic loop: {c} feeds an output of {c.dst} back to itself")
    sorter = TopologicalSorter(before)
    try:
        sorter.prepare()
    except CycleError as exc:
        loop = sorted(set(exc.args[1]))
        raise SystemDefinitionError("algebraic loop through direct feedthrough between: " + ", ".join(loop)) from None
    order, ready = [], []
    while sorter.is_active():  # of the components ready, the first declared steps first
        ready += sorter.get_ready()
        first = min(ready, key=names.index)
        ready.remove(first)
        order.append(first)
        sorter.done(first)
    return order
