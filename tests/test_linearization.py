"""``dipole-fmu linearize``: the closed loop's Jacobian from the FMUs' directional derivatives, against
the library's symbolic one and central differences of the closed loop; at the goal, the rates."""
import math

import numpy as np
import pytest
from conftest import cli_in_process

from dipole_fmu.analysis.linearization import NotDifferentiable, linearize
from dipole_fmu.analysis.loops import find_loops
from dipole_fmu.packaging.backends import BuiltinFmus
from dipole_fmu.scenario import SCENARIO_DIR, load_scenario

#: states of each shipped scenario's loop away from r = 0, the band and x1 = 0 (its start, and two more)
STATES = {"fig3_unicycle": [(0.1, 0.5, -math.pi / 2), (-0.8, 0.3, 0.4), (0.6, -0.7, 2.5)],
          "unicycle_goal_pose": [(-1.2, 0.8, 0.3), (0.4, 1.6, -1.0)],
          "unicycle_wheel_limits": [(0.3, 0.4, 0.2), (-1.0, -0.5, 1.2)],
          "fig7_brockett": [(1.0, 1.0, 1.0), (-0.7, 0.4, 2.0)],
          "brockett_x1_zero": [(0.0, 1.0, 1.0), (0.5, -1.0, 0.3)]}


def _scenario(name, fmu_dir):
    return load_scenario(SCENARIO_DIR / f"{name}.toml", BuiltinFmus(fmu_dir), backend="native", fmi=2).resolved()


def _closed_loop(loop, branch):
    """The closed loop's right-hand side on a branch, from the library (law held, plant kinematics)."""
    def f(q):
        u = loop.controller_model.law(*q, loop.gains, branch, hold=True)[:2]
        return np.asarray(loop.plant_model.rhs(0.0, q, u, loop.plant_parameters))
    return f


@pytest.mark.slow  # (Model Exchange instances of every shipped loop)
@pytest.mark.parametrize("name", sorted(STATES))
def test_linearize_is_the_symbolic_jacobian_and_the_closed_loops_derivative(fmu_dir, name):
    scenario = _scenario(name, fmu_dir)
    for state in STATES[name]:
        result = linearize(scenario, state)
        norm = np.linalg.norm(result.symbolic)
        assert np.linalg.norm(result.fmu - result.symbolic) <= 1e-10 * norm, (name, state)
        loop = find_loops(scenario)[0]
        f, q = _closed_loop(loop, result.branch), np.asarray(state, dtype=float)
        numeric = np.column_stack([(f(q + h) - f(q - h)) / 2e-6 for h in np.eye(len(q)) * 1e-6])
        assert np.linalg.norm(result.fmu - numeric) <= 1e-6 * max(norm, 1.0), (name, state, result.fmu, numeric)


@pytest.mark.slow  # (a continuous run of fig3 to 30 s)
def test_at_the_goal_there_is_no_jacobian_and_the_command_reports_the_rates(fmu_dir):
    with pytest.raises(NotDifferentiable, match="at the goal"):
        linearize(_scenario("fig3_unicycle", fmu_dir), (0.0, 0.0, 0.0))
    r = cli_in_process("linearize", "fig3_unicycle", "--at", "0,0,0", "--fmu-dir", str(fmu_dir))
    assert r.returncode == 0 and "no Jacobian at (0.0, 0.0, 0.0)" in r.stdout and "Brockett's condition" in r.stdout
    rates = {line.split("~")[0].strip(): float(line.split("exp(-")[1].split(" ")[0])
             for line in r.stdout.splitlines() if "~ exp(-" in line}
    # r like exp(-t) (u1 = tanh r), the heading like exp(-t/2), h like exp(-k t) with k = 1 (the module's notes)
    assert abs(rates["r"] - 1.0) < 0.01 and abs(rates["heading error"] - 0.5) < 0.01 and abs(rates["h"] - 1.0) < 0.01


def test_linearize_prints_the_matrix_and_refuses_a_state_of_the_wrong_size(fmu_dir):
    r = cli_in_process("linearize", "fig7_brockett", "--at", "1,1,1", "--fmu-dir", str(fmu_dir))
    assert r.returncode == 0 and "branch 0" in r.stdout and "eigenvalues: -1, -1, -2" in r.stdout, r.stdout
    r = cli_in_process("linearize", "fig7_brockett", "--at", "1,1", "--fmu-dir", str(fmu_dir))
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "--at: 2 numbers" in r.stderr, r.stderr
    r = cli_in_process("linearize", "two_robots", "--at", "0,0,0", "--fmu-dir", str(fmu_dir))
    assert r.returncode == 2 and "name one with --loop" in r.stderr, r.stderr
