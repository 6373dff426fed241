"""Reliability through fmpy: bad inputs give fmi2Error (not a crash), outputs stay finite,
parameters are refused or taken, FMU state round-trips, runs survive faults and interrupts."""
import json
import os
import math
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import edited_state
from fmpy.fmi1 import FMICallException
from hypothesis import HealthCheck, given, settings, strategies as st

from fmpy.fmi2 import fmi2Real, fmi2ValueReference

from dipole_fmu.sim.instance import FmuInstance
from dipole_fmu.core.brockett import BrockettGains, brockett_law
from dipole_fmu.core.unicycle import BAND, REGULAR, UnicycleGains, unicycle_law
from dipole_fmu.scenario import SCENARIO_DIR

INPUTS = {
    "DipoleUnicycleController": ("x", "y", "theta"),
    "DipoleBrockettController": ("x1", "x2", "x3"),
    "UnicyclePlant": ("u1", "u2"),
    "BrockettPlant": ("u1", "u2"),
}
OUTPUTS = {
    "DipoleUnicycleController": ("u1", "u2", "h", "d"),
    "DipoleBrockettController": ("u1", "u2", "h"),
    "UnicyclePlant": ("x", "y", "theta"),
    "BrockettPlant": ("x1", "x2", "x3"),
}
ROOT = Path(__file__).resolve().parents[1]
FIXED = {"UnicyclePlant": "x0", "BrockettPlant": "x3_0", "DipoleUnicycleController": "heading_mode"}


@pytest.fixture(scope="module")
def fmu(fmu_of_each_backend):
    """Every test here runs on the pythonfmu and on the native FMU of each model."""
    return fmu_of_each_backend


@pytest.fixture
def instance(fmu):
    made = []

    def make(name, instance_name="inst", **kw):
        inst = FmuInstance(fmu(name), instance_name, **kw)
        made.append(inst)
        return inst
    yield make
    for inst in made:
        inst.free()


@pytest.mark.parametrize("name", list(INPUTS))
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("logging_on", [True, False])
def test_non_finite_inputs_give_fmi2_error_and_the_fmu_stays_usable(instance, name, bad, logging_on):
    fmu = instance(name, logging_on=logging_on)
    fmu.initialize()
    for var in INPUTS[name]:
        fmu.set(**{var: 0.3})
    before = fmu.get(*OUTPUTS[name])
    for var in INPUTS[name]:
        with pytest.raises(FMICallException) as info:
            fmu.set(**{var: bad})
        assert info.value.status == 3  # fmi2Error, not fmi2Fatal
        status, _, message = fmu.messages[-1]
        assert status == "Error" and f"input {var} = {bad!r} is not finite" in message
    assert fmu.failed_status is None or fmu.failed_status == 3
    assert fmu.get(*OUTPUTS[name]) == before  # the bad values were not taken
    fmu.doStep(0.0, 0.01)  # and the instance goes on
    assert all(math.isfinite(v) for v in fmu.get(*OUTPUTS[name]))


wide = st.one_of(st.floats(-1e6, 1e6), st.sampled_from([0.0, -0.0, 1e-300, -1e-300, 1e300, -1e300, 5e-324]))


@pytest.fixture(scope="module")
def unicycle_controller(fmu):
    c = FmuInstance(fmu("DipoleUnicycleController"), "hypo_u")
    c.initialize(k=2.0, epsilon=1e-3)
    yield c
    c.free()


