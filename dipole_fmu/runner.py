"""The main job: co-simulate a scenario, write results, summary and figures."""
from __future__ import annotations

import signal
import time
from contextlib import contextmanager
from pathlib import Path
from typing import NamedTuple

import numpy as np

from .cosim.master import MASTERS, MasterError, RunStatus
from .cosim.results import ResultWriter, write_json
from .loops import deviation, find_loops, loop_reference


def summarize(scenario, t, data, status, message, wall):
    """The JSON summary of a run (see the README for the fields)."""
    final = {c: float(v[-1]) for c, v in data.items()} if len(t) else {}
    summary = {"scenario": scenario.name, "master": scenario.master, "step": scenario.step,
               "status": status, "message": message, "end_time": float(t[-1]) if len(t) else None,
               "steps": max(len(t) - 1, 0), "wall_time_s": wall, "final": final,
               "parameters": {c.name: dict(c.start_values) for c in scenario.components}}
    extremes = {}
    for c, v in data.items():
        if c.endswith((".u1", ".u2")) and len(v):
            extremes[c] = {"min": float(np.min(v)), "max": float(np.max(v)), "max_abs": float(np.max(np.abs(v)))}
    summary["input_extremes"] = extremes
    summary["branch_switches"] = {c: int(np.count_nonzero(np.diff(v))) for c, v in data.items()
                                  if c.endswith(".branch")}
    stop = scenario.stop
    if stop is not None and len(t):
        state = np.array([data[s] for s in stop.state])
        pos, head, which = stop.error(state[:, -1])
        reached = [stop.reached(state[:, i]) for i in range(state.shape[1])]
        first = next((float(t[i]) for i, r in enumerate(reached) if r), None)
        summary["goal"] = {"goal": stop.goal, "reached": bool(reached[-1]), "time_to_tolerance": first,
                           "distance": pos, "heading_error": head, "heading_reached": which}
    return summary


@contextmanager
def stop_on_signals(master, signals=(signal.SIGINT, signal.SIGTERM)):
    """While active, SIGINT and SIGTERM ask ``master`` to stop after the current step (the
    results so far stay valid); the previous handlers are restored afterwards."""
    def request(signum, frame):
        master.stop_requested = signal.Signals(signum).name

    try:
        previous = {s: signal.signal(s, request) for s in signals}
    except ValueError:  # not the main thread: no handlers, Ctrl-C raises as usual
        previous = {}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


class RunResult(NamedTuple):
    """What :func:`run_scenario` returns."""

    summary: dict
    t: np.ndarray
    data: dict
    """Recorded columns by ``component.variable``."""
    loops: list
    """The scenario's controller-plant loops (:func:`~dipole_fmu.loops.find_loops`)."""
    references: dict
    """Controller name -> :class:`~dipole_fmu.loops.LoopReference` (with ``reference=True``)."""


def compare_with_references(loops, t, data):
    """The continuous-time reference of every loop whose states were recorded, and the summary's
    ``reference`` entry (largest deviation of each recorded state and input)."""
    references, entry = {}, {}
    for loop in loops:
        if len(t) > 1 and all(s in data for s in loop.states):
            references[loop.controller] = ref = loop_reference(loop, t)
            entry[loop.controller] = {"max_deviation": deviation(loop, ref, data)}
    return references, entry


def run_scenario(scenario, out_dir, progress=None, reference=False):
    """Co-simulate ``scenario`` and write ``results.csv`` and ``summary.json`` into ``out_dir``.

    Parameters
    ----------
    scenario : Scenario
    out_dir : path-like
    progress : bool or None
        Progress bar (default: on a terminal, for long runs).
    reference : bool
        Also integrate the continuous-time reference of each loop (solve_ivp) and add the largest
        deviation from it to the summary (``"reference"``).

    Returns
    -------
    RunResult
        A failed run still writes both files (with what was computed) before
        :class:`MasterError` propagates.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    columns = [f"{c}.{v}" for c, v in scenario.record]
    writer = ResultWriter(out_dir / "results.csv", columns)
    stop = scenario.stop
    stop_fn = None
    if stop is not None:
        idx = [columns.index(s) for s in stop.state]
        stop_fn = lambda t, values: stop.reached([values[i] for i in idx])  # noqa: E731
    master = MASTERS[scenario.master](scenario.components, scenario.connections, scenario.step,
                                      scenario.stop_time, scenario.start_time, scenario.record, stop_fn,
                                      progress)
    start = time.perf_counter()
    error = None
    try:
        with stop_on_signals(master):
            status = master.run(writer)
        message = master.message
    except MasterError as exc:
        status, message, error = RunStatus.FAILED, str(exc), exc
    finally:
        writer.close()
    t, data = writer.arrays()
    summary = summarize(scenario, t, data, status, message, time.perf_counter() - start)
    if master.stop_requested is not None:
        summary["interrupted_by"] = master.stop_requested
    loops, references = find_loops(scenario), {}
    if reference and error is None:
        try:
            references, summary["reference"] = compare_with_references(loops, t, data)
        except Exception as exc:  # the run and its results stand; say why there is no reference
            summary["reference"] = {"error": f"{type(exc).__name__}: {' '.join(str(exc).split())}"}
    write_json(out_dir / "summary.json", summary)
    if error is not None:
        raise error
    return RunResult(summary, t, data, loops, references)
