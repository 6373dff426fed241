"""Plant kinematics (9) and (14), and their exact solutions under a held (zero-order-hold) input.

Right-hand sides follow python-control's ``(t, x, u, params)`` convention, so they can be
handed to ``scipy.integrate.solve_ivp`` through a lambda.  The ``*_step`` functions advance the
state over one communication step with the input held constant; both are exact (no
integration error), which is what the plant FMUs do in ``doStep``.
"""
from __future__ import annotations

import math

from . import generated_formulas


def unicycle_rhs(t, x, u, params=None):
    """Unicycle kinematics (9): ``(cos theta u1, sin theta u1, u2)``.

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
    theta = x[2]
    return [math.cos(theta) * u[0], math.sin(theta) * u[0], u[1]]


def unicycle_step(x, y, theta, u1, u2, dt):
    """Exact solution of (9) after ``dt`` with (u1, u2) held.

    The robot moves on a circular arc: with ``a = u2 dt / 2`` the chord has length
    ``u1 dt sin(a)/a`` (``1 - a^2/6`` near 0) and direction ``theta + a``; a straight line when
    u2 = 0.  Evaluated by the code generated from :mod:`dipole_fmu.build.codegen` (the native FMUs
    run the same graph in C).

    Returns
    -------
    (x, y, theta) : tuple of float
    """
    return generated_formulas.unicycle_step(x, y, theta, u1, u2, dt)


def brockett_rhs(t, x, u, params=None):
    """Brockett's nonholonomic integrator (14): ``(u1, u2, x1 u2 - x2 u1)``.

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
    return [u[0], u[1], x[0] * u[1] - x[1] * u[0]]


def brockett_step(x1, x2, x3, u1, u2, dt):
    """Exact solution of (14) after ``dt`` with (u1, u2) held.

    ``x1 + u1 t``, ``x2 + u2 t``; in ``dx3/dt = x1(t) u2 - x2(t) u1`` the terms in t cancel, so
    x3 is linear in time too.

    Returns
    -------
    (x1, x2, x3) : tuple of float
    """
    return generated_formulas.brockett_step(x1, x2, x3, u1, u2, dt)
