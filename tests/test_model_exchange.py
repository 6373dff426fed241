"""Model Exchange of the native FMUs: each plant and controller under fmpy's CVode, the continuous
master against the continuous reference, and the calls of the interface."""
import ctypes
import math
import subprocess

import numpy as np
import pytest
from conftest import fmu_path
from fmpy import simulate_fmu

from dipole_fmu.analysis.loops import find_loops
from dipole_fmu.analysis.reference import closed_loop_solution
from dipole_fmu.core import brockett, polar, unicycle
from dipole_fmu.core.plants import brockett_step, differential_drive_step, unicycle_step
from dipole_fmu.scenario import SCENARIO_DIR
from dipole_fmu.sim.instance import MODEL_EXCHANGE, FmuInstance
from dipole_fmu.testing.run import run_cosim

SHIPPED = sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))
#: held inputs, one (u1, u2) per second: the wheel plant's limit (20 rad/s, r = 0.05, b = 0.3) binds
#: in the first and the last
SEGMENTS = ((1.5, 2.0), (-0.3, 1.0), (0.8, -0.6), (0.6, -6.0))
PLANTS = {
    "UnicyclePlant": (("x", "y", "theta"), (0.1, 0.5, -math.pi / 2), unicycle_step, {}),
    "BrockettPlant": (("x1", "x2", "x3"), (1.0, 1.0, 1.0), brockett_step, {}),
    "DifferentialDrivePlant": (("x", "y", "theta"), (0.1, 0.5, -math.pi / 2),
                               lambda x, y, th, u1, u2, dt, s: differential_drive_step(x, y, th, u1, u2, 0.05, 0.3,
                                                                                       20.0, s, dt), {}),
}


def _held_inputs():
    """fmpy interpolates inputs: a repeated time row at each change makes them piecewise constant."""
    rows = []
    for k, (u1, u2) in enumerate(SEGMENTS):
        if k:
            rows.append((float(k),) + SEGMENTS[k - 1])
        rows.append((float(k), u1, u2))
    rows.append((float(len(SEGMENTS)),) + SEGMENTS[-1])
    return np.array(rows, dtype=[("time", float), ("u1", float), ("u2", float)])


@pytest.mark.slow  # (Model Exchange runs: the whole suite's)
@pytest.mark.parametrize("fmi", (2, 3))
@pytest.mark.parametrize("name,saturation", [("UnicyclePlant", None), ("BrockettPlant", None),
                                             ("DifferentialDrivePlant", 0), ("DifferentialDrivePlant", 1)])
def test_cvode_on_each_plant_is_the_exact_held_input_solution(fmi3_dir, name, saturation, fmi):
    outputs, x0, step, _ = PLANTS[name]
    start = {} if saturation is None else {"saturation": saturation}
    result = simulate_fmu(str(fmu_path(fmi3_dir, name, "native", fmi)), fmi_type="ModelExchange", solver="CVode",
                          input=_held_inputs(), stop_time=4.0, output_interval=0.25, relative_tolerance=1e-12,
                          start_values=start, output=list(outputs))
    extra = () if saturation is None else (saturation,)
    exact, x = {}, tuple(x0)
    for k, (u1, u2) in enumerate(SEGMENTS):  # the exact solution, segment by segment
        for j in range(4):
            exact[k + 0.25 * j] = step(*x, u1, u2, 0.25 * j, *extra)
        x = exact[k + 1.0] = step(*x, u1, u2, 1.0, *extra)
    worst = 0.0
    for row in result:
        t = float(row["time"])
        if t in exact:
            worst = max(worst, max(abs(row[v] - e) for v, e in zip(outputs, exact[t])))
    assert 0 < worst <= 1e-8, worst
    assert {float(t) for t in result["time"]} >= set(exact)


def _interpolated(times, states):
    """The inputs fmpy feeds a controller from recorded rows: linear between them."""
    return lambda t: np.array([np.interp(t, times, states[:, i]) for i in range(states.shape[1])])


def _first_switch(decide, along, t0, t1):
    """The time in [t0, t1] at which ``decide(along(t))`` changes (bisection to 1e-12 s)."""
    before = decide(along(t0))
    while t1 - t0 > 1e-12:
        mid = 0.5 * (t0 + t1)
        t0, t1 = (mid, t1) if decide(along(mid)) == before else (t0, mid)
    return t1


def _polar_loop(q0, t):
    """The polar law's closed loop with the unicycle, recorded at the times t (its saturation is
    continuous in u1: no event to locate)."""
    from scipy.integrate import solve_ivp
    from dipole_fmu.core.plants import unicycle_rhs

    def rhs(s, q):
        return unicycle_rhs(s, q, polar.polar_law(*q, polar.PolarGains())[:2])
    return solve_ivp(rhs, (t[0], t[-1]), q0, t_eval=t, rtol=1e-11, atol=1e-13, method="DOP853").y.T


