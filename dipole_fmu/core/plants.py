"""Plant kinematics (9) and (14), and their exact solutions under a held (zero-order-hold) input;
the differential-drive robot: (9) through two wheels with a speed limit.

Right-hand sides follow python-control's ``(t, x, u, params)`` convention, so they can be
handed to ``scipy.integrate.solve_ivp`` through a lambda.  The ``*_step`` functions advance the
state over one communication step with the input held constant; both are exact (no
integration error), which is what the plant FMUs do in ``doStep``.
"""
from __future__ import annotations


import math

from . import generated_formulas
from .problems import Problem, positive


def unicycle_rhs(t, x, u, params=None):
    """Unicycle kinematics (9): ``(cos theta u1, sin theta u1, u2)`` (generated, as the native FMUs' derivatives).

    Parameters
    ----------
    t : float
        Time (unused: the system is time invariant).
    x : sequence of float
        State (x, y, theta).
    u : sequence of float
        Inputs (u1, u2): forward speed and turn rate.
    params : None
        Unused, for the ``(t, x, u, params)`` convention.

    Returns
    -------
    list of float
    """
    return list(generated_formulas.unicycle_rhs(x[0], x[1], x[2], u[0], u[1]))


def unicycle_step(x, y, theta, u1, u2, dt):
    """Exact solution of (9) after ``dt`` with (u1, u2) held.

    The robot moves on a circular arc: with ``a = u2 dt / 2`` the chord has length
    ``u1 dt sin(a)/a`` (``1 - a^2/6`` near 0) and direction ``theta + a``; a straight line when
    u2 = 0.  Evaluated by the code generated from :mod:`dipole_fmu.packaging.codegen` (the native FMUs
    run the same graph in C).

    Returns
    -------
    (x, y, theta) : tuple of float
    """
    return generated_formulas.unicycle_step(x, y, theta, u1, u2, dt)


def brockett_rhs(t, x, u, params=None):
    """Brockett's nonholonomic integrator (14): ``(u1, u2, x1 u2 - x2 u1)`` (generated, as the native FMUs' derivatives).

    Parameters
    ----------
    t : float
        Time (unused).
    x : sequence of float
        State (x1, x2, x3).
    u : sequence of float
        Inputs (u1, u2).
    params : None
        Unused.

    Returns
    -------
    list of float
    """
    return list(generated_formulas.brockett_rhs(x[0], x[1], x[2], u[0], u[1]))


def unicycle_jacobian(x, u, params=None):
    """The exact partial derivatives of (9): ``d f / d (x, y, theta, u1, u2)`` at state ``x`` and
    input ``u``, three rows of five (generated: :mod:`dipole_fmu.packaging.codegen`)."""
    j = generated_formulas.unicycle_jacobian(*x, *u)
    return [list(j[i:i + 5]) for i in (0, 5, 10)]


def brockett_jacobian(x, u, params=None):
    """The exact partial derivatives of (14): ``d f / d (x1, x2, x3, u1, u2)``, three rows of five."""
    j = generated_formulas.brockett_jacobian(*x, *u)
    return [list(j[i:i + 5]) for i in (0, 5, 10)]


def brockett_step(x1, x2, x3, u1, u2, dt):
    """Exact solution of (14) after ``dt`` with (u1, u2) held.

    ``x1 + u1 t``, ``x2 + u2 t``; in ``dx3/dt = x1(t) u2 - x2(t) u1`` the terms in t cancel, so
    x3 is linear in time too.

    Returns
    -------
    (x1, x2, x3) : tuple of float
    """
    return generated_formulas.brockett_step(x1, x2, x3, u1, u2, dt)


#: ``saturation`` of the differential-drive plant: scale both wheels by one factor (the path kept),
#: or clip each wheel on its own (the curvature changes)
SCALE, CLIP = 0, 1


def differential_drive_applied(u1, u2, r, b, w_max, saturation):
    """What a differential-drive robot applies of a commanded (u1, u2) under its wheel-speed limit.

    The wheels turn at ``w_R, w_L = (u1 +- u2 b / 2) / r`` (rad/s; wheel radius r, axle length b).
    With ``s = min(1, w_max / max(|w_R|, |w_L|))`` (exactly 1.0 when no limit binds):
    ``SCALE`` applies ``v = s u1, omega = s u2`` (the same curvature: in continuous time the same
    path, traversed more slowly); ``CLIP`` clips each wheel to ``+-w_max`` on its own and applies the
    (v, omega) of the clipped wheels, ``v = r (w_R + w_L) / 2``, ``omega = r (w_R - w_L) / b`` (the
    curvature changes). The C of the native FMU (``fmu_src/native/differential_drive.c``) computes the
    same operations in the same order (tested equal).

    Returns
    -------
    (v, omega, s, w_R, w_L) : tuple of float
        The applied speeds, the factor s (in both modes: how far the limit binds, 1.0 where it does
        not) and the applied wheel speeds.
    """
    half_turn = u2 * b / 2.0
    w_r = (u1 + half_turn) / r
    w_l = (u1 - half_turn) / r
    largest = abs(w_l) if abs(w_l) > abs(w_r) else abs(w_r)
    s = 1.0 if largest <= w_max else w_max / largest
    if saturation == SCALE:
        return s * u1, s * u2, s, s * w_r, s * w_l
    w_r = w_r if w_r < w_max else w_max
    w_r = w_r if w_r > -w_max else -w_max
    w_l = w_l if w_l < w_max else w_max
    w_l = w_l if w_l > -w_max else -w_max
    return r * (w_r + w_l) / 2.0, r * (w_r - w_l) / b, s, w_r, w_l


