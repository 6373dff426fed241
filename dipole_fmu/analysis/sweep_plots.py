"""Figures of a sweep: the convergence map over the initial positions.

``convergence_map.png``: for a sweep over the initial position of a plant drawn in the plane (the
first two of its initial-state parameters: ``x0`` and ``y0``), one panel per value of the other axes
(the initial heading, typically): each point at its initial position, coloured by its time to goal, a
red cross where it did not converge; behind, the dipole flow lines of the goal where the controller
follows them.
A sample (``--samples``) has no repeated headings: its points share one panel.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .loops import find_loops
from .plots import axis_label, flow_lines, legend_below, pyplot, suptitle, title, unit_text

#: panels of a map at most (more values of the other axes: one panel with every point)
MAX_PANELS = 16


def plot_sweep(out_dir, scenario, axes, table, dpi=100, name="convergence_map.png"):
    """Write the convergence map of a sweep (a pyarrow Table of its rows); returns the path, or None
    when the sweep does not vary a plant's initial position."""
    names = [a.name for a in axes]
    # the loop whose plant's initial position (the first two of its initial-state parameters, for a
    # plant drawn in the plane) is swept
    loop = next((lp for lp in find_loops(scenario) if lp.plant_model.path_plot == "plane"
                 and all(f"{lp.plant}.{p}" in names for p in lp.plant_model.initial_parameters[:2])), None)
    if loop is None or table is None or table.num_rows == 0:
        return None
    x_name, y_name = (f"{loop.plant}.{p}" for p in loop.plant_model.initial_parameters[:2])
    rows = table.to_pydict()
    x, y = np.array(rows[x_name]), np.array(rows[y_name])
    converged = np.array([bool(c) for c in rows["converged"]])
    ttg = np.array([math.nan if v is None else v for v in rows["time_to_goal"]], dtype=float)
    others = [n for n in names if n not in (x_name, y_name)]
    keys = list(zip(*(rows[n] for n in others))) if others else [()] * len(x)
    groups = sorted(set(keys))
    if len(groups) > MAX_PANELS:
        groups, keys = [()], [()] * len(x)
    goal = loop.goal
    field = loop.controller_model.flow_lines
    plt = pyplot()
    n = len(groups)
    cols = min(4, n)
    rows_n = math.ceil(n / cols)
    fig, axs = plt.subplots(rows_n, cols, figsize=(4.2 * cols + 1.2, 4.0 * rows_n + 1.2), squeeze=False,
                            sharex=True, sharey=True, layout="constrained")
    finite = ttg[np.isfinite(ttg)]
    vmin, vmax = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    pad = 0.05 * max(x.max() - x.min(), y.max() - y.min(), 1e-9)
    extent = (x.min() - pad, x.max() + pad, y.min() - pad, y.max() + pad)
    scatter = None
    size = float(np.clip(6000.0 / max(len(x) / n, 1), 2.0, 14.0))  # the flow lines still show on a dense grid
    for i, (ax, group) in enumerate(zip(axs.flat, groups)):
        mine = np.array([k == group for k in keys])
        if field:
            flow_lines(ax, goal, 0.0, extent)
        ok, bad = mine & converged, mine & ~converged
        scatter = ax.scatter(x[ok], y[ok], c=ttg[ok], cmap="viridis", vmin=vmin, vmax=vmax, s=size, zorder=3)
        ax.scatter(x[bad], y[bad], marker="x", color="tab:red", s=size * 1.2, linewidths=1, zorder=4,
                   label="not converged")
        ax.plot(goal[0], goal[1], marker="*", color="k", ms=10, zorder=5, ls="none", label="goal")
        values = ", ".join(_value_label(scenario, name, v) for name, v in zip(others, group)) or "every point"
        ax.set_title(title(f"{values}: {int(ok.sum())}/{int(mine.sum())} converged", 40), fontsize=9)
        ax.set_xlim(extent[:2]), ax.set_ylim(extent[2:])
        ax.set_aspect("equal")
        if i + cols >= n:  # the bottom panel of its column: the x label
            ax.set_xlabel(axis_label(scenario, x_name))
        if i % cols == 0:
            ax.set_ylabel(axis_label(scenario, y_name))
    for ax in list(axs.flat)[n:]:
        ax.set_visible(False)
    if scatter is not None:
        fig.colorbar(scatter, ax=axs, shrink=0.8, label="time to goal (s)")
    legend_below(fig, list(axs.flat)[:n])
    suptitle(fig, f"{scenario.name}: convergence from {len(x)} initial poses ({scenario.backend} FMUs, "
                  f"h = {scenario.step:g} s, stop at {scenario.stop_time:g} s)")
    path = Path(out_dir) / name
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def _value_label(scenario, column, value):
    """``theta0 = 1.57 rad``: a swept value with its unit (from the FMU's modelDescription)."""
    unit = unit_text(scenario, column)
    return f"{column.split('.', 1)[1]} = {value:.3g}" + (f" {unit}" if unit else "")
