"""Figures of a run (matplotlib, PNG), one panel per loop or state, every loop of the scenario in each.

* ``path.png``: the path of every plant; for the unicycle in the plane with the dipole flow
  lines of its goal (Fig. 1/3), for Brockett's integrator in its 3-D state space (Fig. 6);
* ``states.png``: the plant states over time (Fig. 4/7);
* ``u2_branch.png``: the input u2 and the active branch of every controller (Fig. 5).

With a reference (:class:`~dipole_fmu.analysis.loops.LoopReference`) the continuous-time closed loop is
drawn dashed in every panel, u2 included.  Axes are labelled with the FMUs' variable names,
descriptions and units.
"""
from __future__ import annotations

import warnings
from contextlib import contextmanager
from pathlib import Path

import numpy as np

_UNIT_TEXT = {"m2": "m²", "1/(m.s)": "1/(m·s)"}
_SYMBOL = {"theta": "θ"}


#: The longest text put in a title or label (a 200 kB description made a 2-million-pixel PNG).
MAX_LABEL = 100


def short(text, limit=MAX_LABEL):
    """``text`` on one line without control characters (no font has a glyph for them), cut to
    ``limit`` characters (with an ellipsis)."""
    text = "".join(c if c.isprintable() else " " for c in str(text))
    text = " ".join(text.split())
    return text if len(text) <= limit else text[:limit - 1] + "…"


@contextmanager
def quiet_numbers():
    """numpy's and matplotlib's warnings about what the figures show (overflow in a transform of
    a state near 1e308, a value a log axis cannot show) stay out of the command's output: the
    figures show the values as they are, and the summary says what they are."""
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        yield


def pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def axis_label(scenario, column):
    """``name (unit)`` of a recorded column, from its FMU's modelDescription (``x (m)``)."""
    component, name = column.split(".", 1)
    var = next(v for v in scenario.descriptions[component].modelVariables if v.name == name)
    symbol = _SYMBOL.get(name, name)
    return short(f"{symbol} ({_UNIT_TEXT.get(var.unit, var.unit)})" if var.unit else symbol)


def variable_description(scenario, column):
    """The FMU's description of a recorded column's variable."""
    component, name = column.split(".", 1)
    return short(next(v.description or name for v in scenario.descriptions[component].modelVariables if v.name == name))


def _cosim_label(scenario, who=""):
    return short(f"{who}co-simulation ({scenario.master}, h = {scenario.step:g} s)")


def _against_reference(ax, scenario, t, values, reference, j, who):
    """A co-simulated signal (colour pair j) and, if given, its reference dashed."""
    ax.plot(t, values, f"C{2 * j}", label=_cosim_label(scenario, who))
    if reference is not None:
        ax.plot(t, reference, f"C{2 * j + 1}--", lw=1, label=short(f"{who}continuous reference"))


def flow_lines(ax, goal, span, extent=None):
    """The dipole flow lines of a goal pose, grey, over ``goal +- span`` (or ``extent`` = x0, x1, y0, y1)."""
    from ..core.fields import point_dipole_field
    from ..core.unicycle import to_goal_frame
    x0, x1, y0, y1 = extent or (goal[0] - span, goal[0] + span, goal[1] - span, goal[1] + span)
    xs, ys = np.linspace(x0, x1, 60), np.linspace(y0, y1, 60)
    if not (np.all(np.isfinite(xs)) and np.all(np.isfinite(ys))) or not (_even(xs) and _even(ys)):
        return  # no flow lines where the plane is beyond what doubles space evenly (a path out at 1e308)
    gx, gy = np.meshgrid(xs, ys)
    c, s = np.cos(goal[2]), np.sin(goal[2])
    u, v = np.empty_like(gx), np.empty_like(gy)
    for idx in np.ndindex(gx.shape):
        fx, fy = point_dipole_field(*to_goal_frame(gx[idx], gy[idx], 0.0, *goal)[:2])
        u[idx], v[idx] = c * fx - s * fy, s * fx + c * fy
    ax.streamplot(gx, gy, u, v, color="0.8", density=1.2, linewidth=0.7)


