"""The generated formulas: committed Python up to date, and C from the same graph equal to it."""
import ctypes
import math
import random

import pytest

from dipole_fmu.packaging import codegen

from dipole_fmu.core import generated_formulas


def test_committed_python_is_what_the_generator_writes():
    assert codegen.GENERATED_PY.read_text() == codegen.python_source(), "run python -m dipole_fmu.packaging.codegen"


@pytest.fixture(scope="module")
def c_formulas(tmp_path_factory):
    from conftest import STRICT_C, compile_c
    work = tmp_path_factory.mktemp("formulas")
    (work / "formulas.c").write_text(codegen.c_source())
    return ctypes.CDLL(str(compile_c(work / "formulas.so", [work / "formulas.c"], *STRICT_C, "-shared", "-fPIC", libs=["-lm"])))


def _ulps(a, b):
    if a == b or (a != a and b != b):  # NaN is NaN
        return 0
    if not (math.isfinite(a) and math.isfinite(b)):
        return math.inf
    return abs(a - b) / math.ulp(max(abs(a), abs(b)))


LARGEST = 1.7976931348623157e308
#: values beyond the ordinary: the saturating products and sums (Brockett's, the polar law's speed
#: bound), overflows, zeros of both signs, infinities and NaN
EXTREMES = (0.0, -0.0, LARGEST, -LARGEST, math.nextafter(LARGEST, 0), 1e300, -1e300, 1e154, -1e154, 5e-324,
            math.inf, -math.inf, math.nan)


def _compare(c_formulas, formula, arguments):
    """The largest difference (ulps) between C and Python over the argument lists."""
    c_function = getattr(c_formulas, formula.name)
    c_function.argtypes = [ctypes.c_double] * len(formula.arguments) + [ctypes.POINTER(ctypes.c_double)]
    python_function = getattr(generated_formulas, formula.name)
    out = (ctypes.c_double * len(formula.results))()
    worst, where = 0, None
    for args in arguments:
        c_function(*args, out)
        for got, expected in zip(out, python_function(*args)):
            if _ulps(got, expected) > worst:
                worst, where = _ulps(got, expected), (args, list(out), python_function(*args))
    return worst, where


@pytest.mark.parametrize("formula", codegen.FORMULAS, ids=lambda f: f.name)
def test_c_equals_python_on_random_inputs(c_formulas, formula):
    # same graph, same order, same libm: the same doubles here (within 4 ulp is what other
    # platforms must reach); inputs across scales, with small turns for the sinc branch
    rng = random.Random(20261214)
    arguments = [[rng.choice([rng.uniform(-1, 1), rng.uniform(-1e3, 1e3), rng.uniform(-1e-6, 1e-6)])
                  for _ in formula.arguments] for _ in range(20000)]
    worst, where = _compare(c_formulas, formula, arguments)
    assert worst == 0, (worst, where)


@pytest.mark.parametrize("formula", codegen.FORMULAS, ids=lambda f: f.name)
def test_c_equals_python_where_values_saturate_overflow_or_are_not_finite(c_formulas, formula):
    # the saturating fmin/fmax paths, divisions by zero, sin/cos/floor of infinities and NaN: the
    # generated Python is as total as C (its helpers), so every input gives the same doubles
    rng = random.Random(20261218)
    arguments = []
    for _ in range(20000):
        args = [rng.choice(EXTREMES) if rng.random() < 0.4 else rng.uniform(-1e3, 1e3) for _ in formula.arguments]
        arguments.append(args)
    worst, where = _compare(c_formulas, formula, arguments)
    assert worst == 0, (worst, where)
    special = [[v] * len(formula.arguments) for v in EXTREMES]  # every argument the same extreme value
    assert _compare(c_formulas, formula, special)[0] == 0


def test_the_saturating_paths_are_reached():
    # Brockett's products saturate at the largest double instead of overflowing (finite inputs,
    # finite outputs), and the polar law's speed is held at u_max: both in C and Python (above)
    u1, u2, h = generated_formulas.brockett_regular(1e-300, 1e300, 1e300, 3.0, 1.0)
    assert (u1, u2, h) == (-1e-300, -LARGEST, 1.0)
    assert generated_formulas.brockett_push_off(0.0, 1e300, 1e300, 1e10, 1e10)[:2] == (-LARGEST, -LARGEST)
    e, _, _, u1, _, branch = generated_formulas.polar_law(-5.0, 0.0, 0.0, 0.0, 0.0, 0.0, 3.0, 6.0, 1.0, 1.0, 1e-9)
    assert (e, u1, branch) == (5.0, 1.0, 1.0)
