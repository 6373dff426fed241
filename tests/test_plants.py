"""Plant kinematics (9), (14) and their exact held-input steps, against solve_ivp; the
differential drive's wheel limits against their definition."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from dipole_fmu.core.plants import (CLIP, SCALE, brockett_rhs, brockett_step, differential_drive_applied,
                                   differential_drive_problems, differential_drive_rhs, differential_drive_step,
                                   unicycle_rhs, unicycle_step)

CASES = [  # state, inputs, step
    ((0.1, 0.5, -math.pi / 2), (0.8, 1.7), 0.3),
    ((-2.0, 1.0, 3.0), (-0.5, -4.0), 1.1),
    ((1.0, -1.0, 0.2), (1.0, 0.0), 0.5),       # straight line
    ((0.0, 0.0, 0.0), (1.0, 1e-9), 2.0),      # u2 near zero: sinc branch
    ((0.3, 0.2, 0.1), (0.0, 2.0), 0.7),       # turn in place
]


def _ivp(rhs, x0, u, dt):
    sol = solve_ivp(lambda t, x: rhs(t, x, u), (0.0, dt), x0, rtol=1e-12, atol=1e-14)
    return sol.y[:, -1]


@pytest.mark.parametrize("x0,u,dt", CASES)
def test_unicycle_step_is_exact(x0, u, dt):
    assert np.allclose(unicycle_step(*x0, *u, dt), _ivp(unicycle_rhs, x0, u, dt), rtol=0, atol=1e-10)


@pytest.mark.parametrize("x0,u,dt", CASES)
def test_brockett_step_is_exact(x0, u, dt):
    assert np.allclose(brockett_step(*x0, *u, dt), _ivp(brockett_rhs, x0, u, dt), rtol=0, atol=1e-10)


@pytest.mark.parametrize("step", [unicycle_step, brockett_step])
def test_two_half_steps_equal_one_step(step):
    x0, u = (0.4, -0.3, 1.2), (0.9, -2.5)
    half = step(*step(*x0, *u, 0.25), *u, 0.25)
    assert np.allclose(half, step(*x0, *u, 0.5), rtol=0, atol=1e-14)


def test_unicycle_rhs_respects_the_pfaffian_constraint():
    # a^T(q) qdot = 0 with a = (sin theta, -cos theta, 0), Section IV.A
    for theta in np.linspace(-4, 4, 9):
        dx, dy, _ = unicycle_rhs(0, (0.0, 0.0, theta), (1.3, 0.4))
        assert abs(math.sin(theta) * dx - math.cos(theta) * dy) < 1e-15


def test_brockett_rhs_respects_constraint_15():
    # (x2, -x1, 1) . qdot = 0
    x = (0.7, -1.1, 0.3)
    d = brockett_rhs(0, x, (0.5, -2.0))
    assert abs(x[1] * d[0] - x[0] * d[1] + d[2]) < 1e-15


def _independent_applied(u1, u2, r, b, w_max, saturation):
    """The wheel limits written again from their definition: wheels, saturate, back to (v, omega)."""
    w = np.array([u1 + u2 * b / 2, u1 - u2 * b / 2]) / r
    if saturation == SCALE:
        s = min(1.0, w_max / np.max(np.abs(w))) if np.any(w) else 1.0
        return s * u1, s * u2
    w = np.clip(w, -w_max, w_max)
    return r * (w[0] + w[1]) / 2, r * (w[0] - w[1]) / b


def _independent_arc(q, v, omega, dt):
    """The exact arc of (9) under held (v, omega), from its closed form."""
    x, y, theta = q
    if omega == 0.0:
        return np.array([x + v * dt * math.cos(theta), y + v * dt * math.sin(theta), theta])
    return np.array([x + v / omega * (math.sin(theta + omega * dt) - math.sin(theta)),
                     y - v / omega * (math.cos(theta + omega * dt) - math.cos(theta)), theta + omega * dt])


@pytest.mark.parametrize("saturation", [SCALE, CLIP])
def test_differential_drive_step_is_the_independent_recursion(saturation):
    rng = np.random.default_rng(7 + saturation)
    r, b, w_max, dt = 0.05, 0.3, 12.0, 0.01
    q = np.array([0.1, 0.5, -1.2])
    mine = q.copy()
    bound = 0
    for _ in range(2000):
        u1, u2 = rng.uniform(-1.5, 1.5), rng.uniform(-8, 8)
        v, omega = _independent_applied(u1, u2, r, b, w_max, saturation)
        bound += (v, omega) != (u1, u2)
        q = _independent_arc(q, v, omega, dt)
        mine = np.array(differential_drive_step(*mine, u1, u2, r, b, w_max, saturation, dt))
    assert np.max(np.abs(mine - q)) < 1e-12 and bound > 500  # the limits bound in most steps


def test_differential_drive_scale_keeps_the_command_exactly_where_no_limit_binds():
    for u1, u2 in [(0.7, 1.3), (-0.2, 0.0), (0.0, -3.0), (-0.0, 0.0)]:
        v, omega, s, w_r, w_l = differential_drive_applied(u1, u2, 0.05, 0.3, 1e6, SCALE)
        assert (s, v, omega) == (1.0, u1, u2) and math.copysign(1, v) == math.copysign(1, u1)
        assert differential_drive_step(0.1, 0.2, 0.3, u1, u2, 0.05, 0.3, 1e6, SCALE, 0.01) == \
            unicycle_step(0.1, 0.2, 0.3, u1, u2, 0.01)


def test_differential_drive_limits_bind_as_defined():
    # 1 m/s forward and 10 rad/s: wheels (1 +- 1.5)/0.05 = 50, -10 rad/s against a limit of 20
    v, omega, s, w_r, w_l = differential_drive_applied(1.0, 10.0, 0.05, 0.3, 20.0, SCALE)
    assert (s, v, omega, w_r, w_l) == pytest.approx((0.4, 0.4, 4.0, 20.0, -4.0), rel=1e-15)
    v, omega, s, w_r, w_l = differential_drive_applied(1.0, 10.0, 0.05, 0.3, 20.0, CLIP)
    assert (w_r, w_l, v, omega) == pytest.approx((20.0, -10.0, 0.25, 5.0), rel=1e-15)
    assert omega / v != 10.0 / 1.0  # clipping changes the curvature, scaling does not


def test_differential_drive_rhs_is_the_unicycle_at_the_applied_speeds():
    params = {"r": 0.05, "b": 0.3, "w_max": 20.0, "saturation": SCALE}
    assert differential_drive_rhs(0, (0, 0, 0.3), (1.0, 10.0), params) == unicycle_rhs(0, (0, 0, 0.3), (0.4, 4.0))
    assert differential_drive_problems(0.05, 0.3, 20.0, 2) == [
        "parameter saturation = 2 must be 0 (scale) or 1 (clip)"]
    assert differential_drive_problems(-1.0, 0.3, 0.0, 0)[1] == "parameter w_max = 0.0 must be a finite number > 0"
