"""The pytest plugin of dipole-fmu: co-simulation tests in a user's own test suite.

Installed with the package (entry point ``dipole_fmu`` in the ``pytest11`` group), so every pytest
run in that environment loads it; it imports nothing of the project until a fixture is used.

- ``dipole_fmus``: the built-in FMUs of the chosen backend and FMI version, built once into
  pytest's cache folder (again only when their sources change); ``dipole_fmus.path(name)``.
- ``cosim``: ``cosim(scenario, **overrides)`` runs a scenario (a file, a shipped name or a dict)
  with those FMUs into the test's temporary folder and returns a
  :class:`~dipole_fmu.testing.run.CosimResult` (arrays and the summary).
- the backend and FMI version: ``@pytest.mark.dipole_fmu(backend="python", fmi=3)`` on a test, or
  ``--dipole-backend`` and ``--dipole-fmi`` for the run (default: native, FMI 2.0). Without a C
  compiler the fixtures skip, saying so (both backends compile C when they build).
"""
from __future__ import annotations

import pytest

BACKENDS = ("python", "native")
FMI_VERSIONS = (2, 3)


def pytest_addoption(parser):
    group = parser.getgroup("dipole-fmu", "dipole-fmu co-simulation tests")
    group.addoption("--dipole-backend", choices=BACKENDS, default=None,
                    help="backend of the dipole-fmu FMUs of the cosim and dipole_fmus fixtures (default native)")
    group.addoption("--dipole-fmi", type=int, choices=FMI_VERSIONS, default=None,
                    help="FMI version of the dipole-fmu FMUs of the cosim and dipole_fmus fixtures (default 2)")


def pytest_configure(config):
    config.addinivalue_line("markers", "dipole_fmu(backend=None, fmi=None): the backend ('python' or 'native') and "
                                       "FMI version (2 or 3) of the dipole-fmu FMUs this test co-simulates")


#: how a marker may name the FMI versions
_FMI_NAMES = {**{v: v for v in FMI_VERSIONS}, **{str(v): v for v in FMI_VERSIONS}, **{f"{v}.0": v for v in FMI_VERSIONS}}


def _choice(request):
    """(backend, fmi) for a test: its marker, else the command line, else native FMI 2.0."""
    marker = request.node.get_closest_marker("dipole_fmu")
    kwargs = marker.kwargs if marker is not None else {}
    unknown = set(kwargs) - {"backend", "fmi"}
    if unknown or (marker is not None and marker.args):
        raise pytest.UsageError(f"{request.node.nodeid}: pytest.mark.dipole_fmu takes backend= and fmi= only")
    # a value the marker gives is taken as it is (a falsy one is refused, not replaced by the default)
    backend = kwargs["backend"] if "backend" in kwargs else request.config.getoption("dipole_backend") or "native"
    fmi = kwargs["fmi"] if "fmi" in kwargs else request.config.getoption("dipole_fmi") or 2
    version = _FMI_NAMES.get(fmi) if not isinstance(fmi, bool) and isinstance(fmi, (int, str)) else None
    if backend not in BACKENDS or version is None:
        raise pytest.UsageError(f"{request.node.nodeid}: dipole_fmu(backend={backend!r}, fmi={fmi!r}): the backend is "
                                f"one of {', '.join(BACKENDS)}, the FMI version 2 or 3 (or \"2.0\", \"3.0\")")
    return backend, version


@pytest.fixture(scope="session")
def dipole_fmu_dir(request, tmp_path_factory):
    """Where the fixtures' FMUs are built: pytest's cache folder (kept between runs), else a
    temporary folder of the run."""
    from dipole_fmu.compiler import find_c_compiler
    if find_c_compiler() is None:
        pytest.skip("dipole-fmu: no C compiler (gcc or cc) here: its FMUs are built with one (Debian: apt-get install gcc)")
    cache = getattr(request.config, "cache", None)
    return cache.mkdir("dipole-fmu-fmus") if cache is not None else tmp_path_factory.mktemp("dipole-fmu-fmus")


class DipoleFmus:
    """The built-in FMUs of one backend and FMI version, built on first use."""

    def __init__(self, folder, backend, fmi):
        from dipole_fmu.packaging.backends import FMUS_BY_NAME, BuiltinFmus
        self.folder, self.backend, self.fmi = folder, backend, fmi
        self.names = tuple(FMUS_BY_NAME)
        self._fmus = BuiltinFmus(folder)

    def path(self, name):
        """The FMU file of built-in model ``name`` (built now if missing or stale)."""
        if name not in self.names:
            raise KeyError(f"{name!r} is no dipole-fmu FMU; they are: {', '.join(self.names)}")
        return self._fmus.path(name, self.backend, self.fmi)

    def __repr__(self):
        return f"DipoleFmus({self.backend}, FMI {self.fmi}.0, in {self.folder})"


@pytest.fixture
def dipole_fmus(request, dipole_fmu_dir):
    """The dipole-fmu FMUs of this test's backend and FMI version (``.path(name)``)."""
    backend, fmi = _choice(request)
    return DipoleFmus(dipole_fmu_dir, backend, fmi)


@pytest.fixture
def cosim(request, dipole_fmus, tmp_path):
    """``cosim(scenario, master=None, step=None, stop_time=None, sets=None)``: run a scenario with
    this test's FMUs; returns a :class:`~dipole_fmu.testing.run.CosimResult`."""
    import itertools
    from dipole_fmu.testing.run import run_cosim
    runs = itertools.count(1)

    def run(scenario, **overrides):  # each run into a folder of its own
        return run_cosim(scenario, dipole_fmus.folder, tmp_path / f"cosim{next(runs)}", dipole_fmus.backend,
                         dipole_fmus.fmi, **overrides)
    return run
