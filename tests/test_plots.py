"""Figures: every loop in every figure, labelled axes with units, one legend clear of the data, titles
wrapped at words, pose arrows and goal lines, reference overlays and their deviation panels."""
import dataclasses
import math

import numpy as np
import pytest

from dipole_fmu.analysis.plots import make_figures
from dipole_fmu.runner import run_scenario
from dipole_fmu.scenario import find_scenario, load_scenario


def _figures(fmu_dir, tmp_path, name, stop_time, reference=True):
    scenario = load_scenario(find_scenario(name), fmu_dir)
    scenario = dataclasses.replace(scenario, stop_time=stop_time, step=1e-2)
    result = run_scenario(scenario, tmp_path, reference=reference)
    return scenario, result, make_figures(scenario, result.loops, result.t, result.data, result.references)


def _panels(fig):
    return [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]


def _line_labels(ax):
    return [line.get_label() for line in ax.get_lines()]


def _legend_labels(fig):
    return [text.get_text() for legend in fig.legends for text in legend.get_texts()]


def test_every_robot_is_in_every_figure_with_labels_units_legends_and_titles(fmu_dir, tmp_path):
    scenario, result, figures = _figures(fmu_dir, tmp_path, "two_robots", 4.0)
    assert sorted(figures) == ["inputs.png", "path.png", "states.png"]
    for name, fig in figures.items():
        text = " ".join(label for ax in _panels(fig) for label in _line_labels(ax) + [ax.get_title()])
        assert "robot_a" in text and "robot_b" in text or "controller_a" in text and "controller_b" in text, name
        assert len(fig.legends) == 1 and not any(ax.get_legend() for ax in _panels(fig)), name  # one legend a figure
        labels = _legend_labels(fig)
        assert len(labels) == len(set(labels)) and any(label.startswith("co-simulation") or ": co-simulation" in label
                                                       for label in labels), (name, labels)
        fig.canvas.draw()
        legend_box = fig.legends[0].get_window_extent()
        for ax in _panels(fig):
            assert ax.get_title(), name
            assert ax.get_ylabel() and "(" in ax.get_ylabel() and ax.get_ylabel().endswith(")"), (name, ax.get_ylabel())
            assert "." not in ax.get_ylabel().split(" ")[0], "a raw component.variable name"
            assert not legend_box.overlaps(ax.get_window_extent()), (name, ax.get_title())  # no legend over data
        bottom = [ax for ax in _panels(fig) if ax.name != "3d" and ax.get_xlabel()]
        assert all("(" in ax.get_xlabel() for ax in bottom) and bottom, name  # units on the x axes that say them
    states = _panels(figures["states.png"])
    assert [ax.get_ylabel() for ax in states] == ["x (m)", "Δx (m)", "y (m)", "Δy (m)", "θ (rad)", "Δθ (rad)"]
    assert sum("continuous reference" in label for label in _line_labels(states[0])) == 2


def test_the_path_shows_start_final_and_goal_poses_as_arrows_and_the_states_their_goals(fmu_dir, tmp_path):
    scenario, result, figures = _figures(fmu_dir, tmp_path, "fig3_unicycle", 7.0, reference=False)
    (ax,) = _panels(figures["path.png"])
    from matplotlib.quiver import Quiver
    arrows = {q.get_label(): q for q in ax.collections if isinstance(q, Quiver)}
    assert set(arrows) == {"start pose", "final pose", "goal pose"}
    theta = result.data["plant.theta"]
    for label, heading in (("start pose", theta[0]), ("final pose", theta[-1]), ("goal pose", 0.0)):
        q = arrows[label]
        assert math.isclose(math.atan2(q.V[0], q.U[0]), math.atan2(math.sin(heading), math.cos(heading)), abs_tol=1e-9)
    assert ax.images, "the flow lines, drawn once and kept as the background image"
    states = _panels(figures["states.png"])
    goals = [[line for line in a.get_lines() if line.get_label() == "goal"] for a in states]
    assert [g[0].get_ydata()[0] for g in goals] == [0.0, 0.0, 0.0]
    # fig3 ends at the opposite heading, which its goal test accepts: that line is drawn too
    assert any(line.get_label() == "opposite heading (accepted)" for line in states[2].get_lines())


def test_titles_wrap_at_words_and_are_never_cut_inside_one():
    from dipole_fmu.analysis.plots import short, title
    text = "Paper Fig. 3/4/5: unicycle from (0.1, 0.5, -pi/2) to the origin, the paper's heading behaviour"
    wrapped = title(text, 40)
    assert wrapped.replace("\n", " ") == text and max(len(line) for line in wrapped.splitlines()) <= 40
    long = "word " * 200
    assert title(long, 40, 2).endswith("…") and len(title(long, 40, 2).splitlines()) == 2
    assert short("alpha beta gamma delta", 12) == "alpha beta…" and short("x\x00y") == "x y"


def test_the_reference_gets_a_deviation_panel_beside_every_state(fmu_dir, tmp_path):
    _, result, figures = _figures(fmu_dir, tmp_path, "fig7_brockett", 2.0)
    panels = _panels(figures["states.png"])
    deviations = [ax for ax in panels if ax.get_ylabel().startswith("Δ")]
    assert [ax.get_ylabel() for ax in deviations] == ["Δx1 (m)", "Δx2 (m)", "Δx3 (m²)"]
    reference = result.references["controller"]
    for i, ax in enumerate(deviations):
        (line,) = ax.get_lines()
        assert np.array_equal(line.get_ydata(), result.data[f"plant.x{i + 1}"] - reference.states[:, i])


