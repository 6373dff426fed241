"""What both builds share: the FMUs there are (:data:`FMUS`), the build record, the C compiler,
and the one error a build raises."""
from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from ..compiler import find_c_compiler
from ..errors import BuildError

#: the build record inside every FMU we build (model name, source digest, backend)
BUILD_INFO = "resources/dipole_fmu_build.json"


@dataclass(frozen=True)
class FmuSource:
    """One FMU: its model (a key of :data:`~dipole_fmu.fmu.models.MODELS`) and a default
    experiment for standalone runs."""

    model_name: str
    default_experiment: dict
    default: bool = True  # built by ``dipole-fmu build`` without --fmu


def _fmus():
    from ..fmu.models import MODELS
    return tuple(FmuSource(name, dict(m.default_experiment), m.built_by_default) for name, m in MODELS.items())


#: every FMU, one a model (from the models' declarations)
FMUS = _fmus()
FMUS_BY_NAME = {f.model_name: f for f in FMUS}


def fmu_source_dir():
    """Directory of the FMU sources (``fmu_src/``, installed as ``dipole_fmu.fmu_src``)."""
    return Path(str(resources.files("dipole_fmu.fmu_src")))


def c_compiler():
    """Path of the C compiler (Python's own ``CC``, else gcc or cc on PATH).

    Raises
    ------
    BuildError
        If there is none: the build needs one for the status shim.
    """
    compiler = find_c_compiler()
    if compiler is None:
        raise BuildError("no C compiler found (tried $CC of this Python, gcc and cc on PATH): the FMUs' "
                         "status shim is compiled at build time; install one (Debian: apt-get install gcc)")
    return compiler