@pytest.fixture(scope="module")
def brockett_controller(fmu):
    c = FmuInstance(fmu("DipoleBrockettController"), "hypo_b")
    c.initialize()
    yield c
    c.free()


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(wide, wide, st.one_of(st.floats(-1e3, 1e3), st.sampled_from([0.0, math.pi / 2, 1e300])))
def test_unicycle_controller_outputs_finite_and_bounded(unicycle_controller, x, y, theta):
    c = unicycle_controller
    c.set(x=x, y=y, theta=theta)
    u1, u2, h, d, branch = c.get("u1", "u2", "h", "d", "branch")
    assert all(math.isfinite(v) for v in (u1, u2, h, d))
    assert 0.0 <= u1 <= 1.0
    bound = (4 * 2.0 + 6) / 1e-3 if branch == REGULAR else 2.0 * math.pi
    assert abs(u2) <= bound * (1 + 1e-9)
    c.doStep(0.0, 1e-3)  # latch the branch, as in a run


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(wide, wide, wide)
def test_brockett_controller_outputs_finite(brockett_controller, x1, x2, x3):
    c = brockett_controller
    c.set(x1=x1, x2=x2, x3=x3)
    out = c.get("u1", "u2", "h")
    assert all(math.isfinite(v) for v in out[:2])
    assert math.isfinite(out[2]) or abs(x1 * x3) == math.inf  # h = x1 x3 itself may overflow
    c.doStep(0.0, 1e-3)


def test_tunable_parameter_is_taken_at_once(instance):
    c = instance("DipoleUnicycleController")
    c.initialize(k=1.0)
    q = (-0.7, 0.4, 0.2)
    c.set(x=q[0], y=q[1], theta=q[2])
    c.doStep(0.0, 1e-3)
    c.set(k=3.0, x_goal=0.5)
    assert tuple(c.get("u1", "u2")) == unicycle_law(*q, UnicycleGains(k=3.0, x_goal=0.5))[:2]


@pytest.mark.parametrize("name,param,value", [("UnicyclePlant", "x0", 1.0), ("BrockettPlant", "x3_0", 2.0),
                                              ("DipoleUnicycleController", "heading_mode", 1)])
def test_fixed_parameter_after_initialization_is_refused_with_fmi2_error(instance, name, param, value):
    f = instance(name)
    f.initialize()
    before = f.get(param)
    with pytest.raises(FMICallException) as info:
        f.set(**{param: value})
    assert info.value.status == 3 and "fixed" in f.messages[-1][2] and param in f.messages[-1][2]
    assert f.get(param) == before


def test_invalid_tunable_value_is_refused_and_the_old_one_kept(instance):
    c = instance("DipoleBrockettController")
    c.initialize(k=3.0, k1=1.0)
    with pytest.raises(FMICallException) as info:
        c.set(k1=-2.0)  # wrong by itself (a combination is checked at the next step, below)
    assert info.value.status == 3 and "k1 = -2.0 must be a finite number > 0" in c.messages[-1][2]
    assert c.get("k1") == [1.0]


def _band_latched_controller(instance, name):
    """A unicycle controller whose latched band branch differs from a fresh evaluation."""
    g = UnicycleGains(epsilon=0.1, epsilon_exit=1.0)
    c = instance("DipoleUnicycleController", name)
    c.initialize(epsilon=g.epsilon, epsilon_exit=g.epsilon_exit)
    q_in = (1.0, 0.0, math.pi / 2 + 0.02)   # |D| < epsilon: enters the band
    q_hold = (1.0, 0.0, math.pi / 2 + 0.2)  # epsilon < |D| < epsilon_exit
    assert unicycle_law(*q_in, g).branch == BAND and unicycle_law(*q_hold, g).branch == REGULAR
    c.set(x=q_in[0], y=q_in[1], theta=q_in[2])
    c.doStep(0.0, 1e-3)
    c.set(x=q_hold[0], y=q_hold[1], theta=q_hold[2])
    assert c.get("branch") == [BAND]  # latched
    return c, q_hold


