"""The classical baseline: the polar-coordinates law of Aicardi, Casalino, Bicchi and Balestrino
(1995, "Closed loop steering of unicycle-like vehicles via Lyapunov techniques"), its forward
speed saturated at the dipole law's bound.

Derivation
----------
In the goal frame (origin at the goal, x axis along the goal heading) a unicycle at ``(x, y)``
with heading ``phi`` is described by ``e = |(x, y)|``, the direction of the goal seen from the
robot ``theta = atan2(-y, -x)`` (the *bearing*) and ``alpha = theta - phi``. With
``dx/dt = u cos phi``, ``dy/dt = u sin phi``, ``dphi/dt = omega`` (9):

    de/dt = -u cos alpha,   dtheta/dt = u sin(alpha) / e,   dalpha/dt = u sin(alpha) / e - omega.

With ``V = (lambda e^2 + alpha^2 + h theta^2) / 2`` (lambda, h > 0):

    dV/dt = -lambda e u cos alpha + alpha (u sin(alpha)/e - omega) + h theta u sin(alpha)/e,

and the choice ``omega = k alpha + (u / e) (sin(alpha) / alpha) (alpha + h theta)`` leaves

    dV/dt = -lambda e u cos(alpha) - k alpha^2,

which is <= 0 for *any* forward speed with the sign of ``cos alpha``. Aicardi et al. take
``u = gamma e cos alpha`` (then ``u / e = gamma cos alpha`` and the law is smooth at e = 0); we
saturate it, ``u1 = sat(gamma e cos alpha, u_max)`` with ``u_max = 1``, the dipole law's bound
``0 <= tanh r <= 1``, and keep the same omega with the saturated u1: dV/dt stays
``-lambda e |u1 cos alpha| - k alpha^2``, so the Lyapunov argument holds unchanged (tested:
the derivative along the closed loop equals this expression, and V decreases along sampled runs).
``sin(alpha)/alpha`` is its series near 0. The robot converges to the goal pose, heading included
(e, alpha, theta -> 0; Aicardi et al.'s Barbalat argument); it may drive backwards (u1 < 0 where
``cos alpha < 0``), which the dipole law never does.

Gains: ``gamma = 3, h = 1, k = 6``, the values commonly quoted from Aicardi et al.'s simulations;
the paper itself is not in this project's reference material, so they are stated here, not
checked against it. Within ``e <= r_stop`` the
controller outputs (0, 0) (branch ``AT_GOAL``, as the dipole law).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import NamedTuple

from . import generated_formulas
from .problems import finite, non_negative, positive

REGULAR, SATURATED, AT_GOAL = 0, 1, 2
#: no branch decided yet (the law has no memory: the controller model's shared latch stays unused)
UNSET = -1
BRANCH_NAMES = {REGULAR: "regular", SATURATED: "speed saturated", AT_GOAL: "at goal (stopped)"}


@dataclass
class PolarGains:
    """Parameters of the polar-coordinates law (gamma, h, k of Aicardi et al.; u_max the speed bound)."""

    gamma: float = 3.0
    k: float = 6.0
    h: float = 1.0
    u_max: float = 1.0
    x_goal: float = 0.0
    y_goal: float = 0.0
    theta_goal: float = 0.0
    r_stop: float = 1e-9


POLAR_GAIN_NAMES = tuple(f.name for f in fields(PolarGains))


def polar_gain_problems(g: PolarGains):
    """Readable problems with a parameter set (an empty list if it is valid)."""
    problems = positive("gamma", g.gamma) + positive("k", g.k) + positive("h", g.h) + positive("u_max", g.u_max)
    for name in ("x_goal", "y_goal", "theta_goal"):
        problems += finite(name, getattr(g, name))
    problems += non_negative("r_stop", g.r_stop)
    return problems


class PolarCommand(NamedTuple):
    """The law's outputs at a pose."""

    u1: float
    u2: float
    branch: int


def polar_state(x, y, theta, g: PolarGains):
    """``(e, bearing, alpha)`` of a world-frame pose (the law's coordinates)."""
    e, bearing, alpha, _, _, _ = generated_formulas.polar_law(x, y, theta, g.x_goal, g.y_goal, g.theta_goal,
                                                             g.gamma, g.k, g.h, g.u_max, g.r_stop)
    return e, bearing, alpha


def polar_law(x, y, theta, g: PolarGains, branch=UNSET):
    """The saturated polar law at a world-frame pose (see the module); memoryless (``branch``, the
    previous one, is not used). Its branch is computed with its formula (generated, as the native
    FMU's): AT_GOAL within ``r_stop``, SATURATED where the forward speed is limited."""
    _, _, _, u1, u2, branch = generated_formulas.polar_law(x, y, theta, g.x_goal, g.y_goal, g.theta_goal,
                                                           g.gamma, g.k, g.h, g.u_max, g.r_stop)
    return PolarCommand(u1, u2, int(branch))


def law_jacobian(x, y, theta, g: PolarGains, branch):
    """The exact partial derivatives of the law on ``branch`` (held): ``d(u1, u2)/d(x, y, theta)`` at
    a world pose, two rows of three (generated; e > 0). SATURATED: u1 = +-u_max (the sign of the free
    speed gamma e cos(alpha)), only u2 varies; AT_GOAL: zero. The wraps of the bearing and of alpha
    have derivative 0 where they are continuous."""
    from .unicycle import rows_to_world
    if branch == AT_GOAL:
        return [[0.0] * 3, [0.0] * 3]
    xr, yr, th = generated_formulas.goal_frame(x, y, theta, g.x_goal, g.y_goal, g.theta_goal)
    e, _, alpha = polar_state(x, y, theta, g)
    turns = round((alpha - (math.atan2(-yr, -xr) - th)) / (2 * math.pi))  # (alpha's wrap, whole turns)
    if branch == REGULAR:
        j = generated_formulas.polar_regular_jacobian(xr, yr, th, g.gamma, g.k, g.h, turns)
    else:
        sigma = 1.0 if g.gamma * e * math.cos(alpha) > 0 else -1.0
        j = generated_formulas.polar_saturated_jacobian(xr, yr, th, g.k, g.h, g.u_max, sigma, turns)
    return rows_to_world(j, g.theta_goal)


def lyapunov(e, bearing, alpha, h, lam=1.0):
    """``V = (lam e^2 + alpha^2 + h bearing^2) / 2``."""
    return 0.5 * (lam * e * e + alpha * alpha + h * bearing * bearing)
