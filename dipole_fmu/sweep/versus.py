"""``sweep --versus polar``: the dipole law against the classical polar-coordinates law
(:mod:`dipole_fmu.core.polar`) over the same points, on the same backend, judged by the same rule.

How the comparison is made fair:

* the same points, plant, step, stop time and backend for every law;
* the classical law's gains are Aicardi et al.'s (``PolarGains`` defaults) and its forward speed is
  saturated at the dipole law's bound, ``|u1| <= 1``;
* the same acceptance rule, the **exact goal heading** (the stop condition's position and heading
  tolerances, the opposite heading not accepted), with the dipole law in its exact-heading mode
  (``heading_mode = 1``); the paper's own rule (the dipole law in its paper mode, the goal heading
  or its opposite accepted) is reported beside it, separately.

The scenario must be a TOML file with one ``DipoleUnicycleController`` and a pose goal; the swept
values and ``--set`` may not be that controller's (they would mean different things to the two laws).
"""
from __future__ import annotations

import copy
import math
import tomllib
from pathlib import Path

import numpy as np

from ..runner import NOT_CONVERGED
from ..sim.master import RunStatus
from ..scenario.loader import scenario_from_dict
from .points import SweepError

#: the law of the scenario's controller, which the others are compared with
COMPARED = "DipoleUnicycleController"
#: the rules compared: name -> (folder, controller model (None: the scenario's, its parameters kept),
#: the parameters set, opposite heading accepted); a rule of another model keeps only the scenario
#: controller's goal (that model's goal parameters)
RULES = {
    "dipole, exact heading": ("dipole_exact", None, {"heading_mode": 1}, False),
    "polar (Aicardi et al.), exact heading": ("polar_exact", "PolarUnicycleController", {}, False),
    "dipole, paper's heading rule": ("dipole_paper", None, {"heading_mode": 0}, True),
}
_KEPT_OUTPUTS = ("u1", "u2", "branch")


def versus_scenarios(path, fmus, backend, step=None, stop_time=None, sets=(), grid=()):
    """The scenario of each rule (:data:`RULES`), from the TOML file at ``path``."""
    path = Path(path)
    if path.suffix != ".toml":
        raise SweepError(f"--versus: {path}: needs a TOML scenario (an SSP is not rewritten)")
    raw = tomllib.loads(path.read_text())
    controllers = [n for n, c in raw.get("components", {}).items() if c.get("fmu") == COMPARED]
    if len(controllers) != 1:
        raise SweepError(f"--versus: {path}: needs exactly one {COMPARED}, found {len(controllers)}")
    ctrl = controllers[0]
    stop = raw.get("stop", {})
    if "heading_tolerance" not in stop:
        raise SweepError(f"--versus: {path}: [stop] needs a pose goal (position_tolerance and heading_tolerance)")
    for name in list(grid) + [s.partition("=")[0] for s in sets]:
        if name.startswith(f"{ctrl}."):
            raise SweepError(f"--versus: {name}: the controller's own values are not compared (they mean other "
                             "things to the two laws); sweep or set the plant's")
    out = {}
    for rule, (folder, model, rule_parameters, opposite) in RULES.items():
        r = copy.deepcopy(raw)
        comp = r["components"][ctrl]
        params = dict(comp.get("parameters", {}))
        if model is None:
            params.update(rule_parameters)
        else:
            from ..fmu.models import MODELS
            params = {k: v for k, v in params.items() if k in MODELS[model].goal_parameters}
            comp.clear()
            comp["fmu"] = model
            variables = r.get("output", {}).get("variables")
            if variables is not None:
                r["output"]["variables"] = [v for v in variables if not v.startswith(f"{ctrl}.")
                                            or v.split(".", 1)[1] in _KEPT_OUTPUTS]
        comp["parameters"] = params
        r["stop"]["accept_opposite_heading"] = opposite
        r["name"] = f"{r.get('name', path.stem)}_{folder}"
        scenario = scenario_from_dict(r, path, fmus, check_parameters=False, backend=backend)
        out[rule] = (folder, scenario.with_overrides(None, step, stop_time, sets))
    return out


#: a point that has not converged by the stop time runs again with this many times the stop time
#: (``--extend``): it is then "slower than the stop time" if it converges, "does not converge" if not
EXTENDED = 10.0


def extended_scenario(scenario, extend):
    """``scenario`` with ``extend`` times its stop time (``--extend``); refused in one line naming the
    option where that makes no time grid (before any point runs)."""
    from ..sim.time_grid import time_grid_problems
    stop_time = scenario.stop_time * extend
    problems = time_grid_problems(scenario.step, scenario.start_time, stop_time)
    if problems:
        raise SweepError(f"--extend {extend:g}: the longer run to {stop_time:g} s: {problems[0]}")
    return scenario.with_overrides(None, None, stop_time, ())


def _median(values):
    return float(np.median(values)) if len(values) else None