#: each controller fed a recorded trajectory (fmpy interpolates it linearly)
CONTROLLER_CASES = {
    # the turn in place of heading_mode 1 ends where |theta_d - theta| = align_tol
    "DipoleUnicycleController": (
        {"heading_mode": 1, "x_goal": 1.0, "y_goal": 1.0},
        lambda t: closed_loop_solution("DipoleUnicycleController", "UnicyclePlant", (-1.0, 0.0, 0.0),
                                       unicycle.UnicycleGains(heading_mode=1, x_goal=1.0, y_goal=1.0), t)[0],
        ("x", "y", "theta"),
        lambda q: unicycle.next_branch(unicycle.TURN, *(lambda g: (g[0], g[4], g[5]))(
            unicycle.unicycle_geometry(*q, unicycle.UnicycleGains(heading_mode=1, x_goal=1.0, y_goal=1.0))),
            unicycle.UnicycleGains(heading_mode=1, x_goal=1.0, y_goal=1.0)),
        lambda q, b: unicycle.unicycle_law(*q, unicycle.UnicycleGains(heading_mode=1, x_goal=1.0, y_goal=1.0), b,
                                           hold=True)[:4], ("u1", "u2", "h", "d")),
    # the push-off of x1 = 0 ends where the band is left, crossed (the closed loop only grazes the band's
    # edge, which a recording at any spacing misses): the plant recorded under a held u1 = -0.0041,
    # |x1| = band at t = 2.439...
    "DipoleBrockettController": (
        {},
        lambda t: np.array([brockett_step(0.0, 1.0, 1.0, -0.0041, 0.0, s) for s in t]),
        ("x1", "x2", "x3"),
        lambda q: brockett.next_branch(brockett.PUSH_OFF, q[0], q[2], brockett.BrockettGains().band),
        lambda q, b: brockett.brockett_law(*q, brockett.BrockettGains(), b, hold=True)[:3], ("u1", "u2", "h")),
    # the speed saturation of the polar law ends on the way in
    "PolarUnicycleController": (
        {},
        lambda t: _polar_loop((-2.0, 0.5, 0.3), t),
        ("x", "y", "theta"),
        lambda q: polar.polar_law(*q, polar.PolarGains()).branch,
        lambda q, b: polar.polar_law(*q, polar.PolarGains())[:2], ("u1", "u2")),
}


@pytest.mark.slow  # (Model Exchange runs: the whole suite's)
@pytest.mark.parametrize("fmi", (2, 3))
@pytest.mark.parametrize("name", CONTROLLER_CASES)
def test_cvode_on_each_controller_fed_a_trajectory_is_the_law_switching_at_its_events(fmi3_dir, name, fmi):
    start, trajectory, inputs, decide, law, outputs = CONTROLLER_CASES[name]
    times = np.linspace(0.0, 5.0, 501)
    states = trajectory(times)
    signal = np.array([tuple([t, *q]) for t, q in zip(times, states)],
                      dtype=[("time", float)] + [(v, float) for v in inputs])
    result = simulate_fmu(str(fmu_path(fmi3_dir, name, "native", fmi)), fmi_type="ModelExchange", solver="CVode",
                          input=signal, stop_time=5.0, output_interval=0.05, relative_tolerance=1e-10,
                          start_values=start, output=list(outputs) + ["branch"])
    along = _interpolated(times, states)
    branches = np.asarray(result["branch"])
    changed = np.flatnonzero(branches[1:] != branches[:-1])
    assert len(changed) == 1, branches  # one switch, where the law switches
    t_event = float(result["time"][changed[0] + 1])
    assert abs(t_event - _first_switch(decide, along, 0.0, 5.0)) <= 1e-6
    for row in result:
        expected = law(along(float(row["time"])), int(row["branch"]))
        assert np.allclose([row[v] for v in outputs], expected, rtol=1e-12, atol=1e-12), (row, expected)


@pytest.mark.slow  # (Model Exchange runs: the whole suite's)
@pytest.mark.parametrize("fmi", (2, 3))
def test_a_switch_whose_indicator_an_importer_stops_at_exactly_zero_comes_at_the_next_step(fmi3_dir, fmi):
    # |x1| = 0.004 t is exactly the band 0.01 at t = 2.5: CVode stops there with z = 0, where the branch
    # (|x1| <= band) holds; the step event of fmi2CompletedIntegratorStep switches at the next step
    times = np.linspace(0.0, 5.0, 501)
    signal = np.array([(t, -0.004 * t, 1.0, 1.0) for t in times], dtype=[("time", float), ("x1", float),
                                                                          ("x2", float), ("x3", float)])
    result = simulate_fmu(str(fmu_path(fmi3_dir, "DipoleBrockettController", "native", fmi)), fmi_type="ModelExchange",
                          solver="CVode", input=signal, stop_time=5.0, output_interval=0.05, output=["branch"])
    switched = result["time"][np.flatnonzero(result["branch"] == brockett.REGULAR)[0]]
    assert 2.5 <= switched <= 2.6  # (fmpy's largest CVode step: a fiftieth of the run)


