"""Dipole and dipole-like vector fields (Panagou, Tanner, Kyriakopoulos, Section III and IV).

Everything here is a plain function of the configuration; the control laws in
:mod:`dipole_fmu.core` laws build on :func:`point_dipole_field`.  The array forms (eq. 5, eq. 8 in
N dimensions, flow lines as point sets) are in :mod:`dipole_fmu.analysis.field_arrays`.

This module is bundled into the FMUs: standard library only.
"""
from __future__ import annotations

import math

from . import generated_formulas


def point_dipole_field(x, y):
    """Planar point-dipole field direction of Section IV.A, moment p along +x.

    ``F_x = 2 cos^2 phi - sin^2 phi``, ``F_y = 3 sin phi cos phi`` with ``phi = atan2(y, x)``.
    This is (7) with the ``p / (4 pi eps0 r^3)`` factor dropped: ``3 (p.r^) r^ - p`` for ``p = x^``.
    Its magnitude is ``|F| = sqrt(1 + 3 cos^2 phi)``, in [1, 2]; it is never zero, but it is
    undefined at the origin, where this function uses ``phi = atan2(0, 0) = 0``.

    Parameters
    ----------
    x, y : float
        Position in the dipole's frame.

    Returns
    -------
    (F_x, F_y) : tuple of float
    """
    return generated_formulas.point_dipole_field(x, y)


def point_dipole_heading(x, y):
    """Direction ``theta_d = atan2(F_y, F_x)`` of the planar dipole field, used by (13)."""
    fx, fy = point_dipole_field(x, y)
    return math.atan2(fy, fx)


def brockett_field(x1, x2, x3):
    """Field (8) for the Brockett integrator, ``p = e1``, ``lam = 1`` (Section IV.B).

    Returns
    -------
    (F_x1, F_x2, F_x3) : tuple of float
        ``(x1^2 - 1 + exp(-|q|^2), x1 x2, x1 x3)``.
    """
    e = math.exp(-(x1 * x1 + x2 * x2 + x3 * x3))
    return x1 * x1 - 1.0 + e, x1 * x2, x1 * x3


def flow_line_constant(x, y):
    """The constant ``R = r / sin^2 phi`` of the point-dipole flow line through (x, y).

    Returns ``inf`` on the dipole axis (y = 0), whose flow line is the axis itself.
    """
    r2 = x * x + y * y
    if y == 0.0:
        return math.inf
    return r2 ** 1.5 / (y * y)
