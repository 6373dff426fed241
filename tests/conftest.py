"""Shared fixtures: the FMUs, built once per test session."""
import os
import sys

import pytest

from dipole_fmu.fmi.build import FMUS_BY_NAME, build_all


def pytest_sessionfinish(session, exitstatus):
    session.config.dipole_exit_status = int(exitstatus)


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config):
    # A process that loaded several pythonfmu 0.7.0 binaries can abort in interpreter
    # finalization, after the tests ran and were reported (README, "Known pythonfmu 0.7.0
    # behaviour"): leave with pytest's own exit status instead.
    status = getattr(config, "dipole_exit_status", None)
    if status is not None:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(status)


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory):
    """Directory with every FMU, freshly built (the test-support one included)."""
    out = tmp_path_factory.mktemp("fmus")
    build_all(out, list(FMUS_BY_NAME))
    return out


@pytest.fixture(scope="session")
def fmu(fmu_dir):
    """Path of a built FMU by model name."""
    return lambda name: fmu_dir / f"{name}.fmu"
