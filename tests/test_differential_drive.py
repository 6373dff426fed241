"""DifferentialDrivePlant, the model added through its declaration alone: bit-identical to the
unicycle plant where its wheel limit never binds, the independent recursion where it binds, in every
backend and FMI version."""
import math

import numpy as np
import pytest

from dipole_fmu.core.plants import CLIP, SCALE, differential_drive_applied, unicycle_step
from dipole_fmu.sim.master import GaussSeidelMaster, JacobiMaster
from dipole_fmu.sim.results import ResultWriter
from dipole_fmu.sim.system import Component, Connection

POSE = ("x", "y", "theta")
APPLIED = ("v", "omega", "s", "w_R", "w_L")
START = {"x0": 1.5, "y0": 0.4, "theta0": -1.1781}  # the start whose u2 peaks at -2451.65 rad/s (paper's rule)


@pytest.fixture(scope="module")
def fmu(fmu_of_each_kind):
    return fmu_of_each_kind


def _loop(fmu, controller, plant, plant_values, master=GaussSeidelMaster, h=1e-3, T=4.0, extra=()):
    comps = [Component("controller", fmu(controller), {}), Component("plant", fmu(plant), plant_values)]
    conns = [Connection("plant", v, "controller", v) for v in POSE]
    conns += [Connection("controller", v, "plant", v) for v in ("u1", "u2")]
    rec = [("plant", v) for v in POSE] + [("controller", "u1"), ("controller", "u2")] + [("plant", v) for v in extra]
    w = ResultWriter(None, [f"{a}.{b}" for a, b in rec])
    master(comps, conns, h, T, record=rec).run(w)
    return np.array(w.times), np.array(w.rows)


@pytest.mark.parametrize("controller", ["DipoleUnicycleController", "PolarUnicycleController"])
@pytest.mark.parametrize("master", [GaussSeidelMaster, JacobiMaster])
def test_a_limit_that_never_binds_is_the_unicycle_plant_bit_for_bit(fmu, controller, master):
    t, unlimited = _loop(fmu, controller, "UnicyclePlant", START, master)
    t2, limited = _loop(fmu, controller, "DifferentialDrivePlant", {**START, "w_max": 1e9, "saturation": SCALE},
                        master, extra=("s",))
    assert np.array_equal(t, t2) and np.array_equal(limited[:, :5], unlimited)  # every double the same
    assert np.all(limited[:, 5] == 1.0)


@pytest.mark.parametrize("saturation", [SCALE, CLIP])
def test_a_binding_limit_is_the_independent_recursion(fmu, saturation):
    # the loop's recorded commands fed to the recursion: saturate, then the exact arc of (9)
    values = {**START, "w_max": 8.0, "saturation": saturation}
    h = 1e-3
    t, rows = _loop(fmu, "DipoleUnicycleController", "DifferentialDrivePlant", values, h=h, extra=APPLIED)
    q = np.array([START["x0"], START["y0"], START["theta0"]])
    worst, bound = 0.0, 0
    for k in range(len(t) - 1):
        u1, u2 = rows[k, 3], rows[k, 4]
        w = np.array([u1 + u2 * 0.3 / 2, u1 - u2 * 0.3 / 2]) / 0.05
        if saturation == SCALE:
            s = min(1.0, 8.0 / np.max(np.abs(w))) if np.any(w) else 1.0
            v, omega = s * u1, s * u2
        else:
            w = np.clip(w, -8.0, 8.0)
            v, omega = 0.05 * (w[0] + w[1]) / 2, 0.05 * (w[0] - w[1]) / 0.3
        bound += not np.isclose(v, u1) or not np.isclose(omega, u2)
        if omega == 0.0:
            q = q + [v * h * math.cos(q[2]), v * h * math.sin(q[2]), 0.0]
        else:
            q = np.array([q[0] + v / omega * (math.sin(q[2] + omega * h) - math.sin(q[2])),
                          q[1] - v / omega * (math.cos(q[2] + omega * h) - math.cos(q[2])), q[2] + omega * h])
        worst = max(worst, np.max(np.abs(rows[k + 1, :3] - q)))
        assert rows[k + 1, 5:7] == pytest.approx((v, omega), abs=1e-12)  # the applied speeds, held as outputs
    assert worst < 1e-12 and bound > 100
    assert np.max(np.abs(rows[1:, 8:10])) <= 8.0 * (1 + 1e-15)  # no wheel beyond the limit


def test_every_kind_gives_the_same_doubles(fmu_of_each_kind, native_fmu):
    # the same binding loop in this kind and in the native FMI 2.0 FMUs (the reference kind)
    values = {**START, "w_max": 8.0, "saturation": CLIP}
    _, rows = _loop(fmu_of_each_kind, "DipoleUnicycleController", "DifferentialDrivePlant", values, extra=APPLIED)
    _, reference = _loop(native_fmu, "DipoleUnicycleController", "DifferentialDrivePlant", values, extra=APPLIED)
    assert np.array_equal(rows, reference)


