"""The classical baseline (dipole_fmu.core.polar): Aicardi et al.'s Lyapunov function decreases along
the closed loop, with the forward speed saturated, and the sampled loop reaches the goal pose."""
import math

import numpy as np
import pytest

from dipole_fmu.core.plants import unicycle_step
from dipole_fmu.core.polar import (AT_GOAL, REGULAR, SATURATED, PolarGains, lyapunov, polar_gain_problems,
                                   polar_law, polar_state)

GAINS = PolarGains()


def _derivative(pose, g, dt=1e-7):
    """dV/dt along the continuous closed loop, by central differences of V along the flow."""
    x, y, th = pose
    u1, u2, _ = polar_law(x, y, th, g)
    v = [lyapunov(*polar_state(x + s * dt * u1 * math.cos(th), y + s * dt * u1 * math.sin(th), th + s * dt * u2, g),
                  g.h) for s in (1, -1)]
    return (v[0] - v[1]) / (2 * dt), u1, u2


def test_the_lyapunov_derivative_is_minus_lambda_e_u1_cos_alpha_minus_k_alpha_squared():
    rng = np.random.default_rng(1995)
    checked = saturated = 0
    for _ in range(2000):
        pose = (rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-math.pi, math.pi))
        e, bearing, alpha = polar_state(*pose, GAINS)
        if e < 1e-2 or min(math.pi - abs(alpha), math.pi - abs(bearing)) < 1e-3:
            continue  # (the wrapped angles jump there)
        rate, u1, _ = _derivative(pose, GAINS)
        expected = -e * u1 * math.cos(alpha) - GAINS.k * alpha * alpha
        assert rate == pytest.approx(expected, rel=1e-5, abs=1e-7), pose
        assert expected <= 0.0 and abs(u1) <= GAINS.u_max
        checked += 1
        saturated += abs(GAINS.gamma * e * math.cos(alpha)) > 1.0
    assert checked > 1900 and saturated > 500  # the saturated speed keeps the property too


def test_unsaturated_it_is_aicardis_law():
    g = PolarGains(gamma=0.5)
    x, y, th = 0.3, -0.4, 2.0
    e, bearing, alpha = polar_state(x, y, th, g)
    u1, u2, branch = polar_law(x, y, th, g)
    assert branch == REGULAR and u1 == pytest.approx(g.gamma * e * math.cos(alpha))
    assert u2 == pytest.approx(g.k * alpha + g.gamma * math.cos(alpha) * math.sin(alpha) / alpha * (alpha + g.h * bearing))
    assert polar_law(5.0, 0.0, math.pi, g).branch == SATURATED and polar_law(0.0, 0.0, 1.0, g).branch == AT_GOAL


def test_the_sampled_loop_reaches_the_goal_pose_from_everywhere():
    rng = np.random.default_rng(7)
    g = PolarGains(x_goal=0.5, y_goal=-0.25, theta_goal=1.0)
    for _ in range(60):
        x, y, th = rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-math.pi, math.pi)
        v0 = lyapunov(*polar_state(x, y, th, g), g.h)
        for _ in range(20000):  # 20 s at h = 1e-3
            u1, u2, branch = polar_law(x, y, th, g)
            if branch == AT_GOAL:
                break
            x, y, th = unicycle_step(x, y, th, u1, u2, 1e-3)
        e, bearing, alpha = polar_state(x, y, th, g)
        heading = math.remainder(th - g.theta_goal, 2 * math.pi)
        assert e < 1e-3 and abs(heading) < 1e-2 and lyapunov(e, bearing, alpha, g.h) < v0


@pytest.mark.parametrize("name,value", [("gamma", 0.0), ("k", -1.0), ("h", math.nan), ("u_max", 0.0),
                                        ("x_goal", math.inf), ("r_stop", -1.0)])
def test_bad_gains_are_named(name, value):
    problems = polar_gain_problems(PolarGains(**{name: value}))
    assert len(problems) == 1 and problems[0].names == (name,) and f"parameter {name} = " in problems[0]


def test_a_polar_loop_says_it_has_no_continuous_reference(fmu_dir, tmp_path):
    from dipole_fmu.runner import run_scenario
    from dipole_fmu.scenario import SCENARIO_DIR, load_scenario
    text = (SCENARIO_DIR / "fig3_unicycle.toml").read_text().split("[output]")[0].replace(
        'fmu = "DipoleUnicycleController"', 'fmu = "PolarUnicycleController"').replace(
        "parameters = { k = 1.0, epsilon = 1e-3, heading_mode = 0 }", "parameters = {}")
    path = tmp_path / "polar.toml"
    path.write_text(text.replace("stop_time = 30.0", "stop_time = 1.0"))
    result = run_scenario(load_scenario(path, fmu_dir, backend="native"), tmp_path / "o", reference=True)
    assert "no continuous reference for controller (PolarUnicycleController)" in result.summary["reference"]["error"]
