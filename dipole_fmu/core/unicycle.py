"""Dipole-field control law for the unicycle (9): output h, input u2 from (12)/(13), u1 = tanh r.

Notation (paper, Section IV.A), in the goal frame: ``r = hypot(x, y)``, ``phi = atan2(y, x)``,
``D = 3 cos(2 phi - theta) + cos(theta)`` (the denominator of (12)).

Derivation, and where it departs from the printed equations
-----------------------------------------------------------
* Output.  We keep the printed ``h = 0.5 [3 sin(2 phi - theta) - sin(theta)]``.  With
  ``a = (sin theta, -cos theta)`` and the field ``F`` of :func:`~dipole_fmu.core.fields.point_dipole_field`
  this is ``h = -a^T F`` (the text says ``+a^T F``; the sign does not matter for ``dh/dt = -k h``).
  Identities (tested): ``D = 2 <g1, F>`` with ``g1 = (cos theta, sin theta)``, and
  ``h^2 + D^2/4 = |F|^2 = 1 + 3 cos^2 phi``, in [1, 4].
* Input u2.  Along (9), ``dphi/dt = u1 (x sin theta - y cos theta) / r^2`` and
  ``dh/dt = 3 cos(2 phi - theta) dphi/dt - (D/2) u2``.  Requiring ``dh/dt = -k h`` gives

      u2 = [2 k h + 6 u1 (x sin theta - y cos theta) cos(2 phi - theta) / r^2] / D.

  The printed (12) has a minus sign on the second term, and the upper branch of (13) in
  addition divides the whole fraction by r^2; neither regulates h (the tests evaluate both,
  ``tests/printed_laws.py``, against ``dh/dt = -k h``).
  Since ``x sin theta - y cos theta = r sin(theta - phi)`` the second term is
  ``6 (u1 / r) sin(theta - phi) cos(2 phi - theta)``; with ``u1 = tanh r`` the factor
  ``tanh(r) / r`` tends to 1 at r = 0, so the law is finite at the goal.
* Switching (13).  Where ``|D| <= epsilon`` the lower branch ``u2 = k (theta_d - theta)``
  turns the robot towards the field direction ``theta_d = atan2(F_y, F_x)`` (the angle
  difference is wrapped to [-pi, pi)).  Implemented literally, the band ``|D| <= epsilon``
  becomes a sliding surface that chatters: the regular branch drives D back to 0 (near the
  surface ``dD/dt ~ 1/D``), so the robot slides along D = 0 and, without hysteresis, switches
  at the rate of the sampling (measured with k = 0.2, epsilon = 1e-2 from (1, 0.3, pi/2):
  186 switches in 5 s at h = 1e-3, 1056 at h = 1e-4).  We latch the band branch until
  ``|D| > epsilon_exit``; the switching rate is then set by the exit threshold, not the step
  (same case, epsilon_exit = 0.5: 8 switches at both steps).  A small relative hysteresis
  (``epsilon_exit = 2 epsilon``) is not enough, for the same ``1/D`` reason.  With a small
  epsilon (the default 1e-3) a sampled loop can also step over the band: D changes sign
  between two samples while |D| > epsilon at both; given the previous D (``previous_d``) the
  law treats such a sign change in the regular branch as entering the band (same case at
  epsilon = 1e-3: 8 switches at both steps, instead of 2 and 8 without).  Because ``h^2 + D^2/4 >= 1`` and ``|h|`` decays while the
  regular branch is active, the band is never entered when ``|h(0)| < sqrt(1 - epsilon^2/4)``.
* Forward speed ``u1 = tanh r`` (the paper's choice), in [0, 1] (tanh rounds to 1.0 beyond r ~ 19).
* Final heading.  The law aligns the heading with ``+F`` (``D > 0``) or ``-F`` (``D < 0``); the
  robot then arrives with ``theta -> 0`` (from x < 0) or ``theta -> pi``: the paper's law reaches
  the goal heading *or its opposite*, decided by the sign of D(q0) unless the band is visited
  (the band branch turns the robot towards +F).  ``heading_mode = EXACT_HEADING`` adds a first phase that
  turns in place (``u1 = 0``, ``u2 = k (theta_d - theta)``) until the heading is within
  ``align_tol`` of ``+F``; from there ``D > 0`` is kept and ``theta -> theta_goal``.
* At the goal.  phi, hence h, is undefined at r = 0, and within rounding of the goal it is
  noise: the law would turn the robot away from the heading it reached (seen at r ~ 1e-13).
  Within ``r <= r_stop`` the controller outputs (0, 0) (branch ``AT_GOAL``).
* Goal pose.  The law is evaluated on the state expressed in the goal frame (translate by the
  goal position, rotate by ``-theta_goal``); u1 and u2 are frame independent.

Gains: for which values the loop converges and the inputs stay bounded
----------------------------------------------------------------------
* ``k > 0`` gives ``h(t) = h(0) exp(-k t)`` wherever the regular branch is active.
* ``0 < epsilon < epsilon_exit < 2``: on the flow lines (h = 0) ``|D| = 2 |F| >= 2``, so a robot
  aligned with the field must be in the regular branch.
* Bounds: ``0 <= u1 <= 1``; in the regular branch ``|u2| <= (4 k + 6) / epsilon`` (``|h| <= 2``,
  ``|tanh(r)/r| <= 1``), in the band and the turning phase ``|u2| <= k pi``.
* Convergence is local, not global: the +x axis with ``theta = 0`` is invariant under the
  closed loop and leads away from the goal, and starts close to it make long loops along flow
  lines ``r = R sin^2 phi``.  Near the goal ``r`` decays like ``exp(-t)`` but the heading only
  like ``exp(-t/2)``: judge arrival on position *and* heading.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import NamedTuple

from . import generated_formulas
from .problems import Problem, finite, non_negative, positive, raise_problems

#: Branch numbers, as exported by the controller FMU's ``branch`` output.
REGULAR, BAND, TURN, AT_GOAL = 0, 1, 2, 3
#: Branch not decided yet (before the first evaluation, or after a reset).
UNSET = -1
BRANCH_NAMES = {REGULAR: "regular (12)", BAND: "band (13, lower)", TURN: "turn in place",
                AT_GOAL: "at goal (stopped)"}

#: ``heading_mode`` values.
PAPER_HEADING, EXACT_HEADING = 0, 1


@dataclass
class UnicycleGains:
    """Parameters of the unicycle dipole law.

    Attributes
    ----------
    k : float
        Decay rate of h (1/s), > 0.
    epsilon : float
        Band half-width on ``|D|`` for the switching branch of (13), > 0.
    epsilon_exit : float
        The band branch, once entered, is left when ``|D| > epsilon_exit`` (hysteresis);
        ``epsilon < epsilon_exit < 2``.
    x_goal, y_goal, theta_goal : float
        Goal pose (m, m, rad).
    heading_mode : int
        ``PAPER_HEADING`` (0): the paper's law, arrives at theta_goal or theta_goal + pi.
        ``EXACT_HEADING`` (1): turn in place first, arrives at theta_goal.
    align_tol : float
        Heading tolerance (rad) that ends the turn-in-place phase, in (0, pi/2).
    r_stop : float
        Distance (m) to the goal within which the robot is stopped, >= 0.
    """

    k: float = 1.0
    epsilon: float = 1e-3
    epsilon_exit: float = 0.5
    x_goal: float = 0.0
    y_goal: float = 0.0
    theta_goal: float = 0.0
    heading_mode: int = PAPER_HEADING
    align_tol: float = 0.05
    r_stop: float = 1e-9


def unicycle_gain_problems(g: UnicycleGains):
    """Readable problems with a parameter set (an empty list if it is valid).

    Parameters
    ----------
    g : UnicycleGains

    Returns
    -------
    list of Problem
        Readable strings; each names the parameters it involves (``Problem.names``).
    """
    problems = positive("k", g.k) + positive("epsilon", g.epsilon)
    problems += positive("epsilon_exit", g.epsilon_exit)
    if not problems and not g.epsilon_exit < 2.0:
        problems.append(Problem(("epsilon_exit",), f"parameter epsilon_exit = {g.epsilon_exit!r} must be < 2 "
                                "(|D| = 2|F| >= 2 on the flow lines must lie outside the band)"))
    elif not problems and not g.epsilon < g.epsilon_exit:
        problems.append(Problem(
            ("epsilon", "epsilon_exit"),
            f"parameters epsilon = {g.epsilon!r}, epsilon_exit = {g.epsilon_exit!r}: need epsilon < epsilon_exit "
            "(the band is left only beyond where it is entered)"))
    for name in ("x_goal", "y_goal", "theta_goal"):
        problems += finite(name, getattr(g, name))
    if g.heading_mode not in (PAPER_HEADING, EXACT_HEADING):
        problems.append(Problem(("heading_mode",), f"parameter heading_mode = {g.heading_mode!r} must be 0 "
                                "(paper) or 1 (exact heading)"))
    if not (0.0 < g.align_tol < math.pi / 2):
        problems.append(Problem(("align_tol",), f"parameter align_tol = {g.align_tol!r} must be in (0, pi/2)"))
    problems += non_negative("r_stop", g.r_stop)
    return problems


def check_unicycle_gains(g: UnicycleGains):
    """Raise :class:`~dipole_fmu.core.problems.ParameterError` naming each bad parameter."""
    raise_problems("DipoleUnicycleController", unicycle_gain_problems(g))


UNICYCLE_GAIN_NAMES = tuple(f.name for f in fields(UnicycleGains))


def to_goal_frame(x, y, theta, x_goal, y_goal, theta_goal):
    """Express a pose in the goal frame (origin at the goal position, x axis along theta_goal)."""
    return generated_formulas.goal_frame(x, y, theta, x_goal, y_goal, theta_goal)


def unicycle_geometry(x, y, theta, g: UnicycleGains):
    """The quantities the law decides on and uses, at a world-frame pose (generated formulas).

    Returns
    -------
    tuple of float
        ``(r, phi, theta, h, D, misalignment, u1)`` in the goal frame: distance and polar angle
        of the position, heading, output h, denominator D, ``theta_d - theta`` wrapped to
        [-pi, pi) and the forward speed ``tanh r``.
    """
    return generated_formulas.unicycle_geometry(x, y, theta, g.x_goal, g.y_goal, g.theta_goal)


def dipole_output(x, y, theta):
    """Output ``h = 0.5 [3 sin(2 phi - theta) - sin theta]`` of Section IV.A (``= -a^T F``)."""
    return generated_formulas.unicycle_geometry(x, y, theta, 0.0, 0.0, 0.0)[3]


def dipole_denominator(x, y, theta):
    """``D = 3 cos(2 phi - theta) + cos theta``, the denominator of (12) (``= 2 <g1, F>``)."""
    return generated_formulas.unicycle_geometry(x, y, theta, 0.0, 0.0, 0.0)[4]


def regular_u2(x, y, theta, k):
    """Corrected (12) at a goal-frame pose: ``[2 k h + 6 (tanh(r)/r) sin(theta - phi) cos(2 phi - theta)] / D``.

    The u2 that gives ``dh/dt = -k h`` along (9); infinite or huge where D = 0 (the law
    switches branch there).
    """
    r, phi, th, h, d, _, _ = generated_formulas.unicycle_geometry(x, y, theta, 0.0, 0.0, 0.0)
    return generated_formulas.unicycle_regular_u2(r, phi, th, h, d, k)[0]


def next_branch(branch, r, d, misalignment, g: UnicycleGains):
    """Branch transition of the switching law, with hysteresis and the turn-in-place phase.

    Parameters
    ----------
    branch : int
        Branch latched so far (``UNSET`` before the first evaluation).
    r : float
        Distance to the goal.
    d : float
        Denominator ``D`` at the current state.
    misalignment : float
        Wrapped ``theta_d - theta`` (angle from the heading to the field direction).
    g : UnicycleGains

    Returns
    -------
    int
        The branch to use now.
    """
    if r <= g.r_stop:
        return AT_GOAL
    if branch == AT_GOAL:
        branch = UNSET
    if branch == TURN or (branch == UNSET and g.heading_mode == EXACT_HEADING):
        if abs(misalignment) > g.align_tol:
            return TURN
        branch = UNSET
    ad = abs(d)
    if branch == BAND:
        return BAND if ad <= g.epsilon_exit else REGULAR
    return BAND if ad <= g.epsilon else REGULAR


def decide_branch(branch, r, d, misalignment, previous_d, g: UnicycleGains):
    """The branch decision of the law: :func:`next_branch`, and band entry on a sign change of D.

    With a small epsilon a sampled loop can step over the band (D changes sign between two
    samples while |D| > epsilon at both): in the regular branch a D of the other sign than
    ``previous_d`` (the D of the previous decision; None before the first) enters the band, as if
    the sample had landed in it.  The C of the native FMUs (``fmu_src/native/branch_logic.c``)
    decides the same way (tested on long random sequences).
    """
    if branch == REGULAR and previous_d is not None and previous_d * d < 0.0 and r > g.r_stop:
        return BAND
    return next_branch(branch, r, d, misalignment, g)


class UnicycleCommand(NamedTuple):
    """Result of :func:`unicycle_law`."""

    u1: float
    """Forward speed (m/s)."""
    u2: float
    """Turn rate (rad/s)."""
    h: float
    """Output h at the state (goal frame)."""
    d: float
    """Denominator D of (12) at the state."""
    branch: int
    """Active branch (REGULAR, BAND, TURN or AT_GOAL); latch it for the next evaluation."""


def unicycle_law(x, y, theta, g: UnicycleGains, branch=UNSET, previous_d=None, hold=False):
    """The switching dipole law (12)/(13) (corrected, see the module notes) for a goal pose.

    Parameters
    ----------
    x, y, theta : float
        Robot pose in the world frame (m, m, rad; theta need not be wrapped).
    g : UnicycleGains
        Gains, goal pose and heading mode.
    branch : int
        Branch latched by the previous evaluation (``UNSET`` at the start).
    previous_d : float or None
        D at the previous evaluation (sampled use). If D has changed sign since then while in
        the regular branch, the band was stepped over between two samples (with a small
        epsilon, |D| jumps from above epsilon on one side to the other): the band branch is
        entered, as if the sample had landed in it.
    hold : bool
        Keep ``branch`` as given, without the switching logic (for the continuous-time
        reference, which locates switches with events).

    Returns
    -------
    UnicycleCommand
        Inputs (u1, u2), diagnostics (h, D) and the branch now active.
    """
    r, phi, th, h, d, misalignment, speed = unicycle_geometry(x, y, theta, g)
    if not hold:
        branch = decide_branch(branch, r, d, misalignment, previous_d, g)
    if branch == REGULAR:
        u1, (u2,) = speed, generated_formulas.unicycle_regular_u2(r, phi, th, h, d, g.k)
    elif branch == BAND:
        u1, (u2,) = speed, generated_formulas.unicycle_turn_u2(misalignment, g.k)
    elif branch == TURN:
        u1, (u2,) = 0.0, generated_formulas.unicycle_turn_u2(misalignment, g.k)
    else:
        u1 = u2 = 0.0
    return UnicycleCommand(u1, u2, h, d, branch)


def law_jacobian(x, y, theta, g: UnicycleGains, branch):
    """The exact partial derivatives of law (12)/(13) on ``branch`` (held): ``d(u1, u2)/d(x, y,
    theta)`` at a world pose, as two rows of three (sympy's derivatives of the same formulas,
    generated: :mod:`dipole_fmu.packaging.codegen`).

    REGULAR: u1 = tanh r and the corrected (12) (r > 0, D != 0); BAND: u1 = tanh r and
    u2 = k (theta_d - theta); TURN: u1 = 0 and that u2; AT_GOAL: zero. The wrap of theta_d - theta
    has derivative 0 where it is continuous; at a switch the Jacobian is the new branch's.
    """
    xr, yr, th = generated_formulas.goal_frame(x, y, theta, g.x_goal, g.y_goal, g.theta_goal)
    if branch == REGULAR:
        j = generated_formulas.unicycle_regular_jacobian(xr, yr, th, g.k)
    elif branch in (BAND, TURN):
        j = generated_formulas.unicycle_turn_jacobian(xr, yr, th, g.k)
    else:
        j = (0.0,) * 6
    return rows_to_world(((0.0,) * 3 if branch == TURN else tuple(j[:3])) + tuple(j[3:]), g.theta_goal)


def output_jacobian(x, y, theta, g: UnicycleGains):
    """The exact partial derivatives of the output h and the denominator D: ``d(h, D)/d(x, y,
    theta)`` at a world pose, two rows of three (generated; r > 0)."""
    xr, yr, th = generated_formulas.goal_frame(x, y, theta, g.x_goal, g.y_goal, g.theta_goal)
    return rows_to_world(generated_formulas.unicycle_output_jacobian(xr, yr, th), g.theta_goal)


def rows_to_world(j, theta_goal):
    """Rows of d/d(goal-frame pose), flat, as rows of d/d(world pose): the goal frame's pose is a
    rotation of the world's, d(xr, yr, th)/d(x, y, theta) = [[c, s, 0], [-s, c, 0], [0, 0, 1]]."""
    c, s = math.cos(theta_goal), math.sin(theta_goal)
    rows = [j[i:i + 3] for i in range(0, len(j), 3)]
    return [[row[0] * c - row[1] * s, row[0] * s + row[1] * c, row[2]] for row in rows]


