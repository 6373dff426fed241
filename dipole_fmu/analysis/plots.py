"""Figures of a run (matplotlib, PNG), one panel per loop or state, every loop of the scenario in each.

* ``path.png``: the path of every plant; for the unicycle in the plane with the dipole flow
  lines of its goal (Fig. 1/3) and arrows for the start, final and goal poses, for Brockett's
  integrator in its 3-D state space (Fig. 6);
* ``states.png``: the plant states over time with their goal values (Fig. 4/7); with a reference,
  beside each state its deviation from the continuous closed loop;
* ``inputs.png``: the inputs u1 and u2 and the active branch of every controller (Fig. 5).

With a reference (:class:`~dipole_fmu.analysis.loops.LoopReference`) the continuous-time closed loop is
drawn dashed in every panel.  Axes are labelled with the FMUs' variable names and units, titles
with their descriptions (wrapped, never cut inside a word); each figure has one legend, below its
panels, so that no legend covers data.
"""
from __future__ import annotations

import textwrap
import warnings
from contextlib import contextmanager
from pathlib import Path

import numpy as np

_UNIT_TEXT = {"m2": "m²", "1/(m.s)": "1/(m·s)"}
_SYMBOL = {"theta": "θ"}


#: The longest text put in a label (a 200 kB description made a 2-million-pixel PNG); titles wrap
#: over at most TITLE_LINES lines of TITLE_WIDTH characters
MAX_LABEL = 100
TITLE_WIDTH, TITLE_LINES = 70, 3


def _printable(text):
    return " ".join("".join(c if c.isprintable() else " " for c in str(text)).split())


def short(text, limit=MAX_LABEL):
    """``text`` on one line without control characters (no font has a glyph for them), at most
    ``limit`` characters: cut at the last word that fits (with an ellipsis)."""
    text = _printable(text)
    if len(text) <= limit:
        return text
    cut = text[:limit - 1].rsplit(" ", 1)[0] if " " in text[:limit - 1] else text[:limit - 1]
    return cut + "…"


def title(text, width=TITLE_WIDTH, lines=TITLE_LINES):
    """``text`` wrapped over at most ``lines`` lines of ``width`` characters (a longer one ends
    with an ellipsis after its last whole word)."""
    return "\n".join(textwrap.wrap(_printable(text), width, max_lines=lines, placeholder=" …")) or " "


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


def _variable(scenario, column):
    component, name = column.split(".", 1)
    return name, next(v for v in scenario.descriptions[component].modelVariables if v.name == name)


def unit_text(scenario, column):
    """The unit of a recorded column's variable as figures write it (``m²``), or None."""
    _, var = _variable(scenario, column)
    return _UNIT_TEXT.get(var.unit, var.unit) if var.unit else None


def axis_label(scenario, column, prefix=""):
    """``name (unit)`` of a recorded column, from its FMU's modelDescription (``x (m)``; ``(-)``
    for a variable without a unit), after ``prefix`` (``Δx (m)``)."""
    name = column.split(".", 1)[1]
    return short(f"{prefix}{_SYMBOL.get(name, name)} ({unit_text(scenario, column) or '-'})")


def variable_description(scenario, column):
    """The FMU's description of a recorded column's variable."""
    name, var = _variable(scenario, column)
    return short(var.description or name)


def _cosim_label(scenario, who=""):
    return short(f"{who}co-simulation ({scenario.master}, h = {scenario.step:g} s)")


def _figure(plt, width, height):
    """A figure laid out by matplotlib's constrained layout (the suptitle and the legend below the
    panels get their room)."""
    return plt.figure(figsize=(width, height), layout="constrained")


def suptitle(fig, text):
    """``text`` over the figure, wrapped to its width (about 10 characters an inch)."""
    fig.suptitle(title(text, max(40, int(fig.get_figwidth() * 10))))


def _suptitle(fig, scenario):
    suptitle(fig, scenario.description or scenario.name)


def legend_below(fig, axes, ncols=3):
    """One legend for the figure, below its panels (a constrained layout makes room for it): every
    distinct label of ``axes`` once, so that no legend covers data."""
    handles = {}
    for ax in axes:
        for handle, label in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(label, handle)
    if handles:
        fig.legend(list(handles.values()), list(handles), loc="outside lower center",
                   ncols=min(len(handles), ncols), fontsize="small", frameon=False)


