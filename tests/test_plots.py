"""Figures: every loop in every figure, labelled axes with units, legends, titles, reference overlays."""
import dataclasses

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


def test_every_robot_is_in_every_figure_with_labels_units_legends_and_titles(fmu_dir, tmp_path):
    scenario, result, figures = _figures(fmu_dir, tmp_path, "two_robots", 4.0)
    assert sorted(figures) == ["path.png", "states.png", "u2_branch.png"]
    for name, fig in figures.items():
        text = " ".join(label for ax in _panels(fig) for label in _line_labels(ax) + [ax.get_title()])
        assert "robot_a" in text and "robot_b" in text or "controller_a" in text and "controller_b" in text, name
        for ax in _panels(fig):
            assert ax.get_title(), name
            assert ax.get_legend() is not None, (name, ax.get_title())
            assert ax.get_xlabel() and ax.get_ylabel(), (name, ax.get_title())
            if ax.get_ylabel() != "branch":
                assert "(" in ax.get_xlabel() and "(" in ax.get_ylabel(), (name, ax.get_ylabel())
            assert "." not in ax.get_ylabel().split(" ")[0], "a raw component.variable name"
    states = _panels(figures["states.png"])
    assert [ax.get_ylabel() for ax in states] == ["x (m)", "y (m)", "θ (rad)"]
    assert sum("continuous reference" in label for label in _line_labels(states[0])) == 2


def test_branch_axis_has_integer_ticks_named_by_the_law_and_u2_has_its_reference(fmu_dir, tmp_path):
    _, _, figures = _figures(fmu_dir, tmp_path, "unicycle_goal_pose", 3.0)
    u2, branch = _panels(figures["u2_branch.png"])
    assert [t for t in branch.get_yticks()] == [0, 1, 2, 3]
    assert [t.get_text() for t in branch.get_yticklabels()][2] == "2: turn in place"
    assert u2.get_ylabel() == "u2 (rad/s)" and "continuous reference" in _line_labels(u2)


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
    u2, branch = _panels(figures["u2_branch.png"])
    assert u2.get_ylabel() == "u2 (m/s)" and list(branch.get_yticks()) == [0, 1]


def test_summary_has_the_max_deviation_from_the_reference(fmu_dir, tmp_path):
    _, result, _ = _figures(fmu_dir, tmp_path, "fig7_brockett", 3.0)
    deviation = result.summary["reference"]["controller"]["max_deviation"]
    assert set(deviation) == {"plant.x1", "plant.x2", "plant.x3", "controller.u1", "controller.u2"}
    # first order in h: at h = 1e-2 the state error over 3 s is about 1e-2 (README: 1.3e-3 at 2.5e-3 -> x4)
    assert 1e-4 < max(deviation[c] for c in ("plant.x1", "plant.x2", "plant.x3")) < 2e-2
