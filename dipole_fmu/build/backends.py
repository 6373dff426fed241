"""The two backends of every FMU, and where their builds go.

``python`` (pythonfmu, the default: :mod:`.pythonfmu`) and ``native`` (C, no Python inside:
:mod:`.native`). :func:`build` makes one FMU of either, :func:`is_stale` tells whether a built one
still matches its sources, and :class:`BuiltinFmus` gives the built-in FMUs under a folder,
building them on first use.
"""
from __future__ import annotations

import json
import zipfile
from pathlib import Path

from .common import BUILD_INFO, FMUS, FMUS_BY_NAME, BuildError

__all__ = ["BACKENDS", "DEFAULT_BACKEND", "BuildError", "BuiltinFmus", "FMUS", "FMUS_BY_NAME", "backend_dir", "build",
           "build_all", "built_digest", "built_info", "current_digest", "fmu_path", "is_stale"]
from .native import build_native_fmu, native_source_digest
from .pythonfmu import build_fmu, source_digest

BACKENDS = ("python", "native")
DEFAULT_BACKEND = "python"


def backend_dir(fmu_dir, backend=DEFAULT_BACKEND):
    """Where the FMUs of a backend are under an FMU folder: the folder itself for pythonfmu, its
    ``native/`` subfolder for the native FMUs (a model has one name in both backends)."""
    return Path(fmu_dir) if backend == "python" else Path(fmu_dir) / backend


def fmu_path(fmu_dir, model_name, backend=DEFAULT_BACKEND):
    """Path of a built-in FMU of a backend under ``fmu_dir``."""
    return backend_dir(fmu_dir, backend) / f"{model_name}.fmu"


def build(model_name, fmu_dir, backend=DEFAULT_BACKEND, platforms=None, report=None):
    """Build one FMU of ``backend`` into its place under ``fmu_dir`` (:func:`fmu_path`).

    ``platforms`` (native only): the platforms to build (:mod:`.platforms`; default: every one whose
    toolchain is here); ``report(line)`` hears what was built and skipped. Returns the FMUs written.
    """
    if backend not in BACKENDS:
        raise BuildError(f"unknown backend {backend!r}; choose from {', '.join(BACKENDS)}")
    if backend == "native":
        return build_native_fmu(model_name, backend_dir(fmu_dir, backend), platforms, report)
    if platforms is not None and list(platforms) != ["linux64"]:
        raise BuildError("--platforms is for the native backend: the pythonfmu FMUs are built for linux64")
    path = build_fmu(model_name, fmu_dir)
    if report is not None:
        report(f"built {path}")
    return [path]


def build_all(fmu_dir, names=None, backend=DEFAULT_BACKEND, platforms=None, report=None):
    """Build the default FMUs (or the named ones) of ``backend`` under ``fmu_dir``; returns their paths."""
    names = names or [f.model_name for f in FMUS if f.default]
    return [path for name in names for path in build(name, fmu_dir, backend, platforms, report)]


def built_info(fmu_path):
    """The build record of an FMU we built (a dict), or None (not built by us)."""
    try:
        with zipfile.ZipFile(fmu_path) as z:
            return json.loads(z.read(BUILD_INFO))
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        return None


def built_digest(fmu_path):
    """Source digest recorded in a built FMU, or None if it has none (not built by us)."""
    return (built_info(fmu_path) or {}).get("source_digest")


def current_digest(model_name, backend=DEFAULT_BACKEND):
    """The source digest an FMU of ``backend`` built now would record."""
    if backend == "native":
        return native_source_digest(model_name)
    return source_digest(FMUS_BY_NAME[model_name])


def is_stale(model_name, fmu_path, backend=DEFAULT_BACKEND):
    """True if ``fmu_path`` is missing or was built from other sources than the current ones."""
    return built_digest(fmu_path) != current_digest(model_name, backend)


class BuiltinFmus:
    """The built-in FMUs under ``fmu_dir``, as a scenario loader asks for them: :meth:`path` gives an
    FMU of a backend, built on first use and again when its sources changed; :meth:`parameter_problems`
    checks values with the model's own analysis."""

    names = tuple(FMUS_BY_NAME)
    backends = BACKENDS
    default_backend = DEFAULT_BACKEND

    def __init__(self, fmu_dir):
        self.fmu_dir = Path(fmu_dir)

    def path(self, name, backend=DEFAULT_BACKEND):
        """The FMU file of built-in model ``name`` and ``backend``."""
        path = fmu_path(self.fmu_dir, name, backend)
        native = backend == "native"
        if is_stale(name, path, backend) or (native and "linux64" not in built_info(path).get("platforms", [])):
            build(name, self.fmu_dir, backend, ["linux64"] if native else None)  # what a run needs here
        return path

    @staticmethod
    def parameter_problems(model_name, values):
        """The problems (readable strings) of parameter ``values`` for our model ``model_name``,
        as the FMU would refuse them at initialization; [] for a model that is not ours."""
        from ..fmu.models import MODELS
        model_class = MODELS.get(model_name)
        if model_class is None:
            return []
        model = model_class()
        model.values.update(values)
        model.changed_parameters()
        return list(model.parameter_problems())