def load_stop(name):
    import tomllib
    return tomllib.loads((SCENARIO_DIR / f"{name}.toml").read_text())["simulation"]["stop_time"]


def _reference(loop, t):
    switches = []
    states = closed_loop_solution(loop.controller_model, loop.plant_model, loop.x0, loop.gains, t,
                                  loop.plant_parameters, switches=switches)[0]
    return states, switches


#: where the reference's distance to the goal is below this, the states are not compared: the heading
#: there is decided by position digits below the integrators' absolute tolerance (1e-12), in both
NEAR_GOAL = 1e-8


@pytest.mark.slow  # (Model Exchange runs: the whole suite's)
@pytest.mark.parametrize("scenario_name", SHIPPED)
def test_the_continuous_master_is_the_continuous_reference(fmi3_dir, scenario_name, tmp_path):
    # (to 26 s at most: every shipped run has reached its goal radius by then, and stands still after)
    result = run_cosim(SCENARIO_DIR / f"{scenario_name}.toml", fmi3_dir, tmp_path, backend="native", fmi=2,
                       master="continuous", stop_time=min(26.0, load_stop(scenario_name)), step=1e-2)  # (rows at 10 ms)
    assert result.summary["master"] == "continuous" and result.summary["loop"] == "continuous"
    for loop in find_loops(result.scenario):
        states, switches = _reference(loop, result.time)
        ours = np.column_stack([result[c] for c in loop.states])
        position = [loop.plant_model.states.index(s) for s in loop.plant_model.position]
        far = np.hypot(*(states[:, i] - g for i, g in zip(position, loop.goal))) >= NEAR_GOAL
        assert far.sum() > 0.4 * len(far)
        assert np.max(np.abs(ours - states)[far]) <= 1e-6
        ours_switches = [s["time"] for s in result.summary["switches"] if s["variable"] == loop.column("branch")]
        assert len(ours_switches) == len(switches), (ours_switches, switches)
        assert all(abs(a - b[0]) <= 1e-6 for a, b in zip(ours_switches, switches)), (ours_switches, switches)


def test_the_fig3_start_reaches_the_goal_radius_at_the_reference_time(fmi3_dir, tmp_path):
    from scipy.integrate import solve_ivp
    result = run_cosim(SCENARIO_DIR / "fig3_unicycle.toml", fmi3_dir, tmp_path, backend="native", fmi=2,
                       master="continuous")
    r = np.hypot(result["plant.x"], result["plant.y"])
    k = int(np.flatnonzero(r < 1e-3)[0])
    t = result.time
    ours = t[k - 1] + (r[k - 1] - 1e-3) / (r[k - 1] - r[k]) * (t[k] - t[k - 1])  # (linear between two rows)
    gains = unicycle.UnicycleGains(k=1.0, epsilon=1e-3)

    def rhs(s, q):
        u = unicycle.unicycle_law(*q, gains, unicycle.REGULAR, hold=True)
        return [u.u1 * math.cos(q[2]), u.u1 * math.sin(q[2]), u.u2]
    radius = lambda s, q: math.hypot(q[0], q[1]) - 1e-3  # noqa: E731
    radius.terminal = True
    exact = solve_ivp(rhs, (0, 30), (0.1, 0.5, -math.pi / 2), events=radius, rtol=1e-11, atol=1e-13,
                      method="DOP853").t_events[0][0]
    assert abs(ours - exact) <= 1e-4, (ours, exact)
    assert result.summary["status"] == "goal reached"


def test_a_pythonfmu_fmu_is_refused_by_the_continuous_master_naming_it(fmi3_dir, tmp_path):
    from dipole_fmu.errors import FmuLoadError
    with pytest.raises(FmuLoadError, match="no Model Exchange interface.*--backend native"):
        run_cosim(SCENARIO_DIR / "fig3_unicycle.toml", fmi3_dir, tmp_path, backend="python", fmi=2,
                  master="continuous")


