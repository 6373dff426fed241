"""Shared fixtures: the four FMUs, built once per test session."""
import pytest

from dipole_fmu.fmi.build import FMUS_BY_NAME, build_all


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory):
    """Directory with the four freshly built FMUs."""
    out = tmp_path_factory.mktemp("fmus")
    build_all(out, list(FMUS_BY_NAME))
    return out


@pytest.fixture(scope="session")
def fmu(fmu_dir):
    """Path of a built FMU by model name."""
    return lambda name: fmu_dir / f"{name}.fmu"