def not_converged(table):
    """The ids of a sweep table's points that ran to the stop time without reaching the goal (status
    ``not converged``): those the extended pass runs again."""
    d = table.to_pydict()
    return [pid for pid, status, ok in zip(d["id"], d["status"], d["converged"]) if status == NOT_CONVERGED and not ok]


def compare(tables, extended=None):
    """One row a rule: ``{rule: {metric: value}}`` from each rule's table of points.

    ``extended``: ``{rule: table or None}`` of the points that had not converged, run again with
    :data:`EXTENDED` times the stop time (None: every point converged): a point that converges there
    is **slower than the stop time**, one that still does not **does not converge**, and so does a
    point that stalled (its commands 0 and its state unchanged: more time changes nothing)."""
    rows = {}
    for rule, table in tables.items():
        d = table.to_pydict()
        ok = [i for i, c in enumerate(d["converged"]) if c]
        ttg = [d["time_to_goal"][i] for i in ok]
        finite = lambda col: [v for v in d[col] if v is not None and math.isfinite(v)]  # noqa: E731
        n = len(d["id"])
        rows[rule] = {"points": n, "fraction_converged": len(ok) / n if n else None}
        if extended is not None:
            table = extended.get(rule)
            e = table.to_pydict() if table is not None else {"time_to_goal": [], "converged": [], "status": []}
            later = [t for t, c in zip(e["time_to_goal"], e["converged"]) if c]
            never = (sum(1 for status, c in zip(e["status"], e["converged"]) if status == NOT_CONVERGED and not c)
                     + sum(1 for status in d["status"] if status == RunStatus.STALLED))
            rows[rule].update(fraction_slower_than_stop=len(later) / n if n else None,
                              fraction_not_converging=never / n if n else None,
                              worst_time_to_goal_extended_s=max(later) if later else None)
        rows[rule].update({
            "median_time_to_goal_s": _median(ttg), "worst_time_to_goal_s": max(ttg) if ttg else None,
            "median_path_length_m": _median([d["path_length"][i] for i in ok]),
            "median_effort_u2": _median([d["effort_u2"][i] for i in ok]),
            "max_abs_u1": max(finite("max_abs_u1"), default=None), "max_abs_u2": max(finite("max_abs_u2"), default=None),
            "median_peak_u2": _median(finite("max_abs_u2")),
        })
        wheels = finite("peak_wheel_speed") if "peak_wheel_speed" in d else []
        if wheels:
            rows[rule].update(peak_wheel_speed=max(wheels), median_peak_wheel_speed=_median(wheels))
    return rows


def write_comparison(out_dir, rows):
    """``versus.csv`` and ``versus.md`` (one row a rule)."""
    import csv
    names = list(dict.fromkeys(name for row in rows.values() for name in row))  # (a rule may lack some)
    with open(Path(out_dir) / "versus.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["rule"] + names)
        for rule, row in rows.items():
            w.writerow([rule] + [row.get(n) for n in names])
    fmt = lambda v: "" if v is None else (f"{v:.3g}" if isinstance(v, float) else str(v))  # noqa: E731
    lines = ["| rule | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
    lines += [f"| {rule} | " + " | ".join(fmt(row.get(n)) for n in names) + " |" for rule, row in rows.items()]
    (Path(out_dir) / "versus.md").write_text("\n".join(lines) + "\n")


def plot_comparison(out_dir, tables, heading_axis=None, title_text=None):
    """``versus.png``: the fraction converged by initial heading, and the distribution of the time
    to goal, one line a rule (one legend, below), under ``title_text`` (default: the rules compared)."""
    from ..analysis.plots import legend_below, pyplot, suptitle
    plt = pyplot()
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.6), layout="constrained")
    for rule, table in tables.items():
        d = table.to_pydict()
        conv = np.array([bool(c) for c in d["converged"]])
        if heading_axis in d:
            heads = np.array(d[heading_axis])
            values = np.unique(heads)
            a.plot(values, [conv[heads == v].mean() for v in values], marker="o", label=rule)
        ttg = np.sort([t for t, c in zip(d["time_to_goal"], conv) if c])
        b.plot(ttg, np.arange(1, len(ttg) + 1) / max(len(conv), 1), label=rule)
    heading = heading_axis.split(".", 1)[1] if heading_axis else None
    a.set_xlabel(f"initial heading {heading} (rad)" if heading else "(no heading axis)")
    a.set_ylabel("fraction converged (-)"), a.set_ylim(0, 1.02)
    a.set_title("Converged, by initial heading", fontsize="medium")
    b.set_xlabel("time to goal (s)"), b.set_ylabel("fraction of all points converged by then (-)"), b.set_ylim(0, 1.02)
    b.set_title("Time to goal (cumulative)", fontsize="medium")
    a.grid(True, alpha=0.3), b.grid(True, alpha=0.3)
    legend_below(fig, [b], ncols=len(tables))
    suptitle(fig, title_text or f"{' vs '.join(tables)}: the same initial states under each rule")
    path = Path(out_dir) / "versus.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
