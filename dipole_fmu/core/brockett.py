"""Dipole-field switching law (17) for Brockett's nonholonomic integrator (14).

Derivation (Section IV.B)
-------------------------
With the simplified field ``F = (x1^2, x1 x2, x1 x3)`` the constraint (16) gives the output
``h = x1 x3``.  Along (14), ``dh/dt = u1 x3 + x1 (x1 u2 - x2 u1)``; requiring ``dh/dt = -k h`` gives
the printed (17b), ``u2 = -k x3/x1 - (x3 - x2 x1) u1 / x1^2`` (no typo there).  With
``u1 = -k1 x1`` (17a) it simplifies to

    u2 = -(k - k1) x3/x1 - k1 x2,

which we evaluate instead: it is algebraically identical (tested) and avoids ``x1^2``.

Closed loop of the regular branch, closed form (tested)
-------------------------------------------------------
``x1(t) = x1(0) e^{-k1 t}``, ``x3(t) = x3(0) e^{-(k - k1) t}``, so ``x3/x1 = c e^{-(k - 2 k1) t}``
with ``c = x3(0)/x1(0)``, and ``dx2/dt = -k1 x2 - (k - k1) c e^{-(k - 2 k1) t}``
(:func:`regular_closed_loop`).

Gains: when does everything converge with bounded inputs?
---------------------------------------------------------
``k1 > 0`` (x1 -> 0) and ``k > k1`` (x3 -> 0) are not enough: ``x3/x1`` and hence u2 and x2 grow
like ``e^{(2 k1 - k) t}`` unless **k > 2 k1** (at ``k = 2 k1``, x2 tends to ``-x3(0)/x1(0)``, not 0).
The paper's caption (``k1 < k``) is therefore too weak; we require ``k > 2 k1``.  The x1 = 0
branch needs ``k2, k3 > 0``.

The x1 = 0 branch as a latched band
-----------------------------------
The printed switch on ``x1 = 0`` is replaced by a band: the push-off branch
``(u1, u2) = (-k3 x3, -k2 x2)`` is used where ``|x1| <= band`` and ``|x3| >= band |x1|`` (the regular
u2 would be large there; at x1 = 0 it is undefined).  Once entered it is latched until the
state leaves that set (``|x1|`` has reached the band, or x3 has become negligible); the regular
branch is then latched: its own closed loop keeps ``x1(t) = x1(0) e^{-k1 t} != 0``, so it never
needs the band again (it falls back to push-off only if x1 is driven to exactly 0 from outside,
or so close to it that x3/x1 overflows).
A band that is not latched chatters at its edge, since the regular branch drives ``|x1|`` back
into it.  On entering the regular branch ``|u2| <= (k - k1) max(|x3|/band, band) + k1 |x2|``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import NamedTuple

from . import generated_formulas
from .problems import Problem, positive, raise_problems

#: Branch numbers, as exported by the controller FMU's ``branch`` output.
REGULAR, PUSH_OFF = 0, 1
UNSET = -1
BRANCH_NAMES = {REGULAR: "regular (17, x1 != 0)", PUSH_OFF: "push-off (17, x1 = 0)"}


@dataclass
class BrockettGains:
    """Gains of law (17).

    Attributes
    ----------
    k : float
        Decay rate of h = x1 x3 (1/s); must exceed 2 k1.
    k1 : float
        Decay rate of x1 (1/s), > 0.
    k2, k3 : float
        Gains of the x1 = 0 branch, > 0 (1/s and 1/(m s)).
    band : float
        Half-width (m) of the band around x1 = 0 that replaces the exact test, > 0.
    """

    k: float = 3.0
    k1: float = 1.0
    k2: float = 1.0
    k3: float = 1.0
    band: float = 1e-2


BROCKETT_GAIN_NAMES = tuple(f.name for f in fields(BrockettGains))


def brockett_gain_problems(g: BrockettGains):
    """Readable problems with a gain set (an empty list if the closed loop converges).

    Returns
    -------
    list of Problem
        Readable strings; each names the parameters it involves (``Problem.names``).
    """
    problems = []
    for name in BROCKETT_GAIN_NAMES:
        problems += positive(name, getattr(g, name))
    if not problems and not g.k > 2.0 * g.k1:
        problems.append(Problem(
            ("k", "k1"), f"parameters k = {g.k!r}, k1 = {g.k1!r}: k must be > 2*k1, otherwise x3/x1, u2 "
            "and x2 grow like exp((2*k1 - k) t)"))
    return problems


def check_brockett_gains(g: BrockettGains):
    """Raise :class:`~dipole_fmu.core.problems.ParameterError` naming each bad gain."""
    raise_problems("DipoleBrockettController", brockett_gain_problems(g))


def needs_push_off(x1, x3, band):
    """Whether the state lies in the band where the regular branch is not used."""
    return abs(x1) <= band and abs(x3) >= band * abs(x1)


def next_branch(branch, x1, x3, band):
    """Branch transition with latching (see the module notes).

    Returns
    -------
    int
        REGULAR or PUSH_OFF.
    """
    if branch == REGULAR:
        # x1 != 0 along the regular closed loop; only an outside x1 = 0 (or x3/x1 overflowing) ends it
        return REGULAR if x1 != 0.0 and math.isfinite(x3 / x1) else PUSH_OFF
    return PUSH_OFF if needs_push_off(x1, x3, band) else REGULAR


class BrockettCommand(NamedTuple):
    """Result of :func:`brockett_law`."""

    u1: float
    u2: float
    h: float
    branch: int


def brockett_law(x1, x2, x3, g: BrockettGains, branch=UNSET, hold=False):
    """Switching law (17) with the latched band for x1 = 0.

    Parameters
    ----------
    x1, x2, x3 : float
        State of (14).
    g : BrockettGains
    branch : int
        Branch latched by the previous evaluation (``UNSET`` at the start).
    hold : bool
        Keep ``branch`` as given (for the continuous-time reference, which locates the
        switches with events).

    Returns
    -------
    BrockettCommand
    """
    if not hold:
        branch = next_branch(branch, x1, x3, g.band)
    # the formulas come from dipole_fmu.packaging.codegen (the native FMUs run the same graph in C); each
    # product saturates at the largest double instead of overflowing, and so does each sum
    if branch == REGULAR:
        u1, u2, h = generated_formulas.brockett_regular(x1, x2, x3, g.k, g.k1)
    else:
        u1, u2, h = generated_formulas.brockett_push_off(x1, x2, x3, g.k2, g.k3)
    return BrockettCommand(u1, u2, h, branch)


def law_jacobian(x1, x2, x3, g: BrockettGains, branch):
    """The exact partial derivatives of law (17) on ``branch`` (held): ``d(u1, u2)/d(x1, x2, x3)``
    as two rows of three (generated from the same formulas, :mod:`dipole_fmu.packaging.codegen`;
    REGULAR needs x1 != 0)."""
    if branch == REGULAR:
        j = generated_formulas.brockett_regular_jacobian(x1, x2, x3, g.k, g.k1)
    else:
        j = generated_formulas.brockett_push_off_jacobian(x1, x2, x3, g.k2, g.k3)
    return [list(j[:3]), list(j[3:])]


def switching_events(g: BrockettGains, branch, q0):
    """The switches out of ``branch`` for the continuous-time closed loop (see
    :func:`dipole_fmu.core.unicycle.switching_events`): push-off ends where the band is left."""
    if branch == PUSH_OFF and q0[0] == 0.0 and q0[2] == 0.0:
        return []  # x1 = x3 = 0 is invariant under push-off (u1 = 0, dx3/dt = 0): it never ends
    if branch == PUSH_OFF:
        # push-off holds while |x1| <= band and |x3| >= band |x1|: one function, >= 0 inside
        def inside(t, x):
            return min(g.band - abs(x[0]), abs(x[2]) - g.band * abs(x[0]))
        return [(inside, -1, lambda x: REGULAR)]
    return []


def regular_closed_loop(t, x0, g: BrockettGains):
    """Closed-form solution of (14) under the regular branch of (17), x1(0) != 0.

    Parameters
    ----------
    t : float
        Time since the start (s).
    x0 : tuple of float
        Initial state (x1, x2, x3), x1 != 0.
    g : BrockettGains

    Returns
    -------
    (x1, x2, x3) : tuple of float
    """
    x10, x20, x30 = x0
    c = x30 / x10
    a = g.k - 2.0 * g.k1  # decay rate of x3/x1
    x1 = x10 * math.exp(-g.k1 * t)
    x3 = x30 * math.exp(-(g.k - g.k1) * t)
    # dx2/dt = -k1 x2 - (k - k1) c e^{-a t}; variation of constants with rate difference b = k1 - a
    b = g.k1 - a
    if abs(b) * max(t, 1.0) < 1e-12:
        integral = t
    else:
        integral = math.expm1(b * t) / b
    x2 = math.exp(-g.k1 * t) * (x20 - (g.k - g.k1) * c * integral)
    return x1, x2, x3