@pytest.mark.parametrize("name", list(INPUTS))
def test_rollback_reproduces_the_outputs_bit_for_bit(instance, name):
    f = instance(name)
    f.initialize()
    for i, var in enumerate(INPUTS[name]):
        f.set(**{var: 0.2 + 0.3 * i})
    f.doStep(0.0, 0.1)
    state = f.fmu.getFMUstate()
    blob = f.fmu.serializeFMUstate(state)
    outs = OUTPUTS[name] + (("branch",) if "Controller" in name else ())
    saved = f.get(*outs, *INPUTS[name])
    f.set(**{INPUTS[name][0]: -1.5})
    f.doStep(0.1, 0.1)
    first = f.get(*outs)
    f.fmu.setFMUstate(state)
    assert f.get(*outs, *INPUTS[name]) == saved
    f.set(**{INPUTS[name][0]: -1.5})
    f.doStep(0.1, 0.1)
    assert f.get(*outs) == first
    fresh = instance(name, "fresh")
    fresh.initialize()
    restored = fresh.fmu.deSerializeFMUstate(blob)
    fresh.fmu.setFMUstate(restored)
    assert fresh.get(*outs, *INPUTS[name]) == saved
    f.fmu.freeFMUstate(state)
    fresh.fmu.freeFMUstate(restored)


def test_state_round_trip_includes_the_latched_branch(instance):
    c, q_hold = _band_latched_controller(instance, "latched")
    blob = c.fmu.serializeFMUstate(c.fmu.getFMUstate())
    other = instance("DipoleUnicycleController", "other")
    other.initialize(epsilon=0.1, epsilon_exit=1.0)
    other.set(x=q_hold[0], y=q_hold[1], theta=q_hold[2])
    assert other.get("branch") == [REGULAR]  # not latched there
    other.fmu.setFMUstate(other.fmu.deSerializeFMUstate(blob))
    assert other.get("branch", "u2") == c.get("branch", "u2")
    assert other.get("branch") == [BAND]


def test_brockett_push_off_latch_survives_a_state_round_trip(instance):
    c = instance("DipoleBrockettController", "b")
    c.initialize(band=0.05)
    c.set(x1=0.0, x2=1.0, x3=1.0)
    c.doStep(0.0, 1e-3)
    c.set(x1=0.06, x2=1.0, x3=1.0)   # left the band: regular now
    c.doStep(1e-3, 1e-3)
    c.set(x1=0.01, x2=1.0, x3=1.0)   # back in the band, but the regular branch is latched
    assert c.get("branch") == [0]
    blob = c.fmu.serializeFMUstate(c.fmu.getFMUstate())
    other = instance("DipoleBrockettController", "o")
    other.initialize(band=0.05)
    other.set(x1=0.01, x2=1.0, x3=1.0)
    assert other.get("branch") == [1]
    other.fmu.setFMUstate(other.fmu.deSerializeFMUstate(blob))
    assert other.get("branch", "u1", "u2") == c.get("branch", "u1", "u2")
    assert tuple(c.get("u1", "u2")) == brockett_law(0.01, 1.0, 1.0, BrockettGains(band=0.05), 0)[:2]


def _cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "dipole_fmu.cli", *args], capture_output=True, text=True, cwd=cwd)