@pytest.mark.parametrize("fmi", (2, 3))
def test_the_interfaces_keep_to_their_own_calls(fmi3_dir, fmi):
    me = FmuInstance(fmu_path(fmi3_dir, "DipoleUnicycleController", "native", fmi), "me", interface=MODEL_EXCHANGE)
    cs = FmuInstance(fmu_path(fmi3_dir, "DipoleUnicycleController", "native", fmi), "cs")
    try:
        for inst in (me, cs):
            inst.initialize(0.0, 1.0)
        buf = (ctypes.c_double * 4)()
        refused = getattr(cs.library, me.model_exchange_calls["event indicators"])  # (fmpy's FMU2Slave has no such call)
        refused.restype = ctypes.c_int
        assert refused(ctypes.c_void_p(cs.fmu.component), buf, ctypes.c_size_t(4)) == 3
        assert "Model Exchange only (this instance was instantiated for co-simulation)" in cs.last_message()
        step = getattr(me.library, f"{me.prefix}DoStep")  # (fmpy's FMU2Model has no such call)
        step.restype = ctypes.c_int
        args = (ctypes.c_double(0.0), ctypes.c_double(0.1), ctypes.c_int(1)) if fmi == 2 else (
            ctypes.c_double(0.0), ctypes.c_double(0.1), ctypes.c_bool(True), *(ctypes.c_void_p() for _ in range(4)))
        assert step(ctypes.c_void_p(me.fmu.component), *args) == 3
        assert "co-simulation only (this instance was instantiated for Model Exchange)" in me.last_message()
        # after initialization: event mode; the event update decides the branch; then continuous time
        me.set(x=1.0, y=0.3, theta=math.pi / 2)
        assert me.update_discrete_states() == (False, False, False)
        me.model_exchange("continuous-time mode")
        me.model_exchange("event indicators", buf, 4)
        g = unicycle.UnicycleGains()
        r, _, _, _, d, _, _ = unicycle.unicycle_geometry(1.0, 0.3, math.pi / 2, g)
        assert list(buf) == [r - g.r_stop, d - g.epsilon, -(d + g.epsilon), 1.0]
        with pytest.raises(Exception, match="event mode only"):
            me.set(k=2.0)  # a tunable parameter: in event mode only
        with pytest.raises(Exception, match="4 event indicators given|has 4"):
            me.model_exchange("event indicators", buf, 3)
    finally:
        me.free()
        cs.free()


@pytest.mark.parametrize("fmi", (2, 3))
def test_fmusim_runs_every_native_fmu_in_both_interfaces(fmi3_dir, fmi_tool, fmi):
    from dipole_fmu.packaging.backends import FMUS
    for name in (f.model_name for f in FMUS if f.default):
        for interface in ("me", "cs"):
            r = subprocess.run([str(fmi_tool("fmusim")), "--interface-type", interface, "--stop-time", "2",
                                str(fmu_path(fmi3_dir, name, "native", fmi))], capture_output=True, text=True, env={},
                               timeout=60)
            assert r.returncode == 0 and "rror" not in r.stdout + r.stderr, (name, interface, r.stdout, r.stderr)


@pytest.mark.slow  # (Model Exchange runs: the whole suite's)
def test_the_continuous_masters_jacobian_is_the_symbolic_one_and_an_implicit_method_uses_it(fmi3_dir):
    from scipy.linalg import block_diag
    from dipole_fmu.analysis.linearization import symbolic_linearization
    from dipole_fmu.scenario.loader import load_scenario
    from dipole_fmu.sim.continuous import ContinuousMaster
    from dipole_fmu.sim.results import ResultWriter
    for name in ("two_robots", "unicycle_wheel_limits", "brockett_x1_zero"):  # (two loops; the wheels; Brockett)
        sc = load_scenario(SCENARIO_DIR / f"{name}.toml", fmi3_dir, backend="native").resolved()
        master = ContinuousMaster(sc.components, sc.connections, sc.step, sc.stop_time, sc.start_time, sc.record)
        try:
            master.setup()
            master._initialize()
            x = master._states()
            loops = find_loops(sc)  # (the plants' states in the order of the loops here)
            symbolic = block_diag(*[symbolic_linearization(lp, tuple(x[3 * i:3 * i + 3]))[0] for i, lp in enumerate(loops)])
            assert np.allclose(master.jacobian(0.0, x), symbolic, rtol=1e-12, atol=1e-12), name
        finally:
            master.free()
    sc = load_scenario(SCENARIO_DIR / "fig3_unicycle.toml", fmi3_dir, backend="native").resolved()
    rows = {}
    for method in ("DOP853", "Radau"):  # Radau is handed the FMUs' Jacobian
        writer = ResultWriter(None, [f"{c}.{v}" for c, v in sc.record])
        ContinuousMaster(sc.components, sc.connections, 1e-2, 3.0, record=sc.record, method=method).run(writer)
        rows[method] = np.array(writer.rows)
    assert np.max(np.abs(rows["Radau"] - rows["DOP853"])[:, :3]) < 1e-6
