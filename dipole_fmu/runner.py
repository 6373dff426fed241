"""The main job: co-simulate a scenario, write results, summary and figures."""
from __future__ import annotations

import os
import shutil
import time
from contextlib import contextmanager
from pathlib import Path
from typing import NamedTuple

import numpy as np

from .sim.master import MASTERS, MasterError, RunStatus
from .sim.stop import GoalTest
from .errors import ResultWriteError
from .files import write_json
from .sim.results import RESULT_NAMES, ResultWriter
from .sim.statistics import RunStatistics
from .analysis.loops import deviation, find_loops, loop_reference, statistics_columns
from .errors import OutputBusyError
from .signals import on_signals


def summarize(scenario, stats, status, message, wall):
    """The JSON summary of a run (docs/running.md has the fields), from its running statistics
    (:class:`~dipole_fmu.sim.statistics.RunStatistics`)."""
    final = stats.final()
    summary = {"scenario": scenario.name, "master": scenario.master, "step": scenario.step,
               "status": status, "message": message, "end_time": stats.last_time,
               "steps": max(stats.rows - 1, 0), "wall_time_s": wall, "final": final,
               "parameters": {c.name: dict(c.start_values) for c in scenario.components},
               "input_extremes": stats.input_extremes(), "control_effort": stats.control_effort(),
               "path_length": stats.path_lengths(), "branch_switches": stats.branch_switches()}
    stop = scenario.stop
    if stop is not None and stats.rows:
        # the run ends at the first point that reaches the goal: if the last one does, that is it
        pos, head, which = stop.error([final[s] for s in stop.state])
        reached = stop.reached([final[s] for s in stop.state])
        summary["goal"] = {"goal": stop.goal, "reached": bool(reached),
                           "time_to_tolerance": stats.last_time if reached else None,
                           "distance": pos, "heading_error": head, "heading_reached": which if reached else None,
                           "nearest_heading": which}
        if status == RunStatus.COMPLETED and not reached:  # it ran to its stop time without reaching the goal
            summary["status"] = NOT_CONVERGED
    return summary


#: a run with a goal that reached its stop time without reaching it (the summary's and a sweep point's status)
NOT_CONVERGED = "not converged"


def _try_lock(path):
    """An exclusive lock on the file ``path`` that goes with the process holding it: its release
    function, or None when another process holds it. POSIX: ``flock`` (what filelock's UnixFileLock
    does, without its import: 20 ms of a 0.3 s run); elsewhere ``filelock``."""
    if os.name == "posix":
        import fcntl
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            return None
        except OSError:
            os.close(fd)
            raise

        def release():
            try:
                fcntl.flock(fd, fcntl.LOCK_UN)
            finally:
                os.close(fd)
        return release
    import filelock
    lock = filelock.FileLock(path, timeout=0, thread_local=False)
    try:
        lock.acquire()
    except filelock.Timeout:
        return None
    return lock.release


@contextmanager
def output_lock(out_dir):
    """Hold an exclusive lock on ``out_dir`` (``out_dir/.lock``, with the holder's process id) for a
    run; a second run into the same folder is refused at once with :class:`OutputBusyError` instead
    of mixing its files. The lock is the operating system's (:func:`_try_lock`: POSIX and Windows
    alike) and goes with the process that holds it."""
    path = Path(out_dir) / ".lock"
    release = _try_lock(path)
    if release is None:
        try:
            holder = path.read_text().strip()
        except OSError:
            holder = ""
        raise OutputBusyError(f"{out_dir}: another run is writing into this folder"
                              + (f" (process {holder})" if holder else "")
                              + "; wait for it or choose another --out") from None
    try:
        path.write_text(f"{os.getpid()}\n")
        yield
    finally:
        try:
            path.write_text("")
        finally:
            release()


def stop_on_signals(master):
    """While active, SIGINT and SIGTERM ask ``master`` to stop after the current step (the results
    so far stay valid; :func:`dipole_fmu.signals.on_signals`)."""
    return on_signals(lambda name: setattr(master, "stop_requested", name))


class RunResult(NamedTuple):
    """What :func:`run_scenario` returns."""

    summary: dict
    t: np.ndarray
    """The times of :attr:`data`'s rows."""
    data: dict
    """Recorded columns by ``component.variable``, for figures: every recorded row of a run of up to
    about 40,000 rows, of a longer one the extremes of 1,024 to 2,048 buckets of rows
    (:class:`~dipole_fmu.sim.preview.Preview`, the summary's ``figure_rows``); the whole result is
    in the file (:func:`~dipole_fmu.sim.reading.read_results`)."""
    loops: list
    """The scenario's controller-plant loops (:func:`~dipole_fmu.analysis.loops.find_loops`)."""
    references: dict
    """Controller name -> :class:`~dipole_fmu.analysis.loops.LoopReference` (with ``reference=True``)."""


def compare_with_references(loops, t, data):
    """The continuous-time reference of every loop whose states were recorded, and the summary's
    ``reference`` entry (largest deviation of each recorded state and input)."""
    references, entry = {}, {}
    for loop in loops:
        if len(t) > 1 and all(s in data for s in loop.states):
            references[loop.controller] = ref = loop_reference(loop, t)
            entry[loop.controller] = {"max_deviation": deviation(loop, ref, data)}
    return references, entry