@pytest.mark.slow  # (over 5 s)
def test_two_robots_in_one_system_have_no_cross_talk(fmu_dir, tmp_path):
    import dataclasses
    from dipole_fmu.sim.master import GaussSeidelMaster
    from dipole_fmu.sim.results import ResultWriter
    from dipole_fmu.scenario import load_scenario
    r = _cli("run", "two_robots", "--out", str(tmp_path / "two"), "--fmu-dir", str(fmu_dir), "--stop-time", "10",
             cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    both = np.genfromtxt(tmp_path / "two" / "results.csv", delimiter=",", names=True, deletechars="")
    scenario = load_scenario(SCENARIO_DIR / "two_robots.toml", fmu_dir)
    for robot in ("a", "b"):
        # the same robot alone, in a system of its own
        mine = {f"controller_{robot}", f"robot_{robot}"}
        alone = dataclasses.replace(
            scenario, components=[c for c in scenario.components if c.name in mine],
            connections=[c for c in scenario.connections if c.src in mine],
            record=[(c, v) for c, v in scenario.record if c in mine])
        w = ResultWriter(None, [f"{c}.{v}" for c, v in alone.record])
        GaussSeidelMaster(alone.components, alone.connections, alone.step, 10.0, record=alone.record).run(w)
        single = np.array(w.rows)
        for i, (c, v) in enumerate(alone.record):
            assert np.array_equal(single[:, i], both[f"{c}.{v}"]), f"{c}.{v}"
    final = both[-1]
    assert math.hypot(final["robot_a.x"] - 1.0, final["robot_a.y"] - 1.0) < 1e-2  # after 10 s
    assert math.hypot(final["robot_b.x"] + 1.0, final["robot_b.y"] + 1.0) < 1e-2


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_interrupted_run_leaves_a_valid_truncated_csv_and_says_so(fmu_dir, tmp_path, sig):
    text = (SCENARIO_DIR / "fig3_unicycle.toml").read_text().split("[stop]")[0].replace("stop_time = 30.0",
                                                                                      "stop_time = 5000.0")
    path = tmp_path / "long.toml"
    path.write_text(text)
    out = tmp_path / "o"
    proc = subprocess.Popen([sys.executable, "-m", "dipole_fmu.cli", "run", str(path), "--out", str(out),
                             "--fmu-dir", str(fmu_dir)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=tmp_path)
    deadline = time.time() + 60
    while time.time() < deadline:
        csv = out / "results.csv"
        if csv.is_file() and csv.stat().st_size > 50_000:
            break
        time.sleep(0.1)
    proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 128 + sig, stderr
    assert "interrupted" in stderr and "Traceback" not in stderr
    rows = (out / "results.csv").read_text().splitlines()
    width = len(rows[0].split(","))
    assert len(rows) > 100 and all(len(r.split(",")) == width for r in rows)
    data = np.genfromtxt(out / "results.csv", delimiter=",", names=True)
    assert np.all(np.isfinite(data["time"])) and data["time"][-1] < 5000.0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted" and summary["interrupted_by"] == signal.Signals(sig).name
    assert summary["end_time"] == pytest.approx(data["time"][-1])


@pytest.mark.parametrize("order", [("k", "k1"), ("k1", "k")])
def test_gains_set_in_one_call_are_checked_together_in_any_order(instance, order):
    # k = 2 alone (with k1 = 1) violates k > 2 k1; with k1 = 0.5 in the same call it is valid
    c = instance("DipoleBrockettController")
    c.initialize(k=3.0, k1=1.0)
    values = {"k": 2.0, "k1": 0.5}
    vrs = [c.vr(n) for n in order]
    assert c.fmu.fmi2SetReal(c.fmu.component, (fmi2ValueReference * 2)(*vrs), 2,
                             (fmi2Real * 2)(*[values[n] for n in order])) == 0
    c.set(x1=1.0, x2=0.5, x3=0.2)
    c.doStep(0.0, 1e-3)
    assert tuple(c.get("u1", "u2")) == brockett_law(1.0, 0.5, 0.2, BrockettGains(k=2.0, k1=0.5))[:2]


def test_invalid_combination_is_refused_at_the_next_step_and_can_be_corrected(instance):
    c = instance("DipoleBrockettController")
    c.initialize(k=3.0, k1=1.0)
    c.set(x1=1.0, x2=0.5, x3=0.2)
    c.set(k=1.5)  # accepted for now: k1 might follow in the same or the next call
    with pytest.raises(FMICallException) as info:
        c.doStep(0.0, 1e-3)
    assert info.value.status == 3 and "k must be > 2*k1" in c.messages[-1][2] and "doStep" in c.messages[-1][2]
    c.set(k1=0.5)
    c.doStep(0.0, 1e-3)  # the instance stays usable: no exception now
    assert tuple(c.get("u1", "u2")) == brockett_law(1.0, 0.5, 0.2, BrockettGains(k=1.5, k1=0.5), branch=0)[:2]


def test_epsilon_exit_of_2_or_more_is_refused_when_set(instance):
    c = instance("DipoleUnicycleController")
    c.initialize()
    with pytest.raises(FMICallException) as info:
        c.set(epsilon_exit=3.0)  # wrong by itself: refused at once, not at the next step
    assert info.value.status == 3 and "epsilon_exit = 3.0 must be < 2" in c.messages[-1][2]
    assert c.get("epsilon_exit") == [0.5]


def test_refusals_stay_fmi2_error_after_reset(instance):
    c = instance("DipoleBrockettController")
    c.initialize(k=3.0, k1=1.0)
    c.fmu.reset()  # pythonfmu makes a fresh model: refusals are still errors
    c.initialize(k=3.0, k1=1.0)
    c.set(x1=1.0, x2=0.5, x3=0.2)
    with pytest.raises(FMICallException) as info:
        c.set(k1=math.nan)
    assert info.value.status == 3
    c.set(k=1.5)
    with pytest.raises(FMICallException) as info:
        c.doStep(0.0, 1e-3)
    assert info.value.status == 3  # not fmi2Fatal
    c.set(k1=0.5)
    c.doStep(0.0, 1e-3)
    assert tuple(c.get("u1", "u2")) == brockett_law(1.0, 0.5, 0.2, BrockettGains(k=1.5, k1=0.5), branch=0)[:2]


def test_invalid_combination_is_refused_when_leaving_initialization(instance):
    c = instance("DipoleUnicycleController")
    c.fmu.setupExperiment(startTime=0.0)
    c.fmu.enterInitializationMode()
    c.set(epsilon_exit=0.2)
    c.set(epsilon=0.3)  # epsilon < epsilon_exit violated only as a pair
    with pytest.raises(FMICallException) as info:
        c.fmu.exitInitializationMode()
    assert info.value.status == 3 and "epsilon_exit" in c.messages[-1][2]


@pytest.mark.slow  # (over 5 s)
def test_thousands_of_runs_in_one_process_do_not_leak(fmu_dir, tmp_path):
    # each FMU is extracted and loaded once per process (by content); pythonfmu's own leak is
    # kept small by the script template. Measured over 10,000 runs: 2.5 kB a run
    # (benchmarks/bench_memory.py); before: 11.9 kB, and instantiation failed after ~5,000.
    script = tmp_path / "runs.py"
    script.write_text(textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(ROOT / "benchmarks")!r})
        from bench_memory import growth_per_run
        per_run, seconds, r0, r1 = growth_per_run(1000, {str(fmu_dir)!r}, {str(tmp_path / "out")!r})
        from dipole_fmu.sim.loaded import loaded_count
        print(per_run, loaded_count())
        import os; os._exit(0)
    """))
    r = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    per_run, loaded = r.stdout.split()
    assert float(per_run) < 10_000 and int(loaded) == 2


def test_wrong_guid_is_refused_at_instantiation(fmu, tmp_path):
    import re
    from conftest import edited_fmu
    from dipole_fmu.sim.loaded import FmuLoadError
    wrong = "{00000000-0000-0000-0000-000000000000}"
    other = edited_fmu(fmu("UnicyclePlant"), tmp_path / "Other.fmu", lambda name, data: re.sub(
        rb'guid="[^"]+"', f'guid="{wrong}"'.encode(), data) if name == "modelDescription.xml" else data)
    with pytest.raises(FmuLoadError, match="fmi2Instantiate refused: the GUID does not match .*" + re.escape(wrong)):
        FmuInstance(other, "wrong")


@pytest.mark.parametrize("name", ["UnicyclePlant", "BrockettPlant", "DipoleUnicycleController"])
@pytest.mark.parametrize("t,h", [(0.0, -1e-3), (0.0, math.nan), (0.0, math.inf), (0.0, 0.0), (math.nan, 1e-3)])
def test_bad_step_sizes_are_refused_with_fmi2_error(instance, name, t, h):
    # h < 0 integrated backwards, h = nan returned fmi2OK with a nan state, h = inf was fmi2Fatal
    f = instance(name)
    f.initialize()
    f.set(**{n: 0.3 for n in INPUTS[name]})
    before = f.get(*OUTPUTS[name])
    with pytest.raises(FMICallException) as info:
        f.doStep(t, h)
    assert info.value.status == 3 and "must be a finite number > 0" in f.messages[-1][2]
    assert f.get(*OUTPUTS[name]) == before
    f.doStep(0.0, 1e-3)  # still usable


def _state_bytes(f):
    return bytes(f.fmu.serializeFMUstate(f.fmu.getFMUstate()))


@pytest.mark.parametrize("case", ["nan in a value", "garbage bytes", "another FMU's state", "nan in the plant"])
def test_invalid_fmu_states_are_refused_with_fmi2_error(instance, case):
    p = instance("UnicyclePlant", "p")
    p.initialize()
    p.set(u1=0.5, u2=0.1)
    p.doStep(0.0, 0.1)
    good = p.get("x", "y", "theta")
    if case == "nan in a value":
        raw = edited_state(p, _state_bytes(p), {"u1": math.nan})
    elif case == "nan in the plant":
        raw = edited_state(p, _state_bytes(p), plant={0: math.nan})
    elif case == "garbage bytes":
        raw = b"\x00\xffnot a state"
    else:
        c = instance("DipoleUnicycleController", "c")
        c.initialize()
        raw = _state_bytes(c)
    with pytest.raises(FMICallException) as info:  # the native FMU refuses bytes that are no state of
        p.fmu.setFMUstate(p.fmu.deSerializeFMUstate(raw))  # its own at once, pythonfmu when set
    assert info.value.status == 3 and "FMUstate refused" in p.messages[-1][2]
    assert p.get("x", "y", "theta") == good  # the current state is kept, the instance usable
    p.doStep(0.1, 0.1)


@pytest.mark.parametrize("call", ["unknown reference", "Integer through GetReal", "Real through SetInteger"])
def test_bad_value_references_are_refused_with_fmi2_error(instance, call):
    from fmpy.fmi2 import fmi2Integer
    c = instance("DipoleUnicycleController")
    c.initialize()
    fmu = c.fmu
    with pytest.raises(FMICallException) as info:
        if call == "unknown reference":
            fmu.fmi2GetReal(fmu.component, (fmi2ValueReference * 1)(999), 1, (fmi2Real * 1)())
        elif call == "Integer through GetReal":
            fmu.fmi2GetReal(fmu.component, (fmi2ValueReference * 1)(c.vr("branch")), 1, (fmi2Real * 1)())
        else:
            fmu.fmi2SetInteger(fmu.component, (fmi2ValueReference * 1)(c.vr("k")), 1, (fmi2Integer * 1)(2))
    assert info.value.status == 3 and "value reference" in c.messages[-1][2]
    assert c.get("k") == [1.0]
    c.set(x=0.1, y=0.5, theta=0.0)
    c.doStep(0.0, 1e-3)


def test_do_step_after_terminate_is_refused(instance):
    p = instance("UnicyclePlant")
    p.initialize()
    p.fmu.terminate()
    with pytest.raises(FMICallException) as info:
        p.doStep(0.0, 1e-3)
    assert info.value.status == 3 and "after fmi2Terminate" in p.messages[-1][2]


def test_a_restored_state_keeps_the_error_contract_and_the_parameter_checks(instance):
    p = instance("DipoleUnicycleController", "c")
    p.initialize()
    good = _state_bytes(p)
    p.fmu.setFMUstate(p.fmu.deSerializeFMUstate(good))
    with pytest.raises(FMICallException) as info:
        p.doStep(0.0, -1.0)
    assert info.value.status == 3  # still fmi2Error
    for values in ({"k": -5.0}, {"epsilon": 0.0}, {"heading_mode": 7}):
        with pytest.raises(FMICallException) as info:
            p.fmu.setFMUstate(p.fmu.deSerializeFMUstate(edited_state(p, good, values)))
        assert info.value.status == 3 and "fmi2SetFMUstate refused" in p.messages[-1][2], values
    native = good.startswith(b"DIPOLEST")
    for branch in ((7, -2) if native else (True, 1.0)):
        with pytest.raises(FMICallException):
            p.fmu.setFMUstate(p.fmu.deSerializeFMUstate(edited_state(p, good, branch=branch)))
    with pytest.raises(FMICallException) as info:  # nested deeper than the JSON reader goes
        p.fmu.setFMUstate(p.fmu.deSerializeFMUstate(b"[" * 100_000))
    assert info.value.status == 3


def test_a_plant_step_that_would_overflow_is_refused(instance):
    p = instance("UnicyclePlant")
    p.initialize()
    p.set(u1=1e308, u2=0.0)
    before = p.get("x", "y", "theta")
    with pytest.raises(FMICallException) as info:
        p.doStep(0.0, 10.0)
    assert info.value.status == 3 and "the state would not be finite" in p.messages[-1][2]
    assert p.get("x", "y", "theta") == before
    p.fmu.setFMUstate(p.fmu.getFMUstate())  # its own state is still accepted


def test_a_step_whose_arithmetic_overflows_is_an_error_in_every_kind(fmu_of_each_kind):
    # u2 h = inf: sin and cos of it are no numbers (Python's math raises "math domain error", C gives nan);
    # the python plant said fmiFatal, the native one fmiError: both say fmiError, naming why
    with FmuInstance(fmu_of_each_kind("UnicyclePlant"), "p") as p:
        p.initialize()
        p.set(u1=1.0, u2=1e308)
        before = p.get("x", "y", "theta")
        with pytest.raises(FMICallException) as info:
            p.doStep(0.0, 2.0)
        assert info.value.status == 3 and "the state would not be finite" in p.last_message()
        assert p.get("x", "y", "theta") == before
        p.set(u2=0.5)
        p.doStep(0.0, 2.0)  # and the instance goes on


def test_no_fmu_has_an_error_reporting_variable_and_nan_inputs_are_errors(fmu_of_each_kind):
    from dipole_fmu.packaging.backends import FMUS_BY_NAME
    for name in FMUS_BY_NAME:
        with FmuInstance(fmu_of_each_kind(name), name) as f:
            assert "error_reporting" not in f.variables, name
            inputs = [v.name for v in f.model_description.modelVariables if v.causality == "input"]
            f.initialize()
            for var in inputs:
                with pytest.raises(FMICallException) as info:
                    f.set(**{var: math.nan})
                assert info.value.status == 3 and f"input {var} = nan is not finite" in f.last_message(), name


def test_an_fmu_that_unpacks_beyond_the_limit_is_refused(fmu, tmp_path, monkeypatch):
    from dipole_fmu.sim import loaded
    monkeypatch.setattr(loaded, "MAX_FMU_UNPACKED_BYTES", 100_000)
    copy = tmp_path / "Copy.fmu"  # new content: not in the cache yet
    from conftest import edited_fmu
    edited_fmu(fmu("UnicyclePlant"), copy, lambda name, data: data + b" " if name == "modelDescription.xml" else data)
    # this process's extractions (dipole_fmu_<pid>_...): another test worker's come and go meanwhile
    mine = f"dipole_fmu_{os.getpid()}_*"
    folders = set(Path(__import__("tempfile").gettempdir()).glob(mine))
    with pytest.raises(loaded.FmuLoadError, match="unpacks to .* bytes, more than 100,000"):
        loaded.load_fmu(copy)
    assert set(Path(__import__("tempfile").gettempdir()).glob(mine)) == folders  # nothing left


@pytest.mark.parametrize("member", ["../evil.txt", "resources/../../evil.txt", "/tmp/evil.txt", "c:evil.txt",
                                    "resources\\evil.txt"])
def test_an_fmu_with_a_member_outside_its_folder_is_refused_naming_it(fmu, tmp_path, member):
    # (refused as "invalid modelDescription.xml: Exception: Illegal path ... <_io.BytesIO object at 0x...>")
    import zipfile
    from dipole_fmu.sim import loaded
    bad = tmp_path / "Bad.fmu"
    with zipfile.ZipFile(fmu("UnicyclePlant")) as z, zipfile.ZipFile(bad, "w") as out:
        for item in z.infolist():
            out.writestr(item, z.read(item))
        out.writestr(member, b"x")
    with pytest.raises(loaded.FmuLoadError) as info:
        loaded.load_fmu(bad)
    assert str(info.value) == (f"{bad}: member {member!r} is not a path inside the FMU (an absolute path, a drive, "
                               "a backslash or '..'): refused")
    assert not (tmp_path / "evil.txt").exists()


@pytest.mark.parametrize("calls,refused", [
    (["exit"], "fmi2ExitInitializationMode: not allowed in instantiated"),
    (["terminate"], "fmi2Terminate: not allowed in instantiated"),
    (["setup", "enter", "enter"], "fmi2EnterInitializationMode: not allowed in initialization mode"),
    (["setup", "enter", "setup"], "fmi2SetupExperiment: not allowed in initialization mode"),
    (["setup", "enter", "step"], "doStep at t=0.0 before a successful initialization"),
    (["setup", "enter", "exit", "exit"], "fmi2ExitInitializationMode: not allowed in step mode"),
    (["setup", "enter", "exit", "terminate", "terminate"], "fmi2Terminate: not allowed in terminated"),
])
def test_calls_in_the_wrong_mode_are_refused_and_the_instance_stays_usable(instance, calls, refused):
    f = instance("DipoleUnicycleController")
    do = {"setup": lambda: f.fmu.setupExperiment(startTime=0.0), "enter": f.fmu.enterInitializationMode,
          "exit": f.fmu.exitInitializationMode, "terminate": f.fmu.terminate, "step": lambda: f.fmu.doStep(0.0, 1e-3)}
    for call in calls[:-1]:
        do[call]()
    with pytest.raises(FMICallException) as info:
        do[calls[-1]]()
    assert info.value.status == 3 and f.messages[-1][2] == f"DipoleUnicycleController: {refused}"
    f.fmu.reset()  # FMI 2.0's way back; then the whole sequence works
    f.initialize()
    f.set(x=0.1, y=0.5, theta=0.0)
    f.doStep(0.0, 1e-3)
    assert f.get("branch") == [0]


def test_the_extractions_of_a_killed_process_are_removed_by_the_next(native_fmu):
    # a process that ends without its exit handlers (killed, aborted, os._exit: a sweep's ended
    # workers) leaves its extracted FMUs; the next process's first extraction removes them
    import tempfile
    from dipole_fmu.sim import loaded
    code = ("import os, sys; from dipole_fmu.sim.loaded import load_fmu; f = load_fmu(sys.argv[1]); "
            "print(f.unzip_dir); sys.stdout.flush(); os._exit(0)")
    r = subprocess.run([sys.executable, "-c", code, str(native_fmu("UnicyclePlant"))], capture_output=True, text=True,
                       check=True)
    folder = Path(r.stdout.strip())
    assert folder.is_dir() and folder.parent == Path(tempfile.gettempdir())
    mine = loaded.load_fmu(native_fmu("BrockettPlant")).unzip_dir  # this process's own stays
    loaded.remove_orphaned_extractions()  # (what the first extraction of a process did, if this was not it)
    assert not folder.exists() and Path(mine).is_dir()
