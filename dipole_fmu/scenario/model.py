"""A validated scenario (:class:`Scenario`) and its goal test (:class:`StopCondition`)."""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import ScenarioError
from ..sim.system import Component
from .checks import check_model_parameters, check_not_driven, check_settable
from .values import check_times, hint, output_format_for, record_every_for, typed


@dataclass
class StopCondition:
    """Goal test on recorded state variables.

    With ``heading_tolerance`` the first two variables are a position and the third a heading
    (wrapped; ``accept_opposite_heading`` also accepts goal + pi); otherwise the Euclidean
    norm of ``state - goal`` is compared with ``tolerance``.
    """

    state: list
    goal: list
    position_tolerance: float = None
    heading_tolerance: float = None
    accept_opposite_heading: bool = False
    tolerance: float = None

    def error(self, values):
        """(position error, heading error or None, reached heading label or None)."""
        if self.heading_tolerance is None:
            return math.sqrt(sum((v - g) ** 2 for v, g in zip(values, self.goal))), None, None
        pos = math.hypot(values[0] - self.goal[0], values[1] - self.goal[1])
        dh = (values[2] - self.goal[2] + math.pi) % (2 * math.pi) - math.pi
        if self.accept_opposite_heading and abs(dh) > math.pi / 2:
            return pos, math.pi - abs(dh), "opposite"
        return pos, abs(dh), "goal"

    def reached(self, values):
        pos, head, _ = self.error(values)
        if self.heading_tolerance is None:
            return pos <= self.tolerance
        return pos <= self.position_tolerance and head <= self.heading_tolerance


@dataclass(kw_only=True)
class Scenario:
    """A validated scenario, ready to run once :meth:`resolved` (loading builds nothing: the built-in
    FMUs are checked against their declarations, and made when a run asks for them)."""

    path: Path
    name: str
    description: str
    components: list
    connections: list
    master: str
    step: float
    start_time: float
    stop_time: float
    record: list
    stop: StopCondition = None
    #: component name -> its FMU's model description (of a built-in FMU: its declaration's, until
    #: :meth:`resolved` reads the built file's)
    descriptions: dict = field(default_factory=dict)
    #: the backend of the built-in FMUs (``simulation.backend``, or ``run --backend``)
    backend: str = "native"
    #: where the built-in FMUs come from (:func:`~dipole_fmu.scenario.fmus.fmu_provider`)
    fmus: object = None
    #: record every n-th communication point (``output.interval`` / ``--output-interval``) and the last
    record_every: int = 1
    #: the result file's format (``output.format`` / ``--format``): ``"csv"`` or ``"parquet"``
    output_format: str = "csv"
    #: the FMI version of the built-in FMUs (``simulation.fmi``, or ``run --fmi``): 2 or 3
    fmi: int = 2
    #: component name -> (model name, backend, FMI version) of each built-in FMU
    builtin: dict = field(default_factory=dict)
    #: True once :meth:`resolved`: every FMU file is there and every description is its file's
    is_resolved: bool = False

    def component(self, name):
        return next(c for c in self.components if c.name == name)

    def resolved(self):
        """This scenario with its built-in FMUs made (the provider builds what is missing or stale,
        :meth:`~dipole_fmu.packaging.backends.BuiltinFmus.path`) and every description read from
        its FMU file (which is loaded: a missing binary for this platform is said here)."""
        from .fmus import provide
        return self if self.is_resolved else provide(self)

    def with_overrides(self, master=None, step=None, stop_time=None, sets=(), output_interval=None,
                       output_format=None):
        """A copy with command-line overrides applied and validated (``--set COMP.NAME=VALUE``)."""
        from ..sim.master import MASTERS
        comps = {c.name: dict(c.start_values) for c in self.components}
        changed = {}
        for item in sets:
            key, sep, value = item.partition("=")
            comp, dot, var = key.partition(".")
            where = f"--set {item}"
            if not sep or not dot:
                raise ScenarioError(f"{where}: expected COMPONENT.NAME=VALUE")
            if comp not in comps:
                raise ScenarioError(f"{where}: unknown component {comp!r}{hint(comp, comps)}")
            md_vars = {v.name: v for v in self.descriptions[comp].modelVariables}
            check_settable(where, var, md_vars)
            check_not_driven(where, comp, var, self.connections)
            comps[comp][var] = typed(where, md_vars[var], value, from_text=True)
            changed.setdefault(comp, []).append(item)
        # the combination is checked once every value is applied (k and k1 may come in any order,
        # and a --set may complete a file's values: load the file with check_parameters=False)
        for comp, values in comps.items():
            items = changed.get(comp)
            where = (f"--set {' --set '.join(items)}" if items
                     else f"{self.path}: components.{comp}.parameters")
            check_model_parameters(where, self.fmus, self.descriptions[comp], values)
        out = dataclasses.replace(
            self, components=[Component(c.name, c.fmu, comps[c.name]) for c in self.components])
        if master is not None:
            if master not in MASTERS:
                raise ScenarioError(f"--master: unknown master {master!r}; choose from {', '.join(MASTERS)}")
            out.master = master
        if step is not None:
            out.step = step
            if output_interval is None and self.record_every > 1:  # the file's interval, at the new step
                output_interval = self.record_every * self.step
        if output_interval is not None:
            out.record_every = record_every_for("--output-interval", output_interval, out.step)
        if stop_time is not None:
            out.stop_time = stop_time
        if output_format is not None:
            out.output_format = output_format_for("--format", output_format)
        check_times(str(self.path), out.step, out.start_time, out.stop_time, "--step/--stop-time")
        return out
