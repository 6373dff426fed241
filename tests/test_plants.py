"""Plant kinematics (9), (14) and their exact held-input steps, against solve_ivp."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from dipole_fmu.core.plants import brockett_rhs, brockett_step, unicycle_rhs, unicycle_step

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
