"""Independent monolithic reference: the closed loop in continuous time, by scipy's solve_ivp.

No FMU and no sampling: the control law is evaluated at every right-hand-side call.  The
switching laws' branch is held between events (solve_ivp event functions on the switching
conditions), so the reference switches exactly where the continuous-time law would.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp

from .fields import point_dipole_heading
from .laws import brockett, unicycle
from .laws.common import wrap_angle
from .plants import brockett_rhs, unicycle_rhs


def _unicycle_events(g, branch):
    def local(q):
        return unicycle.to_goal_frame(*q, g.x_goal, g.y_goal, g.theta_goal)

    def d(t, q):
        return unicycle.dipole_denominator(*local(q))

    def r(t, q):
        xr, yr, _ = local(q)
        return math.hypot(xr, yr) - g.r_stop

    def misalignment(t, q):
        xr, yr, th = local(q)
        return abs(wrap_angle(point_dipole_heading(xr, yr) - th)) - g.align_tol

    events = [r]
    if branch == unicycle.REGULAR:
        events.append(lambda t, q: abs(d(t, q)) - g.epsilon)
    elif branch == unicycle.BAND:
        events.append(lambda t, q: abs(d(t, q)) - g.epsilon_exit)
    elif branch == unicycle.TURN:
        events.append(misalignment)
    return events


def _brockett_events(g, branch):
    if branch == brockett.PUSH_OFF:
        return [lambda t, x: abs(x[0]) - g.band, lambda t, x: abs(x[2]) - g.band * abs(x[0])]
    return []


SYSTEMS = {
    "unicycle": (unicycle.unicycle_law, unicycle_rhs, _unicycle_events, unicycle.AT_GOAL),
    "brockett": (brockett.brockett_law, brockett_rhs, _brockett_events, None),
}


def closed_loop_reference(system, x0, gains, t_eval, rtol=1e-10, atol=1e-12):
    """Integrate the continuous-time closed loop.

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
    numpy.ndarray, shape (len(t_eval), 3)
    """
    law, rhs_plant, events_for, stopped = SYSTEMS[system]
    t_eval = np.asarray(t_eval, dtype=float)
    out = np.empty((len(t_eval), 3))
    t, q, branch = float(t_eval[0]), np.array(x0, dtype=float), -1
    i = 0
    while i < len(t_eval):
        branch = law(*q, gains, branch).branch
        if branch == stopped:  # at the goal the robot does not move
            out[i:] = q
            break
        b = branch

        def rhs(s, x):
            c = law(*x, gains, b)
            return rhs_plant(s, x, c[:2])

        events = events_for(gains, b)
        for e in events:
            e.terminal = True
        todo = t_eval[i:]
        sol = solve_ivp(rhs, (t, float(todo[-1])), q, t_eval=todo, events=events or None,
                        rtol=rtol, atol=atol, method="DOP853")
        n = sol.y.shape[1]
        out[i:i + n] = sol.y.T
        i += n
        if sol.status == 1:  # an event: continue from it with the next branch
            te = [ev for ev in sol.t_events if len(ev)]
            t = float(min(ev[0] for ev in te))
            q = sol.y_events[[k for k, ev in enumerate(sol.t_events) if len(ev) and ev[0] == t][0]][0]
            q = np.array(q)
            # step just past the switching surface so that the law's own test agrees
            q = q + 1e-12 * np.array(rhs(t, q))
        elif sol.status != 0:
            raise RuntimeError(f"solve_ivp failed: {sol.message}")
        else:
            break
    return out
