"""Independent monolithic reference: the closed loop in continuous time, by scipy's solve_ivp.

No FMU and no sampling: the control law is evaluated at every right-hand-side call.  The
switching laws' branch is held between events (solve_ivp event functions on the switching
conditions), so the reference switches exactly where the continuous-time law would.
"""
from __future__ import annotations


import numpy as np
from scipy.integrate import solve_ivp

from ..core import brockett, unicycle
from ..core.plants import brockett_rhs, unicycle_rhs


def _unicycle_events(g, branch, q0):
    """(event function, direction, next branch) for the switches out of ``branch``."""

    def geometry(q):  # (r, phi, theta, h, D, misalignment, u1) in the goal frame
        return unicycle.unicycle_geometry(*q, g)

    def abs_d(q):
        return abs(geometry(q)[4])

    def r(t, q):
        return geometry(q)[0] - g.r_stop

    def after_turn(q):  # the turn ends: the law decides between band and regular
        return unicycle.BAND if abs_d(q) <= g.epsilon else unicycle.REGULAR

    events = [(r, -1, lambda q: unicycle.AT_GOAL)]
    if branch == unicycle.REGULAR:
        events.append((lambda t, q: abs_d(q) - g.epsilon, -1, lambda q: unicycle.BAND))
    elif branch == unicycle.BAND:
        events.append((lambda t, q: abs_d(q) - g.epsilon_exit, +1, lambda q: unicycle.REGULAR))
    elif branch == unicycle.TURN:
        def misalignment(t, q):
            return abs(geometry(q)[5]) - g.align_tol
        events.append((misalignment, -1, after_turn))
    return events


def _brockett_events(g, branch, q0):
    if branch == brockett.PUSH_OFF and q0[0] == 0.0 and q0[2] == 0.0:
        return []  # x1 = x3 = 0 is invariant under push-off (u1 = 0, dx3/dt = 0): it never ends
    if branch == brockett.PUSH_OFF:
        # push-off holds while |x1| <= band and |x3| >= band |x1|: one function, >= 0 inside
        def inside(t, x):
            return min(g.band - abs(x[0]), abs(x[2]) - g.band * abs(x[0]))
        return [(inside, -1, lambda x: brockett.REGULAR)]
    return []


SYSTEMS = {
    "unicycle": (unicycle.unicycle_law, unicycle_rhs, _unicycle_events, unicycle.AT_GOAL),
    "brockett": (brockett.brockett_law, brockett_rhs, _brockett_events, None),
}


def closed_loop_reference(system, x0, gains, t_eval, rtol=1e-10, atol=1e-12):
    """The states of :func:`closed_loop_solution` (the continuous-time closed loop).

    Returns
    -------
    numpy.ndarray, shape (len(t_eval), 3)
    """
    return closed_loop_solution(system, x0, gains, t_eval, rtol, atol)[0]


def reference_inputs(system, states, branches, gains):
    """The inputs (u1, u2) along a reference: the law at each state with its branch held.

    Returns
    -------
    numpy.ndarray, shape (len(states), 2)
    """
    law = SYSTEMS[system][0]
    return np.array([law(*q, gains, int(b), hold=True)[:2] for q, b in zip(states, branches)], dtype=float)


def closed_loop_solution(system, x0, gains, t_eval, rtol=1e-10, atol=1e-12):
    """Integrate the continuous-time closed loop.

    The branch is held between switching events (the law is evaluated with ``hold=True``);
    at an event the next branch follows from which switching condition was met.

    Parameters
    ----------
    system : str
        ``"unicycle"`` (law (12)/(13), plant (9)) or ``"brockett"`` (law (17), plant (14)).
    x0 : sequence of float
        Initial plant state.
    gains : UnicycleGains or BrockettGains
    t_eval : array_like
        Increasing times at which to return the state (the first is the start time).

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        The states, shape (len(t_eval), 3), and the branch active at each time.
    """
    law, rhs_plant, events_for, stopped = SYSTEMS[system]
    t_eval = np.asarray(t_eval, dtype=float)
    out = np.empty((len(t_eval), 3))
    branches = np.empty(len(t_eval), dtype=int)
    t, q = float(t_eval[0]), np.array(x0, dtype=float)
    branch = law(*q, gains).branch
    i = 0
    for _ in range(10_000):  # segments; a run with more switches than this is not a reference
        if branch == stopped:  # at the goal the robot does not move
            out[i:] = q
            branches[i:] = branch
            return out, branches
        b = branch

        def rhs(s, x):
            return rhs_plant(s, x, law(*x, gains, b, hold=True)[:2])

        specs = events_for(gains, b, q)
        events = []
        for fn, direction, _ in specs:
            fn.terminal, fn.direction = True, direction
            events.append(fn)
        todo = t_eval[i:]
        todo = todo[todo >= t]
        sol = solve_ivp(rhs, (t, float(t_eval[-1])), q, t_eval=todo, events=events or None,
                        rtol=rtol, atol=atol, method="DOP853")
        y = np.asarray(sol.y, dtype=float).reshape(3, -1)
        out[i:i + y.shape[1]] = y.T
        branches[i:i + y.shape[1]] = b
        i += y.shape[1]
        if sol.status == 0:
            return out, branches
        if sol.status != 1:
            raise RuntimeError(f"solve_ivp failed: {sol.message}")
        k = min((j for j, te in enumerate(sol.t_events) if len(te)), key=lambda j: sol.t_events[j][0])
        t = float(sol.t_events[k][0])
        q = np.array(sol.y_events[k][0], dtype=float)
        branch = specs[k][2](q)
        if i >= len(t_eval):
            return out, branches
    raise RuntimeError("closed_loop_reference: too many branch switches")
