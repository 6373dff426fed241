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
def test_a_huge_array_size_is_named_whole_not_modulo_2_to_the_32(fmi3_dir, fmi):
    # ("4294967295 continuous states given" for SIZE_MAX, "0 event indicators" for 2^63)
    controller = FmuInstance(fmu_path(fmi3_dir, "DipoleUnicycleController", "native", fmi), "c", interface=MODEL_EXCHANGE)
    plant = FmuInstance(fmu_path(fmi3_dir, "UnicyclePlant", "native", fmi), "p", interface=MODEL_EXCHANGE)
    try:
        buf = (ctypes.c_double * 4)()
        for inst, call, size, what in [(controller, "event indicators", 1 << 63, "event indicators given, this FMU has 4"),
                                       (plant, "set states", (1 << 64) - 1, "continuous states given, this FMU has 3")]:
            inst.initialize(0.0, 1.0)
            inst.model_exchange("continuous-time mode")
            with pytest.raises(Exception):
                inst.model_exchange(call, buf, ctypes.c_size_t(size))
            assert f": {size} {what}" in inst.last_message(), inst.last_message()
    finally:
        controller.free()
        plant.free()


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


# -- what broke under a hostile tester (issue 38): events close together, signals, sweeps, third-party FMUs --

def _polar_fig3():
    """Fig. 3's start under the polar baseline: its wrap and saturation events come in pairs."""
    text = (SCENARIO_DIR / "fig3_unicycle.toml").read_text()
    text = text.replace('"DipoleUnicycleController"', '"PolarUnicycleController"').replace(
        "parameters = { k = 1.0, epsilon = 1e-3, heading_mode = 0 }", "parameters = {}").replace(
        '"controller.h", "controller.d", ', "")
    import tomllib
    return tomllib.loads(text)


@pytest.mark.parametrize("step", (0.1, 1.0))
def test_two_events_within_one_output_interval_are_both_handled(fmi3_dir, tmp_path, step):
    # brockett_x1_zero switches in quick succession; the polar loop's events come in pairs: before, an
    # interval with no output row before the next event crashed the master (an internal error)
    result = run_cosim("brockett_x1_zero", fmi3_dir, tmp_path / "b", backend="native", master="continuous", step=step)
    assert result.summary["status"] == "goal reached" and result.summary["events"] >= 2
    assert np.all(np.diff(result.time)[:-1] == pytest.approx(step))  # every output row, the goal's last
    polar_run = run_cosim(_polar_fig3(), fmi3_dir, tmp_path / "p", backend="native", master="continuous", step=step)
    assert polar_run.summary["status"] == "goal reached" and polar_run.summary["events"] >= 2


@pytest.mark.parametrize("step", (1e-3, 0.1, 1.0))
def test_the_polar_loop_under_the_continuous_master_is_its_continuous_reference(fmi3_dir, tmp_path, step):
    # an indicator left exactly at 0 by an event fired again at once, and the step past that root was
    # extrapolated until the indicator changed sign: 1.63 s later, the state moved along a straight line
    result = run_cosim(_polar_fig3(), fmi3_dir, tmp_path, backend="native", master="continuous", step=step)
    assert result.summary["status"] == "goal reached"
    assert np.max(np.diff(result.time)) <= step * (1 + 1e-9)  # no row left out
    t = result.time[:-1]  # (the grid rows; the last is the goal's)
    exact = _polar_loop((0.1, 0.5, -math.pi / 2), t)
    ours = np.column_stack([result[c][:-1] for c in ("plant.x", "plant.y", "plant.theta")])
    far = np.hypot(exact[:, 0], exact[:, 1]) >= NEAR_GOAL
    assert far.sum() >= max(1, 0.5 * len(far)) and np.max(np.abs(ours - exact)[far]) <= 1e-6


@pytest.mark.slow  # (21 runs of the continuous master)
@pytest.mark.parametrize("step", (1e-3, 0.1, 1.0))
def test_every_shipped_scenario_and_the_polar_loop_run_continuous_at_any_output_step(fmi3_dir, tmp_path, step):
    for name in SHIPPED + ["polar"]:
        scenario = _polar_fig3() if name == "polar" else name
        result = run_cosim(scenario, fmi3_dir, tmp_path / name, backend="native", master="continuous", step=step,
                           stop_time=None if name != "two_robots" else 20.0)
        assert result.summary["status"] in ("goal reached", "completed"), (name, result.summary["message"])


@pytest.mark.parametrize("sets", (["plant.x0=3", "plant.y0=0.01", "plant.theta0=0.01", "--stop-time", "3000"],
                                  ["controller.k=1e6", "--stop-time", "1"]))  # (long; stiff under DOP853)