def _against_reference(ax, scenario, t, values, reference, j, who):
    """A co-simulated signal (colour pair j) and, if given, its reference dashed."""
    ax.plot(t, values, f"C{2 * j}", lw=1.5, label=_cosim_label(scenario, who))
    if reference is not None:
        ax.plot(t, reference, f"C{2 * j + 1}--", lw=1, label=short(f"{who}continuous reference"))


def flow_lines(ax, goal, span, extent=None):
    """The dipole flow lines of a goal pose, grey, over ``goal +- span`` (or ``extent`` = x0, x1,
    y0, y1), as the axes' background; the axes' limits are set to it.

    The streamlines (matplotlib's ``streamplot``, about 0.3 s) are drawn once for a goal and an
    extent into an image kept in the cache (``$DIPOLE_FMU_CACHE/flow-<key>.png``, beside the
    compiled loop), which later figures show as it is."""
    x0, x1, y0, y1 = extent or (goal[0] - span, goal[0] + span, goal[1] - span, goal[1] + span)
    xs, ys = np.linspace(x0, x1, FLOW_GRID), np.linspace(y0, y1, FLOW_GRID)
    if not (np.all(np.isfinite(xs)) and np.all(np.isfinite(ys))) or not (_even(xs) and _even(ys)):
        return  # no flow lines where the plane is beyond what doubles space evenly (a path out at 1e308)
    image = _flow_image(tuple(float(g) for g in goal), xs, ys)
    ax.imshow(image, extent=(x0, x1, y0, y1), origin="upper", zorder=0, interpolation="antialiased")
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)


#: the field's grid (points a side), the flow-line image's pixels (square) and how it is drawn (a
#: change makes new images)
FLOW_GRID, FLOW_PIXELS, FLOW_STYLE = 40, 500, "v2 density 1.0 grey 0.72 lw 0.8 arrows 1.1"


def _flow_image(goal, xs, ys):
    """The flow lines over the grid ``xs`` x ``ys`` as an RGBA array: from the cache, or drawn and
    kept there."""
    import hashlib

    import matplotlib.image
    from ..sim.compiled import cache_dir
    extent = (float(xs[0]), float(xs[-1]), float(ys[0]), float(ys[-1]))
    key = hashlib.sha256(repr((goal, extent, FLOW_GRID, FLOW_PIXELS, FLOW_STYLE)).encode()).hexdigest()[:16]
    path = cache_dir() / f"flow-{key}.png"
    try:
        return matplotlib.image.imread(path)
    except (OSError, ValueError, SyntaxError):
        pass
    image = _draw_flow(goal, xs, ys)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        from ..files import replaced_atomically
        with replaced_atomically(path) as f:
            matplotlib.image.imsave(f, image, format="png")
    except OSError:  # no cache to write: drawn again next time
        pass
    return image


def _draw_flow(goal, xs, ys):
    """Draw the streamlines of the goal's dipole field over the grid ``xs`` x ``ys`` into an RGBA array."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from ..core.fields import point_dipole_field
    from ..core.unicycle import to_goal_frame
    gx, gy = np.meshgrid(xs, ys)
    c, s = np.cos(goal[2]), np.sin(goal[2])
    u, v = np.empty_like(gx), np.empty_like(gy)
    for idx in np.ndindex(gx.shape):
        fx, fy = point_dipole_field(*to_goal_frame(gx[idx], gy[idx], 0.0, *goal)[:2])
        u[idx], v[idx] = c * fx - s * fy, s * fx + c * fy
    fig = Figure(figsize=(FLOW_PIXELS / 100, FLOW_PIXELS / 100), dpi=100)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.set_axis_off()
    ax.streamplot(gx, gy, u, v, color="0.72", density=1.0, linewidth=0.8, arrowsize=1.1)
    ax.set_xlim(xs[0], xs[-1])
    ax.set_ylim(ys[0], ys[-1])
    canvas.draw()
    return np.asarray(canvas.buffer_rgba()).copy()


def _even(values):
    """Evenly spaced as matplotlib's streamplot asks (to its tolerance)."""
    steps = np.diff(values)
    return bool(np.all(steps > 0) and np.allclose(steps, steps[0]))


def _pose_arrows(ax, poses, span):
    """Arrows for poses (x, y, heading, colour, label): where the robot is and where it points."""
    for x, y, heading, colour, label in poses:
        if all(np.isfinite([x, y, heading])):
            ax.quiver([x], [y], [np.cos(heading)], [np.sin(heading)], color=colour, angles="xy", scale_units="xy",
                      scale=1 / (0.12 * span), width=0.006, zorder=4, label=label)


