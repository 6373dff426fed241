"""The main job: co-simulate a scenario, write results, summary and figures."""
from __future__ import annotations

import signal
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from .cosim.master import MASTERS, MasterError, RunStatus
from .cosim.results import ResultWriter, write_json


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


def scenario_reference(scenario, t):
    """The solve_ivp reference at ``t`` for a controller/plant scenario of ours, else None.

    Returns
    -------
    (ndarray or None, list of str)
        Reference states and the plant state columns they correspond to.
    """
    from .laws.brockett import BROCKETT_GAIN_NAMES, BrockettGains
    from .laws.unicycle import UNICYCLE_GAIN_NAMES, UnicycleGains
    from .fmi.models import MODELS
    from .reference import closed_loop_reference
    names = {c.name: scenario.descriptions[c.name].modelName for c in scenario.components}
    linked = {(c.src, c.dst) for c in scenario.connections}
    for ctrl, model in names.items():
        for plant, pmodel in names.items():
            if (plant, ctrl) not in linked:
                continue
            if (model, pmodel) == ("DipoleUnicycleController", "UnicyclePlant"):
                system, gains_cls, gain_names = "unicycle", UnicycleGains, UNICYCLE_GAIN_NAMES
            elif (model, pmodel) == ("DipoleBrockettController", "BrockettPlant"):
                system, gains_cls, gain_names = "brockett", BrockettGains, BROCKETT_GAIN_NAMES
            else:
                continue
            pm = MODELS[pmodel]
            cv, pv = scenario.component(ctrl).start_values, scenario.component(plant).start_values
            defaults = {v.name: v.start for v in MODELS[model].interface if v.start is not None}
            gains = gains_cls(**{n: cv.get(n, defaults[n]) for n in gain_names})
            pdef = {v.name: v.start for v in pm.interface if v.start is not None}
            x0 = [pv.get(n, pdef[n]) for n in pm.initial_parameters]
            return closed_loop_reference(system, x0, gains, t), [f"{plant}.{s}" for s in pm.state_outputs]
    return None, []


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


def run_scenario(scenario, out_dir, progress=None):
    """Co-simulate ``scenario`` and write ``results.csv`` and ``summary.json`` into ``out_dir``.

    Returns
    -------
    (dict, numpy.ndarray, dict)
        The summary, the time array and the recorded columns. A failed run still writes
        both files (with what was computed) before :class:`MasterError` propagates.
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
    write_json(out_dir / "summary.json", summary)
    if error is not None:
        raise error
    return summary, t, data