def differential_drive_step(x, y, theta, u1, u2, r, b, w_max, saturation, dt):
    """The pose after ``dt``: the applied (v, omega) of :func:`differential_drive_applied` held over
    the step, the pose advanced by the exact arc of (9) (:func:`unicycle_step`).

    Returns
    -------
    (x, y, theta) : tuple of float
    """
    v, omega = differential_drive_applied(u1, u2, r, b, w_max, saturation)[:2]
    return unicycle_step(x, y, theta, v, omega, dt)


def differential_drive_rhs(t, x, u, params):
    """The continuous kinematics of the wheel-limited robot: (9) with the applied (v, omega).

    ``params``: r, b, w_max and saturation by name (the plant's parameters)."""
    v, omega = differential_drive_applied(u[0], u[1], params["r"], params["b"], params["w_max"],
                                          params["saturation"])[:2]
    return unicycle_rhs(t, x, (v, omega))


def differential_drive_applied_jacobian(u1, u2, r, b, w_max, saturation):
    """The exact partial derivatives of :func:`differential_drive_applied`: ``d(v, omega, s, w_R,
    w_L)/d(u1, u2)``, five rows of two, where it is differentiable (away from where the limit starts
    to bind, |w_R| = |w_L| while it binds, and a clipped wheel's limit). The C of the native FMU
    computes the same."""
    half = b / 2.0
    w_r, w_l = (u1 + u2 * half) / r, (u1 - u2 * half) / r
    d_wr, d_wl = (1.0 / r, half / r), (1.0 / r, -half / r)
    largest = abs(w_l) if abs(w_l) > abs(w_r) else abs(w_r)
    if largest <= w_max:
        s, d_s = 1.0, (0.0, 0.0)
    else:  # s = w_max / |w_i| of the larger wheel i
        w, d_w = (w_l, d_wl) if abs(w_l) > abs(w_r) else (w_r, d_wr)
        s = w_max / largest
        d_s = tuple(-w_max / (largest * largest) * math.copysign(1.0, w) * d for d in d_w)
    if saturation == SCALE:
        rows = [(s + u1 * d_s[0], u1 * d_s[1]), (u2 * d_s[0], s + u2 * d_s[1]), d_s,
                tuple(s * a + w_r * c for a, c in zip(d_wr, d_s)), tuple(s * a + w_l * c for a, c in zip(d_wl, d_s))]
    else:
        d_wr = d_wr if abs(w_r) < w_max else (0.0, 0.0)
        d_wl = d_wl if abs(w_l) < w_max else (0.0, 0.0)
        rows = [tuple(r * (a + c) / 2.0 for a, c in zip(d_wr, d_wl)), tuple(r * (a - c) / b for a, c in zip(d_wr, d_wl)),
                d_s, d_wr, d_wl]
    return [list(row) for row in rows]


def differential_drive_jacobian(x, u, params):
    """The exact partial derivatives of :func:`differential_drive_rhs`: ``d f / d (x, y, theta, u1,
    u2)``, three rows of five (the unicycle's at the applied speeds, chained with
    :func:`differential_drive_applied_jacobian`)."""
    args = (params["r"], params["b"], params["w_max"], params["saturation"])
    v, omega = differential_drive_applied(u[0], u[1], *args)[:2]
    rows = unicycle_jacobian(x, (v, omega))
    applied = differential_drive_applied_jacobian(u[0], u[1], *args)
    return [row[:3] + [row[3] * applied[0][j] + row[4] * applied[1][j] for j in range(2)] for row in rows]


def differential_drive_problems(r, b, w_max, saturation):
    """The problems of the differential drive's parameters (an empty list if they are valid): each
    finite and > 0, and none for which a step of a unit command (1 m/s, 1 rad/s) cannot be finite:
    its wheel speed ``(1 + b/2)/r`` must be finite (a tiny radius, a huge track width: inf, and the
    applied wheels ``s w = 0 inf`` NaN), and when the wheels are clipped their largest turn rate
    ``2 r w_max / b`` (a tiny track width: inf) too. The C checks the same, in the same words."""
    problems = positive("r", r) + positive("b", b) + positive("w_max", w_max)
    if saturation not in (SCALE, CLIP):
        problems.append(Problem(("saturation",), f"parameter saturation = {saturation!r} must be 0 (scale) or 1 (clip)"))
    if problems:
        return problems
    wheels = (1.0 + b / 2.0) / r
    if not math.isfinite(wheels):
        problems.append(Problem(("r", "b"), f"parameters r = {r!r}, b = {b!r}: a command of 1 m/s and 1 rad/s "
                                f"turns the wheels at (1 + b/2)/r = {wheels!r} rad/s, which must be finite"))
    turn = 2.0 * r * w_max / b
    if saturation == CLIP and not math.isfinite(turn):
        problems.append(Problem(("r", "b", "w_max"), f"parameters r = {r!r}, b = {b!r}, w_max = {w_max!r}: the "
                                f"clipped wheels turn the robot at up to 2*r*w_max/b = {turn!r} rad/s, which must "
                                "be finite"))
    return problems


def differential_drive_peak(extremes, parameters):
    """The largest wheel speed commanded over a run, from the extremes of the applied outputs:
    where the limit bound (s < 1), the command's largest wheel was ``w_max / s``; elsewhere the
    applied wheels are the commanded ones."""
    smallest = extremes["s"]["min"]
    applied = max(extremes["w_R"]["max_abs"], extremes["w_L"]["max_abs"])
    return max(applied, parameters["w_max"] / smallest) if smallest < 1.0 else applied
