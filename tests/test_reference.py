"""Co-simulation against the monolithic solve_ivp reference: first-order convergence."""
import math

import numpy as np
import pytest

from dipole_fmu.cosim.master import GaussSeidelMaster, JacobiMaster
from dipole_fmu.cosim.results import ResultWriter
from dipole_fmu.cosim.system import Component, Connection
from dipole_fmu.laws.brockett import BrockettGains
from dipole_fmu.laws.unicycle import UnicycleGains, dipole_output
from dipole_fmu.reference import closed_loop_reference

SYSTEMS = {
    "unicycle": ("DipoleUnicycleController", "UnicyclePlant", ("x", "y", "theta"), ("x0", "y0", "theta0"),
                 (0.1, 0.5, -math.pi / 2), UnicycleGains(k=1.0)),
    "brockett": ("DipoleBrockettController", "BrockettPlant", ("x1", "x2", "x3"), ("x1_0", "x2_0", "x3_0"),
                 (1.0, 1.0, 1.0), BrockettGains(k=3.0, k1=1.0)),
}
T = 3.0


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
    ref = closed_loop_reference(system, SYSTEMS[system][4], SYSTEMS[system][5], t)
    return np.max(np.abs(rows - ref))


def test_reference_is_exact_for_the_unicycle_output():
    ts = np.linspace(0, 5, 51)
    q = closed_loop_reference("unicycle", (0.1, 0.5, -math.pi / 2), UnicycleGains(k=1.0), ts)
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
