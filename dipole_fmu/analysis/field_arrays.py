"""Dipole and dipole-like fields as numpy array functions (Section III): eq. (5), eq. (8) in N
dimensions and flow lines (6) as point sets, for tests and figures.

Not bundled into the FMUs (they use :mod:`dipole_fmu.core.fields`, standard library only).
"""
from __future__ import annotations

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
