"""The FMUs through fmpy's FMU2Slave and FMU3Slave: equal to the library, exact plants, isolation, state."""
import math
import os
from pathlib import Path

import pytest
from fmpy.fmi1 import FMICallException

from dipole_fmu.sim.instance import FmuInstance
from dipole_fmu.core.brockett import BrockettGains, brockett_law
from dipole_fmu.core.unicycle import UnicycleGains, dipole_output, unicycle_law
from dipole_fmu.core.plants import brockett_step, unicycle_step

UNICYCLE_POINTS = [(0.1, 0.5, -math.pi / 2), (-1.0, 2.0, 0.3), (0.0, 0.0, 0.0), (0.0, 0.0, 1.0),
                   (1.0, 0.0, math.pi / 2), (3.0, -2.0, 7.0), (1e-12, 1e-12, -2.0)]
BROCKETT_POINTS = [(1.0, 1.0, 1.0), (0.0, 1.0, 1.0), (-0.3, 0.2, 0.0), (1e-9, -1.0, 2.0), (0.0, 0.0, 0.0)]


@pytest.fixture(scope="module")
def fmu(fmu_of_each_kind):
    """Every test here runs on the pythonfmu and on the native FMU of each model, FMI 2.0 and 3.0."""
    return fmu_of_each_kind


@pytest.fixture
def instance(fmu):
    made = []

    def make(name, instance_name="inst"):
        inst = FmuInstance(fmu(name), instance_name)
        made.append(inst)
        return inst
    yield make
    for inst in made:
        inst.free()


@pytest.mark.parametrize("mode", [0, 1])
def test_unicycle_controller_outputs_equal_the_library(instance, mode):
    params = dict(k=1.7, epsilon=0.05, x_goal=0.2, y_goal=-0.1, theta_goal=0.4, heading_mode=mode)
    c = instance("DipoleUnicycleController")
    c.initialize(**params)
    g = UnicycleGains(**params)
    for q in UNICYCLE_POINTS:
        c.set(x=q[0], y=q[1], theta=q[2])  # outputs must reflect the inputs just set
        u1, u2, h, d, branch = c.get("u1", "u2", "h", "d", "branch")
        ref = unicycle_law(*q, g, branch=-1)
        assert (u1, u2, h, d, branch) == tuple(ref)
        assert all(math.isfinite(v) for v in (u1, u2, h, d))
        c.doStep(0.0, 1e-3)
        c.fmu.reset()
        c.initialize(**params)


def test_brockett_controller_outputs_equal_the_library(instance):
    params = dict(k=4.0, k1=1.5, k2=2.0, k3=0.5, band=0.01)
    c = instance("DipoleBrockettController")
    c.initialize(**params)
    g = BrockettGains(**params)
    for q in BROCKETT_POINTS:
        c.fmu.reset()
        c.initialize(**params)
        c.set(x1=q[0], x2=q[1], x3=q[2])
        out = c.get("u1", "u2", "h", "branch")
        assert tuple(out) == tuple(brockett_law(*q, g))
        assert all(math.isfinite(v) for v in out)


def test_controller_is_direct_feedthrough(instance):
    c = instance("DipoleUnicycleController")
    c.initialize()
    c.set(x=-1.0, y=0.5, theta=0.0)
    first = c.get("u1", "u2")
    c.set(x=2.0, y=-0.5, theta=1.0)  # no doStep in between
    second = c.get("u1", "u2")
    assert first != second
    assert second[0] == math.tanh(math.hypot(2.0, -0.5))


@pytest.mark.parametrize("name,x0,step", [
    ("UnicyclePlant", dict(x0=0.3, y0=-0.2, theta0=1.0), unicycle_step),
    ("BrockettPlant", dict(x1_0=0.3, x2_0=-0.2, x3_0=1.0), brockett_step),
])
def test_plant_doStep_equals_the_closed_form(instance, name, x0, step):
    p = instance(name)
    p.initialize(**x0)
    outs = ("x", "y", "theta") if name == "UnicyclePlant" else ("x1", "x2", "x3")
    state = tuple(x0.values())
    assert tuple(p.get(*outs)) == state  # initial outputs come from the parameters
    t = 0.0
    for u, dt in [((1.0, 0.5), 0.1), ((-0.5, 2.0), 0.25), ((0.0, -1.0), 0.05), ((2.0, 0.0), 1.0)]:
        p.set(u1=u[0], u2=u[1])
        assert tuple(p.get(*outs)) == state  # plant outputs do not depend on the inputs
        p.doStep(t, dt)
        t += dt
        state = step(*state, *u, dt)
        assert tuple(p.get(*outs)) == state