def path_figure(scenario, loops, t, data, references):
    """One panel per loop: the path (in the plane with flow lines and pose arrows, or in 3-D state space)."""
    plt = pyplot()
    n = len(loops)
    cols, rows = min(n, 2), (n + 1) // 2
    fig = _figure(plt, 6 * cols, 5.4 * rows)
    panels = []
    for i, loop in enumerate(loops):
        ref = references.get(loop.controller)
        states = [data[s] for s in loop.states]
        label = _cosim_label(scenario)
        if loop.plant_model.path_plot == "plane":
            ax = fig.add_subplot(rows, cols, i + 1)
            x, y = states[0], states[1]
            goal = loop.goal
            span = max(np.nanmax(np.abs(x - goal[0])), np.nanmax(np.abs(y - goal[1])), 0.5) * 1.25
            if loop.controller_model.flow_lines:
                flow_lines(ax, goal, span)
            ax.plot(x, y, "C0", lw=2, label=label, zorder=2)
            if ref is not None:
                ax.plot(ref.states[:, 0], ref.states[:, 1], "C1--", lw=1, label="continuous reference", zorder=3)
            if len(states) > 2:  # a heading: the start, final and goal poses as arrows
                _pose_arrows(ax, [(x[0], y[0], states[2][0], "k", "start pose"),
                                  (x[-1], y[-1], states[2][-1], "C0", "final pose"),
                                  (goal[0], goal[1], goal[2], "C3", "goal pose")], span)
            ax.plot([x[0]], [y[0]], "ko", ms=5, label="start")
            ax.plot([goal[0]], [goal[1]], "C3*", ms=12, label="goal")
            ax.set(xlabel=axis_label(scenario, loop.states[0]), ylabel=axis_label(scenario, loop.states[1]),
                   aspect="equal")
            ax.set_title(title(f"{loop.plant}: path in the dipole field of its goal" if loop.controller_model.flow_lines
                               else f"{loop.plant}: path in the plane"), fontsize="medium")
        else:
            ax = fig.add_subplot(rows, cols, i + 1, projection="3d")
            ax.plot(*states, "C0", lw=2, label=label)
            if ref is not None:
                ax.plot(*ref.states.T, "C1--", lw=1, label="continuous reference")
            ax.plot(*[[s[0]] for s in states], "ko", label="start")
            ax.plot(*[[g] for g in loop.goal], "C3*", ms=12, label="goal")
            ax.set(xlabel=axis_label(scenario, loop.states[0]), ylabel=axis_label(scenario, loop.states[1]),
                   zlabel=axis_label(scenario, loop.states[2]))
            ax.set_title(title(f"{loop.plant}: path in state space"), fontsize="medium")
        panels.append(ax)
    _suptitle(fig, scenario)
    legend_below(fig, panels)
    return fig


def _kinds(loops, kind):
    """The loops by kind (``kind(loop)``: loops of one kind share their panels)."""
    kinds = {}
    for loop in loops:
        kinds.setdefault(kind(loop), []).append(loop)
    return list(kinds.values())


def _goal_lines(ax, scenario, loop, row, values):
    """The goal value of state ``row`` (dotted), and for a heading whose opposite the scenario's
    goal test accepts, goal +- pi where the values come near."""
    goal = loop.goal[row]
    ax.axhline(goal, color="C3", ls=":", lw=1, label="goal")
    stop = scenario.stop
    if (stop is not None and list(stop.state) == list(loop.states) and stop.heading_tolerance is not None
            and stop.accept_opposite_heading and row == 2):
        low, high = np.nanmin(values), np.nanmax(values)
        for other in (goal - np.pi, goal + np.pi):
            if low - 0.5 <= other <= high + 0.5:
                ax.axhline(other, color="C3", ls="-.", lw=0.8, label="opposite heading (accepted)")