def test_branch_axis_has_integer_ticks_named_by_the_law_and_u2_has_its_reference(fmu_dir, tmp_path):
    _, _, figures = _figures(fmu_dir, tmp_path, "unicycle_goal_pose", 3.0)
    u1, u2, branch = _panels(figures["inputs.png"])
    assert [t for t in branch.get_yticks()] == [0, 1, 2, 3]
    assert [t.get_text() for t in branch.get_yticklabels()][2] == "2: turn in place"
    assert u2.get_ylabel() == "u2 (rad/s)" and "continuous reference" in _line_labels(u2)
    assert u1.get_ylabel() == "u1 (m/s)" and "continuous reference" in _line_labels(u1)


def test_without_reference_no_reference_is_drawn(fmu_dir, tmp_path):
    _, result, figures = _figures(fmu_dir, tmp_path, "fig3_unicycle", 1.0, reference=False)
    assert "reference" not in result.summary
    for fig in figures.values():
        assert not any("reference" in label for ax in _panels(fig) for label in _line_labels(ax))


@pytest.mark.parametrize("name", ["fig7_brockett", "brockett_x1_zero"])
def test_brockett_runs_get_a_state_space_path(fmu_dir, tmp_path, name):
    _, _, figures = _figures(fmu_dir, tmp_path, name, 2.0)
    (ax,) = _panels(figures["path.png"])
    assert ax.name == "3d" and ax.get_zlabel() == "x3 (m²)" and "state space" in ax.get_title()
    assert "continuous reference" in _line_labels(ax)
    u1, u2, branch = _panels(figures["inputs.png"])
    assert u2.get_ylabel() == "u2 (m/s)" and list(branch.get_yticks()) == [0, 1]


def test_summary_has_the_max_deviation_from_the_reference(fmu_dir, tmp_path):
    _, result, _ = _figures(fmu_dir, tmp_path, "fig7_brockett", 3.0)
    deviation = result.summary["reference"]["controller"]["max_deviation"]
    assert set(deviation) == {"plant.x1", "plant.x2", "plant.x3", "controller.u1", "controller.u2"}
    # first order in h: at h = 1e-2 the state error over 3 s is about 1e-2 (README: 1.3e-3 at 2.5e-3 -> x4)
    assert 1e-4 < max(deviation[c] for c in ("plant.x1", "plant.x2", "plant.x3")) < 2e-2


def _no_legend_over_panels(fig):
    fig.canvas.draw()
    (legend,) = fig.legends
    box = legend.get_window_extent()
    return not any(box.overlaps(ax.get_window_extent()) for ax in fig.axes if ax.get_visible())


@pytest.mark.slow  # (three sweeps: about 10 s)
def test_sweep_maps_and_versus_have_units_one_legend_and_whole_titles(fmu_dir, tmp_path, saved_figures):
    from conftest import cli_in_process
    r = cli_in_process("sweep", "fig3_unicycle", "--grid", "plant.x0=-1:1:3", "--grid", "plant.y0=-1:1:2", "--grid",
                       "plant.theta0=0:6.283185307179586:4", "--stop-time", 5, "--versus", "polar", "--workers", 1,
                       "--out", tmp_path / "v", "--fmu-dir", fmu_dir, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert sorted(saved_figures) == ["convergence_map.png", "versus.png"]  # (the last rule's map, and the comparison)
    grid = saved_figures["convergence_map.png"]
    panels = [ax for ax in grid.axes if ax.get_visible() and ax.get_label() != "<colorbar>"]
    assert len(panels) == 4 and all(ax.get_title().startswith("theta0 = ") and " rad: " in ax.get_title() for ax in panels)
    assert [ax.get_ylabel() for ax in panels] == ["y0 (m)", "", "", ""]  # once a row: no colliding labels
    assert [ax.get_xlabel() for ax in panels] == ["x0 (m)"] * 4
    suptitle = grid._suptitle.get_text()
    assert "…" not in suptitle and suptitle.replace("\n", " ").endswith("stop at 5 s)")
    assert _no_legend_over_panels(grid)
    versus = saved_figures["versus.png"]
    assert versus._suptitle.get_text().startswith("fig3_unicycle: the same 24 initial states under each rule")
    assert {text.get_text() for text in versus.legends[0].get_texts()} == {
        "dipole, exact heading", "polar (Aicardi et al.), exact heading", "dipole, paper's heading rule"}
    assert all(ax.get_title() and ax.get_xlabel().endswith(")") and ax.get_ylabel().endswith(")") for ax in versus.axes)
    assert _no_legend_over_panels(versus)


def test_the_compare_figure_shows_units_the_band_and_what_the_result_does_not_cover(tmp_path, saved_figures):
    from dipole_fmu.analysis.plots import plot_comparison_variable
    ref_t = np.linspace(0.0, 2.0, 201)
    t = ref_t[:151]  # the result stops at 1.5 s
    reference = np.sin(ref_t)
    plot_comparison_variable(tmp_path / "c.png", "plant.x", t, np.sin(t) + 1e-7, ref_t, reference,
                             "MISMATCH: plant.x", 0.3, rtol=1e-6, atol=1e-9)
    fig = saved_figures["c.png"]
    top, bottom = fig.axes[:2]
    assert top.get_ylabel() == "plant.x (m)" and bottom.get_ylabel() == "result - reference (m)"
    assert bottom.get_xlabel() == "time (s)"
    (band,) = [c for c in bottom.collections if c.get_label().startswith("tolerance: 1e-09 + 1e-06 |reference|")]
    assert any("covers t = 0 ... 1.5 s of the reference's 0 ... 2 s" in text.get_text() for text in top.texts)
    assert _no_legend_over_panels(fig)
    plot_comparison_variable(tmp_path / "d.png", "bench.unknown_signal", t, np.sin(t), t, np.sin(t), "match", None)
    assert saved_figures["d.png"].axes[0].get_ylabel() == "bench.unknown_signal (unit not in the result file)"
