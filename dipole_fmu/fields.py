"""Dipole and dipole-like vector fields (Panagou, Tanner, Kyriakopoulos, Section III and IV).

Everything here is a plain function of the configuration; the control laws in
:mod:`dipole_fmu.laws` build on :func:`point_dipole_field`.

This module is bundled into the FMUs: it imports only the standard library and numpy, and
refers to the rest of the package by relative imports only.
"""
from __future__ import annotations

import math

import numpy as np


def point_dipole_polar(r, theta, p=1.0):
    """Radial and polar components of the point-dipole field, eq. (5).

    The physical constant 1/(4 pi eps0) is dropped (it only scales the field).

    Parameters
    ----------
    r, theta : float or array_like
        Polar coordinates of the point (theta measured from the dipole moment).
    p : float
        Magnitude of the dipole moment.

    Returns
    -------
    (E_r, E_theta) : tuple of float or ndarray
    """
    r = np.asarray(r, dtype=float)
    theta = np.asarray(theta, dtype=float)
    return 2.0 * p * np.cos(theta) / r**3, p * np.sin(theta) / r**3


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
    phi = math.atan2(y, x)
    c, s = math.cos(phi), math.sin(phi)
    return 2.0 * c * c - s * s, 3.0 * s * c


def point_dipole_heading(x, y):
    """Direction ``theta_d = atan2(F_y, F_x)`` of the planar dipole field, used by (13)."""
    fx, fy = point_dipole_field(x, y)
    return math.atan2(fy, fx)


def dipole_like_field(q, p, lam=1.0):
    """N-dimensional dipole-like field, eq. (8).

    ``F(q) = lam (p.q) q - p + p exp(-|q|^2)``; the first two terms are F_1 (the flow-line
    shape of the point dipole), the last is F_2 (a smooth stand-in for the Dirac term of (7)),
    so that ``F(0) = 0``.

    Parameters
    ----------
    q : array_like, shape (N,) or (M, N)
        Point(s) in R^N; a 2-D array is a batch of M points.
    p : array_like, shape (N,)
        Dipole moment.
    lam : float
        The constant lambda > 0. In the plane of p and q the flow lines obey
        ``dr/(r dphi) = g(r) cot(phi)`` with ``g(0) = lam - 1``, so lam > 1 is needed for
        them to reach the origin along p (lam = 3 matches the point dipole near 0).

    Returns
    -------
    ndarray, same shape as q
    """
    q = np.asarray(q, dtype=float)
    p = np.asarray(p, dtype=float)
    if q.shape[-1] != p.shape[-1]:
        raise ValueError(f"q has dimension {q.shape[-1]} but the moment p has dimension {p.shape[-1]}")
    if not lam > 0:
        raise ValueError(f"lambda must be > 0, got {lam}")
    pq = np.expand_dims(q @ p, -1)
    sq = np.expand_dims(np.einsum("...i,...i->...", q, q), -1)
    return lam * pq * q - p + p * np.exp(-sq)


def brockett_field(x1, x2, x3):
    """Field (8) for the Brockett integrator, ``p = e1``, ``lam = 1`` (Section IV.B).

    Returns
    -------
    (F_x1, F_x2, F_x3) : tuple of float
        ``(x1^2 - 1 + exp(-|q|^2), x1 x2, x1 x3)``.
    """
    e = math.exp(-(x1 * x1 + x2 * x2 + x3 * x3))
    return x1 * x1 - 1.0 + e, x1 * x2, x1 * x3


def flow_line(R, phi, phi1=0.0):
    """Point-dipole flow line ``r = R sin^2(phi - phi1)`` from (6), as Cartesian points.

    Parameters
    ----------
    R : float
        Constant that labels the flow line (its largest distance from the origin).
    phi : array_like
        Polar angles at which to evaluate the line.
    phi1 : float
        Direction of the dipole moment.

    Returns
    -------
    (x, y) : tuple of ndarray
    """
    phi = np.asarray(phi, dtype=float)
    r = R * np.sin(phi - phi1) ** 2
    return r * np.cos(phi), r * np.sin(phi)


def flow_line_constant(x, y):
    """The constant ``R = r / sin^2 phi`` of the point-dipole flow line through (x, y).

    Returns ``inf`` on the dipole axis (y = 0), whose flow line is the axis itself.
    """
    r2 = x * x + y * y
    if y == 0.0:
        return math.inf
    return r2 ** 1.5 / (y * y)