def states_figure(scenario, loops, t, data, references):
    """Rows: the plant states with their goal values; a column per kind of plant state (and beside
    each with a reference, the deviation from it); every loop in each panel."""
    plt = pyplot()
    groups = _kinds(loops, lambda loop: loop.plant_model.states)
    rows = max((len(loop.states) for loop in loops), default=3)
    with_reference = any(loop.controller in references for loop in loops)
    per_group = 2 if with_reference else 1
    fig = _figure(plt, 6.5 * len(groups) * per_group, 2.6 * rows + 1.4)
    grid = fig.add_gridspec(rows, len(groups) * per_group)
    panels = []
    for col, group in enumerate(groups):
        several = len(group) > 1
        first = None
        for row in range(len(group[0].states)):
            ax = fig.add_subplot(grid[row, col * per_group], sharex=first)
            first = first or ax
            column = group[0].states[row]
            for j, loop in enumerate(group):
                ref = references.get(loop.controller)
                _against_reference(ax, scenario, t, data[loop.states[row]], None if ref is None else ref.states[:, row],
                                   j, f"{loop.plant}: " if several else "")
            _goal_lines(ax, scenario, group[0], row, data[column])
            ax.set(ylabel=axis_label(scenario, column), xlabel="t (s)" if row == len(group[0].states) - 1 else "")
            ax.set_title(title(variable_description(scenario, column), 50), fontsize="medium")
            ax.grid(alpha=0.3)
            if row < len(group[0].states) - 1:
                ax.tick_params(labelbottom=False)
            panels.append(ax)
            if with_reference:
                err = fig.add_subplot(grid[row, col * per_group + 1], sharex=first)
                for j, loop in enumerate(group):
                    ref = references.get(loop.controller)
                    if ref is not None:
                        err.plot(t, data[loop.states[row]] - ref.states[:, row], f"C{2 * j + 2}", lw=1,
                                 label=short(f"{loop.plant + ': ' if several else ''}co-simulation - reference"))
                err.set(ylabel=axis_label(scenario, column, "Δ"),
                        xlabel="t (s)" if row == len(group[0].states) - 1 else "")
                err.set_title(title("deviation from the continuous reference", 50), fontsize="medium")
                err.grid(alpha=0.3)
                err.ticklabel_format(axis="y", style="sci", scilimits=(-3, 3))
                if row < len(group[0].states) - 1:
                    err.tick_params(labelbottom=False)
                panels.append(err)
    _suptitle(fig, scenario)
    legend_below(fig, panels)
    return fig


def inputs_figure(scenario, loops, t, data, references):
    """Per controller model: u1 and u2 of every controller (and their references), then the active branch."""
    plt = pyplot()
    groups = _kinds(loops, lambda loop: loop.controller_model)
    fig = _figure(plt, 7 * len(groups), 8)
    grid = fig.add_gridspec(3, len(groups))
    panels = []
    for col, group in enumerate(groups):
        several = len(group) > 1
        ax_u1 = fig.add_subplot(grid[0, col])
        ax_u2, ax_b = fig.add_subplot(grid[1, col], sharex=ax_u1), fig.add_subplot(grid[2, col], sharex=ax_u1)
        for j, loop in enumerate(group):
            who = f"{loop.controller}: " if several else ""
            ref = references.get(loop.controller)
            for i, (ax, name) in enumerate(((ax_u1, "u1"), (ax_u2, "u2"))):
                if loop.column(name) in data:
                    _against_reference(ax, scenario, t, data[loop.column(name)],
                                       None if ref is None else ref.inputs[:, i], j, who)
            if loop.column("branch") in data:
                ax_b.step(t, data[loop.column("branch")], f"C{2 * j}", where="post", label=short(f"{who}branch"))
        names = group[0].controller_model.branch_names()
        ax_b.set_yticks(sorted(names), [f"{k}: {v}" for k, v in sorted(names.items())])
        ax_b.set_ylim(min(names) - 0.3, max(names) + 0.3)
        for ax, name in ((ax_u1, "u1"), (ax_u2, "u2")):
            column = group[0].column(name)
            if column in data:
                ax.set(ylabel=axis_label(scenario, column))
                ax.set_title(title(variable_description(scenario, column), 60), fontsize="medium")
            ax.tick_params(labelbottom=False)
        ax_b.set(xlabel="t (s)", ylabel="branch (-)")
        ax_b.set_title("Active branch of the switching law", fontsize="medium")
        for ax in (ax_u1, ax_u2, ax_b):
            ax.grid(alpha=0.3)
        panels += [ax_u1, ax_u2, ax_b]
    _suptitle(fig, scenario)
    legend_below(fig, panels)
    return fig