def test_closed_loop_through_fmus_has_dh_dt_equal_minus_k_h(instance):
    """Sampled-data loop at h = 1e-4: h(t) follows h0 exp(-k t) up to O(step)."""
    k, dt = 1.3, 1e-4
    c, p = instance("DipoleUnicycleController", "c"), instance("UnicyclePlant", "p")
    c.initialize(k=k)
    p.initialize(x0=0.1, y0=0.5, theta0=-math.pi / 2)
    h0 = dipole_output(0.1, 0.5, -math.pi / 2)
    worst = 0.0
    for i in range(int(2.0 / dt)):
        x, y, th = p.get("x", "y", "theta")
        c.set(x=x, y=y, theta=th)
        u1, u2, h, branch = c.get("u1", "u2", "h", "branch")
        assert branch == 0
        worst = max(worst, abs(h - h0 * math.exp(-k * i * dt)))
        p.set(u1=u1, u2=u2)
        c.doStep(i * dt, dt)
        p.doStep(i * dt, dt)
    assert worst < 5e-3


def test_two_instances_with_different_parameters_do_not_interfere(instance):
    a, b = instance("DipoleUnicycleController", "a"), instance("DipoleUnicycleController", "b")
    a.initialize(k=1.0)
    b.initialize(k=5.0, x_goal=1.0)
    q = (0.3, 0.4, 0.2)
    a.set(x=q[0], y=q[1], theta=q[2])
    b.set(x=q[0], y=q[1], theta=q[2])
    assert tuple(a.get("u1", "u2")) == unicycle_law(*q, UnicycleGains(k=1.0))[:2]
    assert tuple(b.get("u1", "u2")) == unicycle_law(*q, UnicycleGains(k=5.0, x_goal=1.0))[:2]
    pa, pb = instance("UnicyclePlant", "pa"), instance("UnicyclePlant", "pb")
    pa.initialize(x0=0.0, theta0=0.0)
    pb.initialize(x0=5.0)
    pa.set(u1=1.0, u2=0.0)
    pa.doStep(0.0, 1.0)
    assert pa.get("x")[0] == 1.0 and pb.get("x")[0] == 5.0


def test_reset_restores_the_initial_state(instance):
    p = instance("BrockettPlant")
    p.initialize(x1_0=2.0)
    p.set(u1=1.0, u2=1.0)
    p.doStep(0.0, 0.5)
    assert p.get("x1")[0] == 2.5
    p.fmu.reset()
    if p.fmi_version == 2:  # FMI 2.0 has no values before initialization mode
        with pytest.raises(FMICallException) as info:
            p.get("x1")
        assert info.value.status == 3 and "fmi2GetReal: not allowed in instantiated" in p.last_message()
        p.fmu.enterInitializationMode()
    assert p.get("x1", "x2", "x3") == [1.0, 1.0, 1.0]  # back to the start values
    p.fmu.reset()
    p.initialize(x1_0=2.0)
    assert p.get("x1")[0] == 2.0


@pytest.mark.parametrize("name,inputs,outs", [
    ("UnicyclePlant", dict(u1=0.7, u2=-1.3), ("x", "y", "theta")),
    ("BrockettPlant", dict(u1=0.7, u2=-1.3), ("x1", "x2", "x3")),
])
def test_get_set_fmu_state_round_trips_the_plant_exactly(instance, name, inputs, outs):
    p = instance(name)
    p.initialize()
    p.set(**inputs)
    p.doStep(0.0, 0.3)
    saved_out = p.get(*outs)
    state = p.get_state()
    blob = p.serialize_state(state)
    p.doStep(0.3, 0.4)
    after = p.get(*outs)
    p.set_state(state)
    assert p.get(*outs) == saved_out
    p.doStep(0.3, 0.4)
    assert p.get(*outs) == after  # bit for bit
    restored = p.deserialize_state(blob)
    p.set_state(restored)
    assert p.get(*outs) == saved_out
    p.free_state(state)
    p.free_state(restored)


@pytest.mark.parametrize("name,params,word", [
    ("DipoleUnicycleController", dict(k=-1.0), "k"),
    ("DipoleUnicycleController", dict(epsilon=0.0), "epsilon"),
    ("DipoleBrockettController", dict(k=2.0, k1=1.0), "k1"),
    ("DipoleBrockettController", dict(band=-0.1), "band"),
    ("UnicyclePlant", dict(x0=math.nan), "x0"),
])
def test_bad_parameters_are_refused_at_initialization(instance, name, params, word):
    c = instance(name)
    with pytest.raises(FMICallException):
        c.initialize(**params)
    assert any(word in m[2] and "parameter" in m[2] for m in c.messages), c.messages