def switching_events(g: UnicycleGains, branch, q0):
    """The switches out of ``branch`` for the continuous-time closed loop: a list of (event function
    ``f(t, q)``, the direction in which its zero is crossed, the next branch as a function of the state).

    The band is entered where ``|D| = epsilon``, left where ``|D| = epsilon_exit``, the turn in place
    ends where the misalignment is ``align_tol``, and the goal is reached at ``r = r_stop``: the
    switches of :func:`next_branch` located exactly (``scipy.integrate.solve_ivp`` events).
    """

    def geometry(q):  # (r, phi, theta, h, D, misalignment, u1) in the goal frame
        return unicycle_geometry(*q, g)

    def abs_d(q):
        return abs(geometry(q)[4])

    def r(t, q):
        return geometry(q)[0] - g.r_stop

    def after_turn(q):  # the turn ends: the law decides between band and regular
        return BAND if abs_d(q) <= g.epsilon else REGULAR

    events = [(r, -1, lambda q: AT_GOAL)]
    if branch == REGULAR:
        events.append((lambda t, q: abs_d(q) - g.epsilon, -1, lambda q: BAND))
    elif branch == BAND:
        events.append((lambda t, q: abs_d(q) - g.epsilon_exit, +1, lambda q: REGULAR))
    elif branch == TURN:
        def misalignment(t, q):
            return abs(geometry(q)[5]) - g.align_tol
        events.append((misalignment, -1, after_turn))
    return events
