"""A sweep's points run where they are sent (a Dask worker, or this process): one co-simulation a
point, its outcome as one row.

What a worker gets once (:class:`SweepSpec`, scattered to every worker) is the resolved scenario
and the bytes of its FMUs; the FMUs are written once per worker process into a cache keyed by
their SHA-256, and loaded once per process (:mod:`dipole_fmu.sim.loaded`), whatever the number of
points. A point's own problem (a value the model refuses, an FMU error, its time limit) is its
row's ``status`` and ``message``; it never stops the batch.
"""
from __future__ import annotations

import dataclasses
import hashlib
import math
import os
import tempfile
import time
from pathlib import Path

from ..analysis.loops import find_loops, statistics_columns
from ..sim.stop import GoalTest
from ..scenario.loader import ScenarioError
from ..sim.master import FIXED_STEP_MASTERS, MASTERS, MasterError, RunStatus
from ..sim.results import ResultWriter
from ..sim.system import Component, SystemDefinitionError
from .rows import OUTCOME_COLUMNS, outcome_row, timeout_message

#: a point's time limit, in seconds of wall time (``--timeout``)
DEFAULT_TIMEOUT = 60.0


@dataclasses.dataclass
class SweepSpec:
    """What every worker needs: the scenario, its FMU files' bytes by SHA-256 and which component
    uses which (the workers write them into their own cache, so they need no shared folder)."""

    scenario: object
    fmus: dict
    digests: dict
    timeout: float = DEFAULT_TIMEOUT

    @classmethod
    def of(cls, scenario, timeout=DEFAULT_TIMEOUT):
        fmus, digests = {}, {}
        for comp in scenario.components:
            data = Path(comp.fmu).read_bytes()
            digests[comp.name] = digest = hashlib.sha256(data).hexdigest()
            fmus[digest] = data
        return cls(scenario, fmus, digests, timeout)


_WRITTEN = set()  # per process: the digests of the FMU files found (or written) in the cache


def fmu_cache():
    """Where a worker keeps the FMUs of the sweeps it runs (by SHA-256)."""
    from ..sim.compiled import cache_dir
    return cache_dir() / "sweep-fmus"


def local_scenario(spec):
    """The spec's scenario with its FMUs in this process's cache (each file written, or checked by
    its digest, once per process). The scenario is the spec's own every time: a worker serves sweeps
    of other scenarios over the same FMUs (another scheduler's client, ``sweep --versus``)."""
    folder = fmu_cache()
    for digest, data in spec.fmus.items():
        if digest in _WRITTEN:
            continue
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / f"{digest}.fmu"
        # a file at the digest's path is taken only if it is those bytes (a stale or planted file is replaced)
        if not (path.is_file() and hashlib.sha256(path.read_bytes()).hexdigest() == digest):
            fd, tmp = tempfile.mkstemp(dir=folder, suffix=".fmu")
            with os.fdopen(fd, "wb") as f:
                f.write(data)
            os.replace(tmp, path)  # atomic: another worker process may write the same bytes
        _WRITTEN.add(digest)
    components = [Component(c.name, folder / f"{spec.digests[c.name]}.fmu", c.start_values)
                  for c in spec.scenario.components]
    return dataclasses.replace(spec.scenario, components=components)


def run_point(scenario, values, timeout=DEFAULT_TIMEOUT):
    """One co-simulation of ``scenario`` with ``values`` (``{"component.name": value}``) set; its
    outcome as a dict of :data:`OUTCOME_COLUMNS`. Never raises for the point's own problems. Its FMU
    instances are made for it and freed after (:class:`PointRunner` keeps them over a batch)."""
    with PointRunner(scenario, timeout, reuse=False) as runner:
        return runner.run(values)


def reusable(description):
    """Whether instances of an FMU may serve point after point, reset between them: this project's
    native FMUs (their reset is the state of a new instance, tested); pythonfmu and other FMUs are
    instantiated a point."""
    return (description.generationTool or "").startswith("dipole-fmu") and "(native C)" in description.generationTool