# A pose on D = 0 (band), and one next to it where |D| is outside epsilon but inside epsilon_exit:
# a fresh decision there is the regular branch, a latched band stays.
BAND_POSE = (0.0, 1.0, math.pi / 2)
NEAR_BAND_POSE = (0.0, 1.0, math.pi / 2 + 0.01)


def test_do_step_commits_the_branch_of_the_outputs_read_before_it(instance):
    # Gauss-Seidel order: the plant reads u at x(k), steps, the controller gets x(k+1) and steps.
    # The branch committed is the one of x(k), whose outputs the plant used.
    g = UnicycleGains()
    assert unicycle_law(*BAND_POSE, g).branch == 1 and unicycle_law(*NEAR_BAND_POSE, g).branch == 0
    c = instance("DipoleUnicycleController")
    c.initialize()
    c.set(x=BAND_POSE[0], y=BAND_POSE[1], theta=BAND_POSE[2])
    assert c.get("branch") == [1]
    c.set(x=NEAR_BAND_POSE[0], y=NEAR_BAND_POSE[1], theta=NEAR_BAND_POSE[2])
    c.doStep(0.0, 1e-3)
    latched = unicycle_law(*NEAR_BAND_POSE, g, branch=1, previous_d=unicycle_law(*BAND_POSE, g).d)
    assert tuple(c.get("u1", "u2", "h", "d", "branch")) == tuple(latched) and latched.branch == 1


# Two poses in the regular branch with D of opposite signs (|D| = 0.5 > epsilon): after one, the
# other means the band was stepped over between two samples, which only the committed D tells.
D_PLUS_POSE, D_MINUS_POSE = (0.0, 1.0, 1.74), (0.0, 1.0, 1.4)


def test_do_step_without_a_read_commits_the_branch_of_the_current_inputs(instance):
    g = UnicycleGains()
    plus, minus = unicycle_law(*D_PLUS_POSE, g), unicycle_law(*D_MINUS_POSE, g)
    assert plus.branch == minus.branch == 0 and plus.d > 0.1 and minus.d < -0.1
    c = instance("DipoleUnicycleController")
    c.initialize()
    c.set(x=D_PLUS_POSE[0], y=D_PLUS_POSE[1], theta=D_PLUS_POSE[2])
    c.doStep(0.0, 1e-3)  # nothing read since initialization: the current inputs decide
    c.set(x=D_MINUS_POSE[0], y=D_MINUS_POSE[1], theta=D_MINUS_POSE[2])
    assert c.get("branch") == [1]  # D changed sign since the committed D: the band


def test_outputs_read_in_initialization_are_not_committed(instance):
    # an importer reads outputs during initialization (inputs at their start values 0), sets the
    # inputs only after it and steps without reading: doStep decides on those inputs
    c = instance("DipoleUnicycleController")
    for call, _, args in c.initialization_calls(0.0, None):
        c.call(call, *args)
    c.set(x_goal=1.0, y_goal=1.0)
    c.get("u1", "u2", "d")  # at (0, 0, 0): D = 4 in the goal frame
    c.call(f"{c.prefix}ExitInitializationMode")
    c.set(x=2.0, y=1.0, theta=math.pi)  # D = -4 here: a committed D = 4 would fake a sign change
    c.doStep(0.0, 1e-3)
    g = UnicycleGains(x_goal=1.0, y_goal=1.0)
    now = unicycle_law(2.0, 1.0, math.pi, g)
    assert c.get("branch") == [unicycle_law(2.0, 1.0, math.pi, g, now.branch, previous_d=now.d).branch] == [0]


def test_outputs_read_twice_in_one_step_commit_the_last_read(instance):
    g = UnicycleGains()
    c = instance("DipoleUnicycleController")
    c.initialize()
    c.set(x=NEAR_BAND_POSE[0], y=NEAR_BAND_POSE[1], theta=NEAR_BAND_POSE[2])
    assert c.get("branch") == [0]
    c.set(x=BAND_POSE[0], y=BAND_POSE[1], theta=BAND_POSE[2])
    assert c.get("branch") == [1]  # the last read, at the band pose, is what the others use
    c.doStep(0.0, 1e-3)
    c.set(x=NEAR_BAND_POSE[0], y=NEAR_BAND_POSE[1], theta=NEAR_BAND_POSE[2])
    assert c.get("branch") == [unicycle_law(*NEAR_BAND_POSE, g, 1, previous_d=0.0).branch] == [1]


def test_state_round_trip_keeps_the_read_not_yet_committed(instance):
    c = instance("DipoleUnicycleController")
    c.initialize()
    c.set(x=BAND_POSE[0], y=BAND_POSE[1], theta=BAND_POSE[2])
    c.get("branch")
    c.set(x=NEAR_BAND_POSE[0], y=NEAR_BAND_POSE[1], theta=NEAR_BAND_POSE[2])
    state = c.serialize_state(c.get_state())
    c.fmu.reset()
    c.initialize()
    c.set_state(c.deserialize_state(state))
    c.doStep(0.0, 1e-3)
    assert c.get("branch") == [1]


