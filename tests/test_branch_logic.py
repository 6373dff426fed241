"""The branch logic exists once in Python and once in C (native FMUs): the same decisions on the
same long random sequences of the quantities it decides on."""
import ctypes
import math
import random

import pytest

from dipole_fmu.packaging.common import fmu_source_dir
from dipole_fmu.core import brockett, unicycle


class UnicycleBranchParameters(ctypes.Structure):
    _fields_ = [("epsilon", ctypes.c_double), ("epsilon_exit", ctypes.c_double), ("align_tol", ctypes.c_double),
                ("r_stop", ctypes.c_double), ("heading_mode", ctypes.c_int)]


@pytest.fixture(scope="module")
def branch_logic(tmp_path_factory):
    from conftest import STRICT_C, compile_c
    library = compile_c(tmp_path_factory.mktemp("branch_logic") / "branch_logic.so",
                        [fmu_source_dir() / "native" / "branch_logic.c"], *STRICT_C, "-shared", "-fPIC", libs=["-lm"])
    lib = ctypes.CDLL(str(library))
    lib.unicycle_decide_branch.argtypes = [ctypes.c_int, ctypes.c_double, ctypes.c_double, ctypes.c_double,
                                           ctypes.c_int, ctypes.c_double, ctypes.POINTER(UnicycleBranchParameters)]
    lib.brockett_next_branch.argtypes = [ctypes.c_int, ctypes.c_double, ctypes.c_double, ctypes.c_double]
    return lib


def _near(rng, thresholds, spread):
    """A value on, just around or far from one of the thresholds (either sign)."""
    t = rng.choice(thresholds)
    value = rng.choice([t, math.nextafter(t, math.inf), math.nextafter(t, -math.inf), t + rng.uniform(-spread, spread),
                        rng.uniform(-10 * spread, 10 * spread), 0.0])
    return value * rng.choice([1, -1])


@pytest.mark.parametrize("heading_mode", [unicycle.PAPER_HEADING, unicycle.EXACT_HEADING])
def test_unicycle_decisions_are_the_same_in_c(branch_logic, heading_mode):
    rng = random.Random(8 + heading_mode)
    g = unicycle.UnicycleGains(epsilon=1e-2, epsilon_exit=0.5, align_tol=0.05, r_stop=1e-3, heading_mode=heading_mode)
    params = UnicycleBranchParameters(g.epsilon, g.epsilon_exit, g.align_tol, g.r_stop, g.heading_mode)
    py_branch = c_branch = unicycle.UNSET
    previous = None
    seen = set()
    for step in range(200_000):
        if step % 5000 == 0:  # restart now and then, as after a reset
            py_branch = c_branch = unicycle.UNSET
            previous = None
        r = abs(_near(rng, [g.r_stop, 1.0], 1e-3))
        d = _near(rng, [g.epsilon, g.epsilon_exit, 2.0], 1e-2)
        misalignment = _near(rng, [g.align_tol, math.pi], 1e-2)
        py_branch = unicycle.decide_branch(py_branch, r, d, misalignment, previous, g)
        c_branch = branch_logic.unicycle_decide_branch(c_branch, r, d, misalignment, previous is not None,
                                                       previous or 0.0, ctypes.byref(params))
        assert py_branch == c_branch, (step, r, d, misalignment, previous)
        seen.add(py_branch)
        previous = d
    assert seen == ({0, 1, 2, 3} if heading_mode else {0, 1, 3})  # every branch was decided


def test_brockett_decisions_are_the_same_in_c(branch_logic):
    rng = random.Random(17)
    band = 0.05
    py_branch = c_branch = brockett.UNSET
    seen = set()
    for step in range(200_000):
        if step % 5000 == 0:
            py_branch = c_branch = brockett.UNSET
        x1 = _near(rng, [band, 0.0, 1e-300], 1e-3)
        x3 = rng.choice([_near(rng, [band * abs(x1), 1e300], 1e-3), 1e308, 0.0])
        py_branch = brockett.next_branch(py_branch, x1, x3, band)
        c_branch = branch_logic.brockett_next_branch(c_branch, x1, x3, band)
        assert py_branch == c_branch, (step, x1, x3)
        seen.add(py_branch)
    assert seen == {0, 1}