class PointRunner:
    """Runs points of one scenario one after another, each as :func:`run_point` says. With ``reuse``
    (the default where every FMU is :func:`reusable`) one master's instances serve every point,
    reset between points (fmi2Reset, fmi3Reset): no instantiation per point; an instance that cannot
    be reset (after a failure) is made anew. The rows are the same as point by point."""

    def __init__(self, scenario, timeout=DEFAULT_TIMEOUT, reuse=None):
        self.scenario, self.timeout = scenario, timeout
        if reuse is None:  # (the fixed-step masters rerun on their instances)
            reuse = scenario.master in FIXED_STEP_MASTERS and all(reusable(md) for md in scenario.descriptions.values())
        self.reuse = reuse
        self.master = None
        self._point = None  # the last point run here: its scenario, columns, loops, statistics, stop test, names

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self):
        """Free the kept instances."""
        if self.master is not None:
            self.master.free()
            self.master = None

    def _master(self, sc, stop):
        if self.reuse and self.master is not None:
            self.master.rerun(sc.components, stop)
            return self.master
        master = MASTERS[sc.master](sc.components, sc.connections, sc.step, sc.stop_time, sc.start_time, sc.record,
                                    stop, progress=False, keep_instances=self.reuse)
        if self.reuse:
            self.master = master
        return master

    def run_many(self, points):
        """The rows of ``points`` (``(point id, values)`` pairs), as :meth:`run` makes them: with
        ``reuse``, after a point run here, the next ones in C calls on the same instances
        (:class:`~dipole_fmu.sweep.batch.CompiledBatch`: the same rows); a point the C gives back
        (a failure, an undecided distance) is run here, and the C takes the rest."""
        from .batch import CompiledBatch
        out, batch, i = [], None, 0
        while i < len(points):
            if batch is None or not batch.takes(points[i][1]):
                pid, values = points[i]
                self._point = None
                out.append((pid, self.run(values)))
                i += 1
                batch = CompiledBatch.of(self, self._point) if self.reuse and self._point is not None else None
                continue
            rest = []
            for _, values in points[i:]:
                if not batch.takes(values):
                    break
                rest.append(values)
            rows = batch.run(rest)
            for (pid, values), row in zip(points[i:i + len(rows)], rows):
                if row is None:  # (the Python path makes it; its instances are reset or made anew)
                    row = self.run(values)
                    batch = None
                out.append((pid, row))
            i += len(rows)
            if batch is None and self._point is not None and self._resettable():  # (again, on these instances)
                batch = CompiledBatch.of(self, self._point)
        return out

    def _resettable(self):
        """Whether the kept instances can be reset (none had a fatal status)."""
        from ..sim.instance import FATAL
        return self.master is not None and all(inst.failed_status is None or inst.failed_status < FATAL
                                               for inst in self.master.instances.values())

    def run(self, values):
        """The outcome of the point with ``values`` set (a dict of :data:`OUTCOME_COLUMNS`)."""
        started = time.perf_counter()
        row = dict.fromkeys(OUTCOME_COLUMNS)
        try:
            sc = self.scenario.with_overrides(sets=[f"{k}={v!r}" for k, v in values.items()])
        except ScenarioError as exc:
            row.update(status="refused", converged=False, message=str(exc), wall_time_s=time.perf_counter() - started)
            return row
        columns = [f"{c}.{v}" for c, v in sc.record]
        loops = find_loops(sc)
        statistics = statistics_columns(loops, columns)
        stop = (GoalTest(sc.stop, [columns.index(s) for s in sc.stop.state],
                         [columns.index(c) for c in statistics["inputs"]]) if sc.stop is not None else None)
        peaks = statistics_columns(loops[:1], columns)["peaks"]  # (the point's peak wheel speed: its first loop's)
        self._point = (sc, columns, loops, statistics, stop, set(values))  # (what a CompiledBatch is made of)
        writer = ResultWriter(None, columns, keep=False, statistics=statistics)
        master = self._master(sc, stop)
        timeout = self.timeout
        if math.isfinite(timeout):  # (inf: no limit)
            master.deadline = started + timeout
        message = ""
        try:
            status = master.run(writer)
            message = master.message
        except (MasterError, SystemDefinitionError) as exc:
            status, message = RunStatus.FAILED, str(exc)
        finally:
            if not self.reuse:
                master.free()
        if status == RunStatus.INTERRUPTED and master.stop_requested == "timeout":
            status, message = "timeout", timeout_message(timeout, master.last_time)
        return outcome_row(row, sc, loops, peaks, writer.stats, status, message, time.perf_counter() - started,
                           master.loop_seconds)


#: per process: the sweep spec of the last batch and its runner (the next batch of that sweep runs on
#: the same instances: none made a batch); another sweep's batch closes it
_KEPT = []


def run_batch(spec, points):
    """Run ``points`` (a list of ``(point id, {name: value})``) on this worker, on one set of FMU
    instances where they can be reset (:class:`PointRunner`, kept for the sweep's next batch): a
    list of ``(point id, row)``."""
    if not (_KEPT and _KEPT[0][0] is spec):  # (the spec held here: another sweep's cannot share its id)
        while _KEPT:
            _KEPT.pop()[1].close()
        _KEPT.append((spec, PointRunner(local_scenario(spec), spec.timeout)))
    runner = _KEPT[0][1]
    try:
        return runner.run_many(points)
    except BaseException:  # (not a point's problem: the runner is not kept)
        _KEPT.clear()
        runner.close()
        raise
