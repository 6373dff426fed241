"""The parameter checks exist once in Python (``core/``, through each model's declaration) and once
in C (each native model's ``model_parameter_problems``): the same problems, word for word, for the
same long random sets of parameter values near and across every bound, for every model."""
import math
import random

import pytest
from fmpy.fmi1 import FMICallException

from dipole_fmu.fmu.interface import FIXED, INTEGER, PARAMETER, TUNABLE
from dipole_fmu.fmu.models import MODELS
from dipole_fmu.sim.instance import FmuInstance

#: values that sit on, just beside or far from the bounds the checks use
EDGES = (0.0, -0.0, 1.0, -1.0, 2.0, 0.5, 5e-324, 1e-9, 1e300, -1e300, math.pi / 2, 1.7976931348623157e308,
         math.nextafter(2.0, 0.0), math.nextafter(math.pi / 2, 0.0), math.nextafter(math.pi / 2, 4.0))


def _values(model_class, rng):
    """A random parameter set: each parameter at its start, an edge value, a multiple of another's, or random."""
    parameters = [v for v in model_class.interface if v.causality == PARAMETER and v.variability in (FIXED, TUNABLE)]
    reals = [v.start for v in parameters if v.type != INTEGER]
    values = {}
    for var in parameters:
        if var.type == INTEGER:
            values[var.name] = rng.choice([var.start, var.start, -1, 0, 1, 2, 3, 7])
            continue
        values[var.name] = rng.choice([var.start, var.start, rng.choice(EDGES), rng.choice(reals) * rng.choice([0.5, 2.0]),
                                       rng.uniform(-3, 3)])
    return values


def _python_problems(model_class, values):
    model = model_class()
    model.values.update(values)
    model.changed_parameters()
    return "; ".join(model.parameter_problems())


@pytest.mark.parametrize("name", [n for n, m in MODELS.items() if m.built_by_default])
def test_c_refuses_the_same_parameters_with_the_same_words(native_fmu, name):
    rng = random.Random(len(name))
    model_class = MODELS[name]
    seen = set()
    f = FmuInstance(native_fmu(name), "checks")
    try:
        for _ in range(400):
            values = _values(model_class, rng)
            expected = _python_problems(model_class, values)
            try:
                f.initialize(**values)
                got = ""
            except FMICallException:
                got = f.messages[-1][2]
            assert got == (f"{name}: {expected}" if expected else ""), values
            seen.add(bool(expected))
            f.fmu.reset()  # the starts again, for the next set
    finally:
        f.free()
    checked = model_class.role == "controller" or model_class.problems is not None
    assert seen == ({True, False} if checked else {False})  # (a plant without checks takes every finite value)