FIGURES = {"path.png": path_figure, "states.png": states_figure, "inputs.png": inputs_figure}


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
            fig.savefig(paths[-1], dpi=110, pil_kwargs={"compress_level": 1})  # (level 6: 0.1 s more a figure)
            plt.close(fig)
    return paths


def known_unit(variable):
    """The unit of a variable named ``variable`` (``x``, or ``plant.x``: the component is not
    known from a result file) where every built-in model that has one agrees on it, else None."""
    from ..fmu.models import MODELS
    name = variable.split(".", 1)[-1]
    units = {v.unit for model in MODELS.values() for v in model.interface if v.name == name}
    return _UNIT_TEXT.get(next(iter(units)), next(iter(units))) if len(units) == 1 and None not in units else None


#: the largest magnitude :func:`plot_comparison_variable` draws (matplotlib's axes overflow near the
#: largest double): larger values, and infinities, are drawn there
CLIP = 1e300


def _clipped(values, count):
    """``values`` within +-CLIP (infinities too; nan stays); ``count`` (a list) gets how many were not."""
    values = np.asarray(values, dtype=float)
    beyond = np.abs(values) > CLIP
    count.append(int(beyond.sum()))
    return np.where(beyond, np.copysign(CLIP, values), values)


def plot_comparison_variable(path, name, time, values, ref_time, ref_values, verdict, first_time=None,
                             rtol=None, atol=None):
    """The figure of ``dipole-fmu compare``: one variable of a result over its reference (top) and
    their difference at the reference's times (bottom) within the tolerance band ``atol + rtol
    |reference|`` (shaded, when given), the first time it leaves the band marked, and the
    reference's times the result does not reach said and shaded; written to ``path``. Values beyond
    +-:data:`CLIP` are drawn at it.

    Returns
    -------
    (Path, int)
        The figure's path and how many values were drawn at +-CLIP.
    """
    with quiet_numbers():
        return _plot_comparison_variable(path, name, time, values, ref_time, ref_values, verdict, first_time,
                                         rtol, atol)


def _plot_comparison_variable(path, name, time, values, ref_time, ref_values, verdict, first_time, rtol, atol):
    plt = pyplot()
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 6.4), sharex=True, layout="constrained")
    unit = known_unit(name)
    suffix = f" ({unit})" if unit else " (unit not in the result file)"
    clipped = []
    top.plot(ref_time, _clipped(ref_values, clipped), color="0.6", lw=3, label="reference")
    top.plot(time, _clipped(values, clipped), color="C0", lw=1, label="result")
    top.set_ylabel(short(name + suffix))
    common = (ref_time >= time[0]) & (ref_time <= time[-1])
    difference = np.interp(ref_time[common], time, values) - ref_values[common]
    if rtol is not None and atol is not None:
        band = _clipped(atol + rtol * np.abs(ref_values[common]), [])  # (the band's own clipping: no value's)
        bottom.fill_between(ref_time[common], -band, band, color="C2", alpha=0.25, lw=0,
                            label=f"tolerance: {atol:g} + {rtol:g} |reference|")
    bottom.plot(ref_time[common], _clipped(difference, clipped), color="C3", lw=1, label="result - reference")
    bottom.set_ylabel(short(f"result - reference{f' ({unit})' if unit else ''}"))
    bottom.set_xlabel("time (s)")
    if time[-1] < ref_time[-1] or time[0] > ref_time[0]:
        for ax in (top, bottom):
            if time[-1] < ref_time[-1]:
                ax.axvspan(time[-1], ref_time[-1], color="0.9", zorder=0)
            if time[0] > ref_time[0]:
                ax.axvspan(ref_time[0], time[0], color="0.9", zorder=0)
        top.text(0.99, 0.02, short(f"the result covers t = {time[0]:.6g} ... {time[-1]:.6g} s of the reference's "
                                   f"{ref_time[0]:.6g} ... {ref_time[-1]:.6g} s (shaded: not compared)"),
                 transform=top.transAxes, ha="right", va="bottom", fontsize=8)
    for ax in (top, bottom):
        if first_time is not None:
            ax.axvline(first_time, color="C3", ls=":", lw=1, label="first time outside the band")
        ax.grid(True, alpha=0.3)
    legend_below(fig, (top, bottom))
    fig.suptitle(title(verdict, 100), fontsize=9)
    try:
        fig.savefig(path, dpi=100)
    finally:
        plt.close(fig)
    return Path(path), sum(clipped)
