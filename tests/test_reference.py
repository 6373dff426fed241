"""Co-simulation against the monolithic solve_ivp reference: first-order convergence."""
import math

import numpy as np
import pytest

from dipole_fmu.sim.master import GaussSeidelMaster, JacobiMaster
from dipole_fmu.sim.results import ResultWriter
from dipole_fmu.sim.system import Component, Connection
from dipole_fmu.core.brockett import BrockettGains
from dipole_fmu.core.unicycle import UnicycleGains, dipole_output
from dipole_fmu.analysis.reference import closed_loop_reference

SYSTEMS = {
    "unicycle": ("DipoleUnicycleController", "UnicyclePlant", ("x", "y", "theta"), ("x0", "y0", "theta0"),
                 (0.1, 0.5, -math.pi / 2), UnicycleGains(k=1.0)),
    "brockett": ("DipoleBrockettController", "BrockettPlant", ("x1", "x2", "x3"), ("x1_0", "x2_0", "x3_0"),
                 (1.0, 1.0, 1.0), BrockettGains(k=3.0, k1=1.0)),
}
T = 3.0
#: the controller and plant of each system
PAIR = {system: spec[:2] for system, spec in SYSTEMS.items()}


def _cosim(fmu, system, master, h, T=T):
    ctrl, plant, states, inits, x0, gains = SYSTEMS[system]
    params = {n: getattr(gains, n) for n in ("k", "k1") if hasattr(gains, n)}
    comps = [Component("controller", fmu(ctrl), params), Component("plant", fmu(plant), dict(zip(inits, x0)))]
    conns = [Connection("plant", v, "controller", v) for v in states]
    conns += [Connection("controller", v, "plant", v) for v in ("u1", "u2")]
    rec = [("plant", v) for v in states]
    w = ResultWriter(None, [f"plant.{v}" for v in states])
    master(comps, conns, h, T, record=rec).run(w)
    return np.array(w.times), np.array(w.rows)


def _error(fmu, system, master, h, T=T):
    t, rows = _cosim(fmu, system, master, h, T)
    ref = closed_loop_reference(*PAIR[system], SYSTEMS[system][4], SYSTEMS[system][5], t)
    return np.max(np.abs(rows - ref))


def test_reference_is_exact_for_the_unicycle_output():
    ts = np.linspace(0, 5, 51)
    q = closed_loop_reference(*PAIR["unicycle"], (0.1, 0.5, -math.pi / 2), UnicycleGains(k=1.0), ts)
    h = np.array([dipole_output(*row) for row in q])
    assert np.allclose(h, dipole_output(0.1, 0.5, -math.pi / 2) * np.exp(-ts), atol=1e-8)


@pytest.mark.parametrize("system", list(SYSTEMS))
@pytest.mark.parametrize("master", [GaussSeidelMaster, JacobiMaster])
def test_cosimulation_converges_to_the_reference_with_order_one(fmu, system, master):
    steps = [2e-2, 1e-2, 5e-3, 2.5e-3]
    errors = [_error(fmu, system, master, h) for h in steps]
    orders = [math.log(errors[i] / errors[i + 1]) / math.log(2) for i in range(len(steps) - 1)]
    print(system, master.algorithm, errors, orders)
    assert all(0.85 < p < 1.15 for p in orders), (errors, orders)


@pytest.mark.parametrize("system,master,tol", [
    ("unicycle", GaussSeidelMaster, 2e-3), ("unicycle", JacobiMaster, 5e-3),
    ("brockett", GaussSeidelMaster, 2e-3), ("brockett", JacobiMaster, 6e-3),
])
def test_trajectory_at_h_1e_3_stays_within_tolerance(fmu, system, master, tol):
    # the whole run: the fig3 robot reaches its goal (1e-3) at t = 6.8 s, fig7 at 12.4 s
    assert _error(fmu, system, master, 1e-3, T=14.0) < tol


def _sampled_loop(system, x0, gains, h, T):
    """Gauss-Seidel zero-order-hold loop of the library (what the FMUs do), sampled at h."""
    from dipole_fmu.core.brockett import brockett_law
    from dipole_fmu.core.unicycle import unicycle_law
    from dipole_fmu.core.plants import brockett_step, unicycle_step
    q, b, memory, out = tuple(x0), -1, {}, [tuple(x0)]
    for _ in range(int(round(T / h))):
        if system == "unicycle":
            c = unicycle_law(*q, gains, b, **memory)
            memory = {"previous_d": c.d}
            q = unicycle_step(*q, c.u1, c.u2, h)
        else:
            c = brockett_law(*q, gains, b)
            q = brockett_step(*q, c.u1, c.u2, h)
        b = c.branch
        out.append(q)
    return np.arange(len(out)) * h, np.array(out)