def test_a_signal_stops_a_continuous_run_between_events_keeping_its_rows(fmi3_dir, tmp_path, sets):
    import json
    import signal
    import sys
    import time
    args = [a for s in sets for a in (("--set", s) if "=" in s else (s,))]
    out = tmp_path / "o"
    proc = subprocess.Popen([sys.executable, "-m", "dipole_fmu.cli", "run", "fig3_unicycle", "--master", "continuous",
                             "--no-figures", "--out", str(out), "--fmu-dir", str(fmi3_dir), *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:  # the run under way: its integration started
        try:
            if json.loads((out / "summary.json").read_text()).get("status") == "running":
                break
        except (OSError, ValueError):
            pass
        time.sleep(0.1)
    time.sleep(2.0)
    proc.send_signal(signal.SIGTERM)
    try:
        stdout, stderr = proc.communicate(timeout=30)  # (a hang guard: the stop comes within a second)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        pytest.fail("SIGTERM did not stop the continuous run within 30 s")
    assert proc.returncode == 143, stderr
    assert "interrupted (SIGTERM)" in stderr and "Traceback" not in stderr
    from dipole_fmu.sim.reading import read_results
    data = read_results(out / "results.csv")
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted" and summary["interrupted_by"] == "SIGTERM"
    assert len(data.time) >= 1 and summary["end_time"] == data.time[-1]  # (every row up to the stop is kept)
    assert np.all(np.diff(data.time) > 0) and np.all(np.isfinite(data.columns["plant.x"]))


def test_a_sweep_of_a_continuous_scenario_runs_its_points(fmi3_dir, tmp_path):
    from dipole_fmu.cli import main
    text = (SCENARIO_DIR / "fig3_unicycle.toml").read_text().replace('master = "gauss-seidel"', 'master = "continuous"')
    path = tmp_path / "fig3_continuous.toml"
    path.write_text(text.replace("stop_time = 30.0", "stop_time = 12.0").replace("step = 1e-3", "step = 1e-2"))
    assert main(["sweep", str(path), "--grid", "plant.x0=-0.5:0.5:2", "--workers", "1", "--out", str(tmp_path / "s"),
                 "--fmu-dir", str(fmi3_dir)]) == 0
    import pyarrow.parquet
    table = pyarrow.parquet.read_table(tmp_path / "s" / "points.parquet").to_pydict()
    assert table["status"] == ["goal reached", "goal reached"]


def _one_interface(fmu, keep, out):
    """``fmu`` with only the ``keep`` interface ("ModelExchange" or "CoSimulation") declared."""
    import re
    import zipfile
    drop = "CoSimulation" if keep == "ModelExchange" else "ModelExchange"
    with zipfile.ZipFile(fmu) as z, zipfile.ZipFile(out, "w") as o:
        for info in z.infolist():
            data = z.read(info)
            if info.filename == "modelDescription.xml":
                data = re.sub(rf"<{drop}\b.*?</{drop}>".encode(), b"", data, flags=re.S)
            o.writestr(info, data)
    return out


@pytest.fixture(scope="module")
def dahlquist(tmp_path_factory):
    from conftest import reference_fmu
    return reference_fmu(tmp_path_factory, "Dahlquist", 2)


@pytest.fixture(scope="module")
def feedthrough3_fmu(tmp_path_factory):
    from conftest import reference_fmu
    return reference_fmu(tmp_path_factory, "Feedthrough", 3)


def test_a_model_exchange_only_fmu_is_integrated_and_the_fixed_step_masters_say_what_runs_it(dahlquist, tmp_path):
    from dipole_fmu.errors import FmuLoadError
    from dipole_fmu.sim.continuous import ContinuousMaster
    from dipole_fmu.sim.master import GaussSeidelMaster
    from dipole_fmu.sim.results import ResultWriter
    from dipole_fmu.sim.system import Component
    me_only = _one_interface(dahlquist, "ModelExchange", tmp_path / "Dahlquist.fmu")
    writer = ResultWriter(None, ["d.x"])
    master = ContinuousMaster([Component("d", me_only, {"k": 0.5})], [], 0.25, 2.0, record=[("d", "x")])
    assert master.run(writer) == "completed"
    rows = np.array(writer.rows)
    assert np.max(np.abs(rows[:, 0] - np.exp(-0.5 * np.arange(9) * 0.25))) <= 1e-9
    with pytest.raises(FmuLoadError, match="no co-simulation interface .a Model Exchange FMU: --master continuous"):
        GaussSeidelMaster([Component("d", me_only, {})], [], 0.25, 2.0).run(ResultWriter(None, []))
    (tmp_path / "cs").mkdir()
    cs_only = _one_interface(dahlquist, "CoSimulation", tmp_path / "cs" / "Dahlquist.fmu")
    with pytest.raises(FmuLoadError) as info:
        ContinuousMaster([Component("d", cs_only, {})], [], 0.25, 2.0).run(ResultWriter(None, []))
    assert "no Model Exchange interface" in str(info.value) and "--backend native" not in str(info.value)
    assert "a fixed-step master" in str(info.value)


def test_discrete_inputs_are_set_only_at_events_under_the_continuous_master(dahlquist, feedthrough3_fmu):
    # FMI forbids setting a discrete input in continuous-time mode (the Reference-FMUs refuse it):
    # it is set at the initialization and the events, the continuous one at every evaluation
    from dipole_fmu.sim.continuous import ContinuousMaster
    from dipole_fmu.sim.results import ResultWriter
    from dipole_fmu.sim.system import Component, Connection
    conns = [Connection("d", "x", "f", "Float64_continuous_input"), Connection("d", "x", "f", "Float64_discrete_input")]
    record = [("f", "Float64_continuous_output"), ("f", "Float64_discrete_output")]
    writer = ResultWriter(None, [f"{c}.{v}" for c, v in record])
    master = ContinuousMaster([Component("d", dahlquist, {}), Component("f", feedthrough3_fmu, {})], conns, 0.5, 2.0,
                              record=record)
    assert master.run(writer) == "completed"
    rows = np.array(writer.rows)
    assert np.max(np.abs(rows[:, 0] - np.exp(-0.5 * np.arange(5)))) <= 1e-9
    assert np.all(rows[:, 1] == 1.0)  # (the value at the initialization: no event since)