@pytest.mark.parametrize("form", ["file:///", "file://localhost/", "file:/"])
def test_the_python_fmu_takes_every_form_of_a_resource_uri(fmu_dir, tmp_path, form):
    # RFC 8089's forms of a file URI, percent-encoded (the folder has a space and a '%'); pythonfmu's
    # binary itself strips "file://" only and decodes nothing: the shim hands it the folder decoded
    import shutil
    import urllib.parse
    import zipfile
    from ctypes import byref
    from fmpy import read_model_description
    from fmpy.fmi2 import FMU2Slave, fmi2CoSimulation
    from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2CallbackAllocateMemoryTYPE, \
        fmi2CallbackFreeMemoryTYPE
    from fmpy.fmi1 import calloc, free
    folder = tmp_path / "an FMU 100%"
    with zipfile.ZipFile(fmu_dir / "UnicyclePlant.fmu") as z:
        z.extractall(folder)
    md = read_model_description(folder)
    said = []
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(lambda env, name, status, category, message: said.append(message))
    callbacks.allocateMemory, callbacks.freeMemory = fmi2CallbackAllocateMemoryTYPE(calloc), fmi2CallbackFreeMemoryTYPE(free)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=str(folder), modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="p")
    uri = form + urllib.parse.quote(str(folder / "resources").lstrip("/"))
    fmu.component = fmu.fmi2Instantiate(b"p", fmi2CoSimulation, md.guid.encode(), uri.encode(), byref(callbacks),
                                        False, False)
    assert fmu.component is not None, said
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    vr = {v.name: v.valueReference for v in md.modelVariables}
    start = {v.name: float(v.start) for v in md.modelVariables if v.name in ("x0", "y0", "theta0")}
    fmu.setReal([vr["u1"], vr["u2"]], [1.0, 0.25])
    fmu.doStep(0.0, 0.5)
    assert fmu.getReal([vr["x"], vr["y"], vr["theta"]]) == list(
        unicycle_step(start["x0"], start["y0"], start["theta0"], 1.0, 0.25, 0.5))  # (the model ran)
    fmu.terminate()
    fmu.freeInstance()
    shutil.rmtree(folder)



def test_a_host_without_callbacks_gets_an_instance_or_a_null_never_a_crash(fmu_of_each_kind):
    # FMI 2.0 requires the callbacks and FMI 3.0 allows no logger: the native FMUs run without
    # either (they allocate with the C library and log to no one); the pythonfmu FMU 2.0 needs the
    # callbacks to hand pythonfmu, and refuses the instance (NULL) instead of calling through NULL
    from dipole_fmu.sim.loaded import load_fmu
    path = fmu_of_each_kind("UnicyclePlant")
    loaded = load_fmu(path)
    md = loaded.model_description
    fmi3, native = md.fmiVersion.startswith("3"), "/native/" in str(path)
    if fmi3:
        from fmpy.fmi3 import FMU3Slave, fmi3InstanceEnvironment, fmi3IntermediateUpdateCallback, \
            fmi3LogMessageCallback
        fmu = FMU3Slave(guid=md.instantiationToken, unzipDirectory=loaded.unzip_dir,
                        modelIdentifier=md.coSimulation.modelIdentifier, instanceName="p",
                        libraryPath=loaded.library_path)
        resources = os.path.join(loaded.unzip_dir, "resources") + os.sep
        fmu.component = fmu.fmi3InstantiateCoSimulation(b"p", md.instantiationToken.encode(), resources.encode(),
                                                        False, False, False, False, None, 0, fmi3InstanceEnvironment(),
                                                        fmi3LogMessageCallback(), fmi3IntermediateUpdateCallback())
    else:
        from fmpy.fmi2 import FMU2Slave, fmi2CoSimulation
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=loaded.unzip_dir, modelIdentifier=md.coSimulation.modelIdentifier,
                        instanceName="p", libraryPath=loaded.library_path)
        uri = Path(loaded.unzip_dir, "resources").as_uri()
        fmu.component = fmu.fmi2Instantiate(b"p", fmi2CoSimulation, md.guid.encode(), uri.encode(), None, False, False)
    if not fmi3 and not native:
        assert not fmu.component
        return
    assert fmu.component
    if not fmi3:
        fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    fmu.doStep(0.0, 0.1)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    with pytest.raises(FMICallException):  # a refusal still returns its status, logged to no one
        (fmu.setFloat64 if fmi3 else fmu.setReal)([vr["u1"]], [math.nan])
    fmu.terminate()
    fmu.freeInstance()