SWITCHING = {
    # turn in place, then the regular branch (exact-heading mode to a goal pose)
    "goal_pose": ("unicycle", (-1.0, 1.0, 0.0),
                  UnicycleGains(k=1.0, heading_mode=1, x_goal=1.0, y_goal=-0.5, theta_goal=math.pi / 2)),
    # the band branch entered and left (small k near the +x axis)
    "band": ("unicycle", (1.0, 0.3, math.pi / 2), UnicycleGains(k=0.2, epsilon=1e-2)),
    # push-off from x1 = 0, then the regular branch
    "x1_zero": ("brockett", (0.0, 1.0, 1.0), BrockettGains(k=3.0, k1=1.0, band=0.05)),
}


@pytest.mark.parametrize("case", list(SWITCHING))
def test_reference_through_branch_switches_agrees_with_the_sampled_loop(case):
    system, x0, gains = SWITCHING[case]
    T = 6.0
    errors = []
    for h in (1e-3, 1e-4):
        t, q = _sampled_loop(system, x0, gains, h, T)
        ref = closed_loop_reference(*PAIR[system], x0, gains, t)
        assert np.all(np.isfinite(ref))
        errors.append(np.max(np.abs(q - ref)))
    print(case, errors)
    assert errors[1] < errors[0]
    # measured: goal_pose 1.6e-3 -> 1.4e-4 (first order); band 0.15 -> 0.054 and x1_zero 0.059 -> 0.0027
    # (the sampled switch lands up to one step past the surface, and the loop is sensitive there)
    assert errors[1] < {"goal_pose": 5e-4, "band": 0.1, "x1_zero": 1e-2}[case]


@pytest.mark.parametrize("x0", [(0.0, 0.0, 1.0), (1e-4, 1.0, -1.0), (0.0, 1.0, 0.0), (0.0, -0.5, 2.0)])
def test_reference_from_the_x1_band_converges(x0):
    ref = closed_loop_reference(*PAIR["brockett"], x0, BrockettGains(k=3.0, k1=1.0, band=0.05), np.linspace(0, 30, 31))
    assert np.all(np.isfinite(ref)) and np.linalg.norm(ref[-1]) < 1e-6


@pytest.mark.parametrize("master,tol", [(GaussSeidelMaster, 1e-3), (JacobiMaster, 5e-3)])
def test_band_at_the_start_is_latched_by_both_masters(fmu, master, tol):
    # D(q0) = 0: the band branch is chosen at t0 and must hold over the first steps under both
    # masters (the memory rule). Measured at h = 1e-3: 5.9e-4 (Gauss-Seidel), 3.4e-3 (Jacobi)
    # against the reference, max |u2| 4.57; Gauss-Seidel without the rule: 0.96 and 637.
    x0, gains, T = (0.0, 1.0, math.pi / 2), UnicycleGains(k=1.0), 10.0
    comps = [Component("controller", fmu("DipoleUnicycleController"), {"k": gains.k}),
             Component("plant", fmu("UnicyclePlant"), dict(zip(("x0", "y0", "theta0"), x0)))]
    conns = [Connection("plant", v, "controller", v) for v in ("x", "y", "theta")]
    conns += [Connection("controller", v, "plant", v) for v in ("u1", "u2")]
    rec = [("plant", "x"), ("plant", "y"), ("plant", "theta"), ("controller", "u2"), ("controller", "branch")]
    w = ResultWriter(None, [f"{a}.{b}" for a, b in rec])
    master(comps, conns, 1e-3, T, record=rec).run(w)
    t, rows = np.array(w.times), np.array(w.rows)
    ref = closed_loop_reference(*PAIR["unicycle"], x0, gains, t)
    assert np.max(np.abs(rows[:, :3] - ref)) < tol
    assert np.max(np.abs(rows[:, 3])) < 5.0
    switches = t[np.flatnonzero(np.diff(rows[:, 4])) + 1]
    assert rows[0, 4] == 1 and len(switches) == 1 and 0.2 < switches[0] < 0.27  # band, then regular