def test_bad_wheel_parameters_are_refused_at_initialization(fmu):
    from fmpy.fmi1 import FMICallException
    from dipole_fmu.sim.instance import FmuInstance
    with FmuInstance(fmu("DifferentialDrivePlant"), "p") as p:
        with pytest.raises(FMICallException):
            p.initialize(r=0.0, saturation=3)
        assert p.messages[-1][2] == ("DifferentialDrivePlant: parameter r = 0.0 must be a finite number > 0; "
                                     "parameter saturation = 3 must be 0 (scale) or 1 (clip)")


@pytest.mark.parametrize("values,message", [
    ({"r": 5e-324}, "parameters r = 5e-324, b = 0.3: a command of 1 m/s and 1 rad/s turns the wheels at "
                    "(1 + b/2)/r = inf rad/s, which must be finite"),
    ({"b": 1e308}, "parameters r = 0.05, b = 1e+308: a command of 1 m/s and 1 rad/s turns the wheels at "
                   "(1 + b/2)/r = inf rad/s, which must be finite"),
    ({"b": 5e-324, "saturation": CLIP}, "parameters r = 0.05, b = 5e-324, w_max = 20.0: the clipped wheels turn "
                                        "the robot at up to 2*r*w_max/b = inf rad/s, which must be finite"),
])
def test_wheel_parameters_for_which_no_step_is_finite_are_refused_at_initialization(fmu, values, message):
    # (r = 5e-324 was taken: every step OK, w_R and w_L NaN in every row, the robot never moving)
    from fmpy.fmi1 import FMICallException
    from dipole_fmu.sim.instance import FmuInstance
    with FmuInstance(fmu("DifferentialDrivePlant"), "p") as p:
        with pytest.raises(FMICallException):
            p.initialize(**values)
        assert p.messages[-1][2] == f"DifferentialDrivePlant: {message}"


def test_a_tiny_track_width_that_never_clips_is_taken(fmu):
    from dipole_fmu.sim.instance import FmuInstance
    with FmuInstance(fmu("DifferentialDrivePlant"), "p") as p:  # (scaled: the turn rate is the command's)
        p.initialize(b=5e-324, saturation=SCALE)
        p.set(u1=0.0, u2=1.0)
        p.doStep(0.0, 0.01)
        assert all(math.isfinite(v) for v in p.get(*APPLIED, *POSE))


def test_a_step_whose_wheel_speeds_overflow_is_refused_and_the_pose_kept(fmu):
    # (valid parameters, a command the doubles cannot turn into wheel speeds: no NaN in the outputs)
    from fmpy.fmi1 import FMICallException
    from dipole_fmu.sim.instance import FmuInstance
    with FmuInstance(fmu("DifferentialDrivePlant"), "p") as p:
        p.initialize(r=1e-300)
        p.set(u1=1e10, u2=0.0)
        with pytest.raises(FMICallException):
            p.doStep(0.0, 0.01)
        assert p.last_message() == ("DifferentialDrivePlant: doStep at t=0.0 refused: the applied values would not "
                                    "be finite ([0.0, 0.0, 0.0, nan, nan]) with u1 = 10000000000.0, u2 = 0.0; "
                                    "kept [0.1, 0.5, -1.5707963267948966]")
        assert p.get(*POSE) == [0.1, 0.5, -math.pi / 2] and p.get(*APPLIED) == [0.0, 0.0, 1.0, 0.0, 0.0]
        p.set(u1=1.0)
        p.doStep(0.0, 0.01)  # and the instance goes on


def test_the_applied_speeds_start_at_rest_and_follow_the_last_step(fmu):
    from dipole_fmu.sim.instance import FmuInstance
    with FmuInstance(fmu("DifferentialDrivePlant"), "p") as p:
        p.initialize(w_max=20.0)
        assert p.get(*APPLIED) == [0.0, 0.0, 1.0, 0.0, 0.0]
        p.set(u1=1.0, u2=10.0)
        assert p.get(*APPLIED) == [0.0, 0.0, 1.0, 0.0, 0.0]  # no output depends on an input directly
        p.doStep(0.0, 0.01)
        applied = differential_drive_applied(1.0, 10.0, 0.05, 0.3, 20.0, SCALE)
        assert p.get(*APPLIED) == list(applied) and applied[2] == pytest.approx(0.4)
        assert p.get(*POSE) == list(unicycle_step(0.1, 0.5, -math.pi / 2, *applied[:2], 0.01))