def run_scenario(scenario, out_dir, progress=None, reference=False, after=None):
    """Co-simulate ``scenario`` and write ``results.csv`` (or ``results.parquet``) and ``summary.json``
    into ``out_dir``.

    Parameters
    ----------
    scenario : Scenario
    out_dir : path-like
    progress : bool or None
        Progress bar (default: on a terminal, for long runs).
    reference : bool
        Also integrate the continuous-time reference of each loop (solve_ivp) and add the largest
        deviation from it to the summary (``"reference"``).
    after : callable or None
        ``after(result)`` while the output folder is still locked (the figures).

    Returns
    -------
    RunResult
        A failed run still writes both files (with what was computed) before
        :class:`MasterError` propagates.
    """
    scenario = scenario.resolved()  # its built-in FMUs made where missing or stale
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    with output_lock(out_dir):
        result = _run_locked(scenario, out_dir, progress, reference)
        if after is not None:
            after(result)
        return result


#: the figures' and the reference's rows: the recorded rows' extremes in at least this many buckets
#: (:class:`~dipole_fmu.sim.preview.Preview`: every row up to about 40,000 rows of 8 columns)
PREVIEW_BUCKETS = 1024


def _run_locked(scenario, out_dir, progress, reference):
    columns = [f"{c}.{v}" for c, v in scenario.record]
    loops = find_loops(scenario)
    stop = scenario.stop
    stop_fn = None
    if stop is not None:
        inputs = statistics_columns(loops, columns)["inputs"]
        stop_fn = GoalTest(stop, [columns.index(s) for s in stop.state], [columns.index(c) for c in inputs])
    master = MASTERS[scenario.master](scenario.components, scenario.connections, scenario.step,
                                      scenario.stop_time, scenario.start_time, scenario.record, stop_fn,
                                      progress)
    master.setup()  # FMUs instantiated, order and exchanges prepared: nothing is written before
    start = time.perf_counter()
    error = None
    writer = None
    # before the old CSV is truncated: a summary that says a run is under way, never an old one
    # beside new results (if the final summary cannot be written, or the process is killed)
    write_json(out_dir / "summary.json", {"scenario": scenario.name, "status": "running", "pid": os.getpid()})
    result_path = out_dir / RESULT_NAMES[scenario.output_format]
    try:
        for name in RESULT_NAMES.values():  # no result of an earlier run in the other format beside it
            other = out_dir / name
            if other != result_path and other.is_file():
                other.unlink()
            elif other != result_path and other.is_dir():
                shutil.rmtree(other)
        unsigned = [f"{c}.{v}" for c, v in scenario.record if master.instances[c].fmi_type(v).name == "UInt64"]
        writer = ResultWriter(result_path, columns, every=scenario.record_every, format=scenario.output_format,
                              unsigned=unsigned, statistics=statistics_columns(loops, columns),
                              preview=PREVIEW_BUCKETS)
        with stop_on_signals(master):
            status = master.run(writer)
        message = master.message
    except (MasterError, ResultWriteError) as exc:
        status, message, error = RunStatus.FAILED, str(exc), exc
    except Exception as exc:  # a defect: the summary still ends in a final status, then it propagates
        status, message, error = RunStatus.FAILED, f"internal error: {type(exc).__name__}: {exc}", exc
    finally:
        master.free()
        if writer is not None:
            try:
                writer.close()
            except ResultWriteError as exc:
                status, message, error = RunStatus.FAILED, str(exc), error or exc
    stats = writer.stats if writer is not None else RunStatistics(columns)
    summary = summarize(scenario, stats, status, message, time.perf_counter() - start)
    summary["loop"] = master.loop  # "compiled", "python" or "continuous"
    if hasattr(master, "switches"):  # the continuous master: the state events that changed a discrete output
        summary["events"] = master.events
        summary["switches"] = [{"time": s, "variable": v, "before": a, "after": b} for s, v, a, b in master.switches]
    summary["loop_seconds"] = master.loop_seconds  # the step loop alone (from the first doStep)
    summary["loop_steps_per_s"] = master.steps_done / master.loop_seconds if master.loop_seconds > 0 else None
    if scenario.record_every > 1:
        summary["output_interval"] = scenario.record_every * scenario.step
    if master.stop_requested is not None:
        summary["interrupted_by"] = master.stop_requested
    references = {}
    t, data = np.empty(0), {}
    if writer is not None and writer.preview.count:
        t, values = writer.preview.arrays()
        data = {c: values[:, i] for i, c in enumerate(columns)}
        if len(t) < writer.preview.count:
            summary["figure_rows"] = len(t)  # (of the rows recorded: each bucket's extremes)
    if reference and error is None:
        try:
            references, summary["reference"] = compare_with_references(loops, t, data)
        except Exception as exc:  # the run and its results stand; say why there is no reference
            summary["reference"] = {"error": f"{type(exc).__name__}: {' '.join(str(exc).split())}"}
    try:
        write_json(out_dir / "summary.json", summary)
    except ResultWriteError as exc:
        if error is not None:  # the first failure is the one to report; name both
            raise ResultWriteError(f"{error}; and {exc}") from None
        raise
    if error is not None:
        raise error
    return RunResult(summary, t, data, loops, references)
