"""A co-simulation test of the dipole controller in a loop, as a user writes it in their own suite.

Copy it beside a reference result you trust (here: fig3_reference.csv, made with
``dipole-fmu run fig3_unicycle --backend native --out ref && cp ref/results.csv fig3_reference.csv``)
and run ``pytest``: installing dipole-fmu gave pytest the fixtures ``cosim`` and ``dipole_fmus``.
"""
from pathlib import Path

import pytest

from dipole_fmu.testing import assert_converges, assert_matches_reference, assert_order

REFERENCE = Path(__file__).with_name("fig3_reference.csv")
GAIN = 1.0  # the controller's k of the reference


@pytest.mark.dipole_fmu(backend="native", fmi=2)
def test_the_loop_reaches_the_goal_and_matches_its_reference(cosim):
    result = cosim("fig3_unicycle", sets={"controller.k": GAIN})
    assert_converges(result, tol=1e-3, within=10.0)
    assert_matches_reference(result, REFERENCE, rtol=1e-9, atol=1e-12)


@pytest.mark.dipole_fmu(backend="native", fmi=3)
def test_the_fmi3_fmus_run_the_same_loop(cosim):
    assert_matches_reference(cosim("fig3_unicycle", sets={"controller.k": GAIN}), REFERENCE, rtol=1e-9, atol=1e-12)


def test_the_sampled_loop_converges_to_the_continuous_one_at_first_order(cosim):
    # the deviation at t = 1 s from a fine run falls linearly with the step (a zero-order hold)
    fine = cosim("fig3_unicycle", step=1e-4, stop_time=1.0)
    steps = [4e-3, 2e-3, 1e-3]
    errors = [abs(cosim("fig3_unicycle", step=h, stop_time=1.0).final["plant.x"] - fine.final["plant.x"])
              for h in steps]
    assert_order(errors, steps, order=1.0, tol=0.15)
