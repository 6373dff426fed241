"""Co-simulation tests for users of the FMUs: run a scenario, assert on the loop.

Installing dipole-fmu makes its pytest plugin available (:mod:`.plugin`: the fixtures
``dipole_fmus`` and ``cosim``, the marker ``dipole_fmu(backend=..., fmi=...)`` and the options
``--dipole-backend`` and ``--dipole-fmi``); the assertions work in any test::

    from dipole_fmu.testing import assert_converges, assert_matches_reference, assert_order

Each assertion raises :class:`CosimAssertionError` with a message naming the variable, the time and
the numbers.
"""
from .assertions import (Comparison, CosimAssertionError, assert_converges, assert_matches_reference, assert_order,
                         compare_with_reference, observed_order)
from .run import CosimResult, run_cosim

__all__ = ["Comparison", "CosimAssertionError", "CosimResult", "assert_converges", "assert_matches_reference",
           "assert_order", "compare_with_reference", "observed_order", "run_cosim"]