def _even(values):
    """Evenly spaced as matplotlib's streamplot asks (to its tolerance)."""
    steps = np.diff(values)
    return bool(np.all(steps > 0) and np.allclose(steps, steps[0]))


def path_figure(scenario, loops, t, data, references):
    """One panel per loop: the path (in the plane with flow lines, or in 3-D state space)."""
    plt = pyplot()
    n = len(loops)
    fig = plt.figure(figsize=(6 * min(n, 2), 5 * ((n + 1) // 2)))
    for i, loop in enumerate(loops):
        ref = references.get(loop.controller)
        states = [data[s] for s in loop.states]
        label = _cosim_label(scenario)
        if loop.plant_model.path_plot == "plane":
            ax = fig.add_subplot((n + 1) // 2, min(n, 2), i + 1)
            x, y = states[0], states[1]
            goal = loop.goal
            span = max(np.max(np.abs(x - goal[0])), np.max(np.abs(y - goal[1])), 0.5) * 1.2
            if loop.controller_model.flow_lines:
                flow_lines(ax, goal, span)
            ax.plot(x, y, "C0", lw=2, label=label)
            if ref is not None:
                ax.plot(ref.states[:, 0], ref.states[:, 1], "C3--", lw=1, label="continuous reference")
            ax.plot([x[0]], [y[0]], "ko", label="start")
            ax.plot([goal[0]], [goal[1]], "r*", ms=12, label="goal")
            ax.set(xlabel=axis_label(scenario, loop.states[0]), ylabel=axis_label(scenario, loop.states[1]),
                   aspect="equal")
            ax.set_title(short(f"{loop.plant}: path in the dipole field of its goal" if loop.controller_model.flow_lines
                               else f"{loop.plant}: path in the plane"))
        else:
            ax = fig.add_subplot((n + 1) // 2, min(n, 2), i + 1, projection="3d")
            ax.plot(*states, "C0", lw=2, label=label)
            if ref is not None:
                ax.plot(*ref.states.T, "C3--", lw=1, label="continuous reference")
            ax.plot(*[[s[0]] for s in states], "ko", label="start")
            ax.plot(*[[g] for g in loop.goal], "r*", ms=12, label="goal")
            ax.set(xlabel=axis_label(scenario, loop.states[0]), ylabel=axis_label(scenario, loop.states[1]),
                   zlabel=axis_label(scenario, loop.states[2]))
            ax.set_title(short(f"{loop.plant}: path in state space"))
        ax.legend(loc="best", fontsize="small")
    fig.suptitle(short(scenario.description or scenario.name))
    return fig


def _grid(loops, rows, height, kind):
    """A figure with ``rows`` panels for each kind of loop (a column each), and the loops by kind
    (``kind(loop)``: loops of one kind share their panels)."""
    kinds = {}
    for loop in loops:
        kinds.setdefault(kind(loop), []).append(loop)
    groups = list(kinds.values())
    fig, axes = pyplot().subplots(rows, len(groups), figsize=(7 * len(groups), height), squeeze=False)
    return fig, axes, groups


def states_figure(scenario, loops, t, data, references):
    """Rows: the plant states; columns: one per kind of plant state; every loop in each panel."""
    fig, axes, groups = _grid(loops, max((len(loop.states) for loop in loops), default=3), 9,
                              lambda loop: loop.plant_model.states)
    for col, group in enumerate(groups):
        several = len(group) > 1
        for row in range(len(group[0].states), axes.shape[0]):
            axes[row, col].set_axis_off()
        for row in range(len(group[0].states)):
            ax = axes[row, col]
            for j, loop in enumerate(group):
                ref = references.get(loop.controller)
                _against_reference(ax, scenario, t, data[loop.states[row]], None if ref is None else ref.states[:, row],
                                   j, f"{loop.plant}: " if several else "")
            ax.set(xlabel="t (s)", ylabel=axis_label(scenario, group[0].states[row]),
                   title=variable_description(scenario, group[0].states[row]))
            ax.grid(alpha=0.3)
            ax.legend(loc="best", fontsize="small")
    fig.suptitle(short(scenario.description or scenario.name))
    fig.tight_layout()
    return fig


def inputs_figure(scenario, loops, t, data, references):
    """Per controller model: u2 of every controller (and its reference), then the active branch."""
    fig, axes, groups = _grid(loops, 2, 6.5, lambda loop: loop.controller_model)
    for col, group in enumerate(groups):
        several = len(group) > 1
        ax_u, ax_b = axes[0, col], axes[1, col]
        for j, loop in enumerate(group):
            who = f"{loop.controller}: " if several else ""
            if loop.column("u2") in data:
                ref = references.get(loop.controller)
                _against_reference(ax_u, scenario, t, data[loop.column("u2")], None if ref is None else ref.inputs[:, 1],
                                   j, who)
            if loop.column("branch") in data:
                ax_b.step(t, data[loop.column("branch")], f"C{2 * j}", where="post", label=short(f"{who}branch"))
        names = group[0].controller_model.branch_names()
        ax_b.set_yticks(sorted(names), [f"{k}: {v}" for k, v in sorted(names.items())])
        ax_b.set_ylim(min(names) - 0.3, max(names) + 0.3)
        ax_u.set(xlabel="t (s)", ylabel=axis_label(scenario, group[0].column("u2")),
                 title=variable_description(scenario, group[0].column("u2")))
        ax_b.set(xlabel="t (s)", ylabel="branch", title="Active branch of the switching law")
        for ax in (ax_u, ax_b):
            ax.grid(alpha=0.3)
            if ax.get_legend_handles_labels()[0]:
                ax.legend(loc="best", fontsize="small")
    fig.suptitle(short(scenario.description or scenario.name))
    fig.tight_layout()
    return fig


FIGURES = {"path.png": path_figure, "states.png": states_figure, "u2_branch.png": inputs_figure}


def make_figures(scenario, loops, t, data, references=None):
    """The figures of a run, by file name, for the loops whose states were recorded.

    Returns
    -------
    dict
        File name -> matplotlib Figure (empty when no loop's states were recorded).
    """
    loops = [loop for loop in loops if all(s in data for s in loop.states)]
    if not loops or len(t) < 2:
        return {}
    return {name: make(scenario, loops, t, data, references or {}) for name, make in FIGURES.items()}


def plot_run(out_dir, scenario, loops, t, data, references=None):
    """Write the figures of :func:`make_figures` as PNG files; returns their paths."""
    plt = pyplot()
    paths = []
    with quiet_numbers():
        for name, fig in make_figures(scenario, loops, t, data, references).items():
            paths.append(Path(out_dir) / name)
            fig.savefig(paths[-1], dpi=110, bbox_inches="tight")
            plt.close(fig)
    return paths


def plot_comparison_variable(path, name, time, values, ref_time, ref_values, verdict, first_time=None):
    """The figure of ``dipole-fmu compare``: one variable of a result over its reference (top) and
    their difference at the reference's times (bottom), the first time it leaves the band marked;
    written to ``path``."""
    plt = pyplot()
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 6), sharex=True, constrained_layout=True)
    top.plot(ref_time, ref_values, color="0.6", lw=3, label="reference")
    top.plot(time, values, color="C0", lw=1, label="result")
    top.set_ylabel(name)
    top.legend(loc="best")
    common = (ref_time >= time[0]) & (ref_time <= time[-1])
    difference = np.interp(ref_time[common], time, values) - ref_values[common]
    bottom.plot(ref_time[common], difference, color="C3", lw=1)
    bottom.set_ylabel("result - reference")
    bottom.set_xlabel("time (s)")
    for ax in (top, bottom):
        if first_time is not None:
            ax.axvline(first_time, color="C3", ls=":", lw=1)
        ax.grid(True, alpha=0.3)
    fig.suptitle(short(verdict, 110), fontsize=9)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return Path(path)
