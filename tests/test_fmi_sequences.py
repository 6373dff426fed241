"""Random FMI call sequences against the standard's state machine, on every FMU kind (native and
python backend, FMI 2.0 and 3.0): an allowed call gives OK, a call the state does not allow gives
fmiError with a message and changes neither the FMU state nor the time, and after fmiFatal only
freeing the instance is accepted (the oracle: tests/fmi_sequences.py).

Each chunk of sequences runs in a process of its own, so that an FMU that aborts or crashes its host
fails the test (with the chunk's seed to replay it) instead of taking the test run down. A few
hundred sequences per kind in the default run; thousands behind the ``slow`` marker.
"""
import json
import subprocess
import sys
from pathlib import Path

import pytest

from dipole_fmu.packaging.backends import BACKENDS, FMUS_BY_NAME, fmu_path

RUNNER = Path(__file__).with_name("fmi_sequences.py")
KINDS = [(backend, fmi) for fmi in (2, 3) for backend in BACKENDS]
STATES = ("instantiated", "initialization mode", "step mode", "terminated", "fatal")


def run_chunks(paths, seeds, count):
    """Run ``count`` sequences for each seed in a process of its own; the summed report."""
    reached = dict.fromkeys(STATES, 0)
    sequences = calls = 0
    for seed in seeds:
        done = subprocess.run([sys.executable, str(RUNNER), str(seed), str(count), *map(str, paths)],
                              capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, (f"the host process died (exit {done.returncode}) in the chunk of seed {seed}: "
                                      f"{done.stderr.strip()[-2000:]}")
        report = json.loads(done.stdout)
        assert report["failed"] == 0, "\n".join(report["failures"])
        sequences += report["sequences"]
        calls += report["calls"]
        for state, n in report["reached"].items():
            reached[state] += n
    return sequences, calls, reached


def fmus_of(fmi3_dir, backend, fmi):
    return [fmu_path(fmi3_dir, name, backend, fmi) for name in FMUS_BY_NAME]


@pytest.mark.parametrize("kind", KINDS, ids=[f"{b}-fmi{v}" for b, v in KINDS])
def test_random_call_sequences_follow_the_standard(fmi3_dir, kind):
    sequences, calls, reached = run_chunks(fmus_of(fmi3_dir, *kind), seeds=(11, 12), count=150)
    assert sequences == 300 and calls > 5000
    assert all(reached[state] > 0 for state in STATES), reached


@pytest.mark.slow
@pytest.mark.parametrize("kind", KINDS, ids=[f"{b}-fmi{v}" for b, v in KINDS])
def test_thousands_of_random_call_sequences_follow_the_standard(fmi3_dir, kind):
    sequences, calls, reached = run_chunks(fmus_of(fmi3_dir, *kind), seeds=range(100, 105), count=500)
    print(f"{kind}: {sequences} sequences, {calls} calls, reaching {reached}")
    assert sequences == 2500
    assert all(reached[state] >= 20 for state in STATES), reached


PROBE = r'''
import ctypes as C, json, os, sys
sys.path.insert(0, sys.argv[1])
from fmi_sequences import Binary, Instance, F3_TYPES
b = Binary(sys.argv[2])
other = Binary(sys.argv[3])
out, msgs = {}, []
v = lambda n: next(x for x in b.model if x.name == n)
i = Instance(b, msgs)
three = b.fmi == 3
if three:  # what this FMU cannot provide is refused at instantiation
    for key, kw in (("event mode", dict(event_mode=True)), ("intermediate", dict(intermediate=1))):
        out[key] = (bool(i.instantiate(True, **kw)), [s for s, _ in msgs])
        del msgs[:]
i.instantiate(True)
init = ([C.c_bool, C.c_double, C.c_double, C.c_bool, C.c_double], False, 0.0, 0.0, False, 0.0) if three else ([],)
i.call(f"fmi{b.fmi}EnterInitializationMode", *init)
i.call(f"fmi{b.fmi}ExitInitializationMode", [])
# every type the model has no variable of, get and set
kinds = [k for k in F3_TYPES if k not in ("Float64", "Int32")] if three else ["Boolean", "String"]
for kind in kinds:
    for setting in (False, True):
        value = [b"x"] if kind == "String" else [None] if kind == "Binary" else [1]
        st, m, _ = i.values(kind, [0], value if setting else None, setting)
        out[f"{'Set' if setting else 'Get'}{kind}"] = (st, m[-1][1] if m else "")
word = "FMUState" if three else "FMUstate"
st, m = i.call(f"fmi{b.fmi}Set{word}", [C.c_void_p], None)
out["SetFMUState(NULL)"] = (st, m[-1][1] if m else "")
j = Instance(other, msgs)  # another FMU's state pointer, never read (one message list: fmpy has one FMI 2.0 logger)
j.instantiate(False)
_, _, foreign = j.get_state()
st, m = i.call(f"fmi{b.fmi}Set{word}", [C.c_void_p], foreign)
out["SetFMUState(foreign)"] = (st, m[-1][1] if m else "")
# a refused doStep moves nothing (FMI 3.0: the time; both: the state)
before = i.snapshot()
for h in (-0.1, float("nan"), float("inf")):
    if three:
        flags = [C.c_bool(), C.c_bool(), C.c_bool(), C.c_double()]
        st, m = i.call("fmi3DoStep", [C.c_double, C.c_double, C.c_bool, C.c_void_p, C.c_void_p, C.c_void_p,
                                      C.c_void_p], 0.0, h, True, *(C.cast(C.byref(f), C.c_void_p) for f in flags))
    else:
        st, m = i.call("fmi2DoStep", [C.c_double, C.c_double, C.c_int], 0.0, h, 1)
    out[f"DoStep {h!r}".replace("'", "")] = (st, i.snapshot() == before)
i.free()
j.free()
# an injected fmiFatal: afterwards every call is refused, and freeing is allowed
f = Binary(sys.argv[4])
k = Instance(f, msgs)
k.instantiate(True)
k.values("Float64" if three else "Real", [next(x.vr for x in f.model if x.name == "fail_time")], [0.01], True)
k.values("Int32" if three else "Integer", [next(x.vr for x in f.model if x.name == "fail_mode")], [4], True)
k.call(f"fmi{b.fmi}EnterInitializationMode", *init)
k.call(f"fmi{b.fmi}ExitInitializationMode", [])
if three:
    flags = [C.c_bool(), C.c_bool(), C.c_bool(), C.c_double()]
    st, _ = k.call("fmi3DoStep", [C.c_double, C.c_double, C.c_bool, C.c_void_p, C.c_void_p, C.c_void_p, C.c_void_p],
                   0.0, 0.1, True, *(C.cast(C.byref(x), C.c_void_p) for x in flags))
else:
    st, _ = k.call("fmi2DoStep", [C.c_double, C.c_double, C.c_int], 0.0, 0.1, 1)
out["fatal"] = st
after = []
for _ in range(3):
    st, m = k.call(f"fmi{b.fmi}Reset", [])
    after.append((st, m[-1][1] if m else ""))
    after.append(k.values("Float64" if three else "Real", [0])[:1] + (None,))
out["after fatal"] = after
k.free()
print(json.dumps(out))
os._exit(0)
'''


@pytest.mark.parametrize("kind", KINDS, ids=[f"{b}-fmi{v}" for b, v in KINDS])
def test_the_calls_that_took_a_host_down_are_refused_with_a_message(fmi3_dir, kind):
    """What the hostile tester broke (pythonfmu3's aborts and segfaults, states, doStep, fatal): every
    kind answers with fmiError and a message, in a process that survives."""
    paths = [fmu_path(fmi3_dir, name, *kind) for name in ("DipoleUnicycleController", "UnicyclePlant",
                                                          "FaultyUnicyclePlant")]
    done = subprocess.run([sys.executable, "-c", PROBE, str(RUNNER.parent), *map(str, paths)], capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    out = json.loads(done.stdout)
    fmi = kind[1]
    types = ["Boolean", "String"] if fmi == 2 else ["Float32", "Int8", "UInt8", "Int16", "UInt16", "UInt32", "Int64",
                                                    "UInt64", "Boolean", "String", "Binary", "Clock"]
    for t in types:
        for call in (f"Get{t}", f"Set{t}"):
            status, message = out[call]
            assert status == 3 and f"fmi{fmi}{call}: value reference 0 is" in message and f"not {t}" in message, call
    assert out["SetFMUState(NULL)"] == [3, f"DipoleUnicycleController: fmi{fmi}Set{'FMUState' if fmi == 3 else 'FMUstate'}"
                                           " refused: null state"]
    assert out["SetFMUState(foreign)"][0] == 3 and "not a state this instance made" in out["SetFMUState(foreign)"][1]
    assert [out[f"DoStep {h}"] for h in (-0.1, "nan", "inf")] == [[3, True]] * 3
    if fmi == 3:
        assert out["event mode"][0] is False and out["intermediate"][0] is False
        assert 3 in out["event mode"][1] and 3 in out["intermediate"][1]
    assert out["fatal"] == 4
    for status, message in out["after fatal"][::2]:
        assert status == 3 and "unusable after" in message and "FreeInstance is allowed" in message
    assert all(status == 3 for status, _ in out["after fatal"][1::2])
