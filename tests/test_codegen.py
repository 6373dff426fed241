"""The generated formulas: committed Python up to date, and C from the same graph equal to it."""
import ctypes
import math
import random

import pytest

from dipole_fmu.build import codegen

from dipole_fmu.core import generated_formulas


def test_committed_python_is_what_the_generator_writes():
    assert codegen.GENERATED_PY.read_text() == codegen.python_source(), "run python -m dipole_fmu.build.codegen"


@pytest.fixture(scope="module")
def c_formulas(tmp_path_factory):
    from conftest import STRICT_C, compile_c
    work = tmp_path_factory.mktemp("formulas")
    (work / "formulas.c").write_text(codegen.c_source())
    return ctypes.CDLL(str(compile_c(work / "formulas.so", [work / "formulas.c"], *STRICT_C, "-shared", "-fPIC", libs=["-lm"])))


def _ulps(a, b):
    if a == b:
        return 0
    return abs(a - b) / math.ulp(max(abs(a), abs(b)))


@pytest.mark.parametrize("formula", codegen.FORMULAS, ids=lambda f: f.name)
def test_c_equals_python_on_random_inputs(c_formulas, formula):
    # same graph, same order, same libm: the same doubles here (within 4 ulp is what other
    # platforms must reach); inputs across scales, with small turns for the sinc branch
    rng = random.Random(20261214)
    c_function = getattr(c_formulas, formula.name)
    c_function.argtypes = [ctypes.c_double] * len(formula.arguments) + [ctypes.POINTER(ctypes.c_double)]
    python_function = getattr(generated_formulas, formula.name)
    out = (ctypes.c_double * len(formula.results))()
    worst = 0
    for _ in range(20000):
        args = [rng.choice([rng.uniform(-1, 1), rng.uniform(-1e3, 1e3), rng.uniform(-1e-6, 1e-6)])
                for _ in formula.arguments]
        c_function(*args, out)
        for got, expected in zip(out, python_function(*args)):
            worst = max(worst, _ulps(got, expected))
    assert worst == 0, worst
