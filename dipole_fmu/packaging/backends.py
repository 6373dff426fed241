"""The two backends of every FMU, and where their builds go.

``native`` (C, no Python inside, the default: :mod:`.native`) and ``python`` (pythonfmu:
:mod:`.pythonfmu`, imported when it is asked for), each for FMI 2.0 (the default) and FMI 3.0. :func:`build` makes one FMU of
either, :func:`is_stale` tells whether a built one still matches its sources, and
:class:`BuiltinFmus` gives the built-in FMUs under a folder, building them on first use.

Where they go under an FMU folder ``D``: ``D/<model>.fmu`` (pythonfmu), ``D/native/<model>.fmu``,
and for FMI 3.0 the same under ``D/fmi3/``.
"""
from __future__ import annotations

import functools
import io
import zipfile
from pathlib import Path

from .common import FMUS, FMUS_BY_NAME, BuildError, build_record, refuse_folder

__all__ = ["BACKENDS", "DEFAULT_BACKEND", "FMI_VERSIONS", "BuildError", "BuiltinFmus", "FMUS", "FMUS_BY_NAME",
           "backend_dir", "declared_description", "build", "build_all", "built_digest", "built_info", "current_digest", "fmu_path", "is_stale"]
from .native import FMI_VERSIONS, build_native_fmu, choose_platforms, native_source_digest
from .platforms import HOST_PLATFORM, PLATFORMS_BY_FMI

BACKENDS = ("python", "native")
#: the backend every command, the library entry points and the pytest plugin use unless told
#: otherwise: C, no Python inside (both backends compile C: the python one its status shim)
DEFAULT_BACKEND = "native"


def check_fmi_version(fmi):
    """``fmi`` (2 or 3), or a :class:`BuildError` for another (the scenario loader and the CLI
    parse what users write)."""
    if isinstance(fmi, bool) or fmi not in FMI_VERSIONS:
        raise BuildError(f"unknown FMI version {fmi!r}; choose from 2, 3")
    return int(fmi)


def backend_dir(fmu_dir, backend=DEFAULT_BACKEND, fmi=2):
    """Where the FMUs of a backend and FMI version are under an FMU folder: the folder itself for
    pythonfmu, its ``native/`` subfolder for the native FMUs (a model has one name in both
    backends); FMI 3.0 FMUs the same under ``fmi3/``."""
    root = Path(fmu_dir) if check_fmi_version(fmi) == 2 else Path(fmu_dir) / "fmi3"
    return root if backend == "python" else root / backend


def fmu_path(fmu_dir, model_name, backend=DEFAULT_BACKEND, fmi=2):
    """Path of a built-in FMU of a backend and FMI version under ``fmu_dir``."""
    return backend_dir(fmu_dir, backend, fmi) / f"{model_name}.fmu"


def held_platforms(model_name, fmu_dir, backend=DEFAULT_BACKEND, fmi=2):
    """The platforms the built FMU files of a model hold and that are current (built from today's
    sources): FMI 2.0's native aarch64-linux FMU is a file of its own (``aarch64-linux/``)."""
    digest = current_digest(model_name, backend, fmi)
    path = fmu_path(fmu_dir, model_name, backend, fmi)
    held = []
    for candidate in (path, path.parent / "aarch64-linux" / path.name) if backend == "native" else (path,):
        info = built_info(candidate)
        if info and info.get("source_digest") == digest:
            held += info.get("platforms", [HOST_PLATFORM[fmi]])
    return held


def build(model_name, fmu_dir, backend=DEFAULT_BACKEND, platforms=None, report=None, fmi=2, force=False):
    """Build one FMU of ``backend`` and FMI version ``fmi`` (2 or 3) into its place under
    ``fmu_dir`` (:func:`fmu_path`), unless it is there already, current and for those platforms
    (``force``: build anyway).

    ``platforms`` (native only): the platforms to build (:mod:`.platforms`; default: every one whose
    toolchain is here), added to those the FMU holds (a held platform whose toolchain is not here
    any more is removed, and said); ``report(line)`` hears what was built for which platforms, what
    was up to date, skipped or removed. Returns the FMUs written (none: it was up to date).
    """
    if backend not in BACKENDS:
        raise BuildError(f"unknown backend {backend!r}; choose from {', '.join(BACKENDS)}")
    fmi = check_fmi_version(fmi)
    report = report or (lambda line: None)
    where = refuse_folder(fmu_path(fmu_dir, model_name, backend, fmi))  # (before any work: refused anyway)
    held = held_platforms(model_name, fmu_dir, backend, fmi)
    if backend == "native":
        wanted, skipped = choose_platforms(platforms, fmi)
        if set(wanted) <= set(held) and not force:
            report(f"up to date: {where} ({', '.join(held)})")
            return []
        known = PLATFORMS_BY_FMI[fmi]
        kept = [p for p in held if not known[p].missing()]
        for gone in (p for p in held if p not in kept):
            report(f"removes {gone} from {where}: {known[gone].missing()}")
        chosen = [p for p in known if p in wanted or p in kept]  # (the platforms' own order)
        written = build_native_fmu(model_name, backend_dir(fmu_dir, backend, fmi), chosen, report, fmi)
        for name, why in skipped.items():
            if name not in kept:
                report(f"skipped {model_name} for {name}: {why}")
        return written
    if platforms is not None and list(platforms) != [HOST_PLATFORM[fmi]]:
        raise BuildError(f"--platforms is for the native backend: the pythonfmu FMUs are built for {HOST_PLATFORM[fmi]}")
    if held and not force:
        report(f"up to date: {where} ({HOST_PLATFORM[fmi]})")
        return []
    from .pythonfmu import build_fmu
    path = build_fmu(model_name, backend_dir(fmu_dir, backend, fmi), fmi)
    report(f"built {path} ({HOST_PLATFORM[fmi]})")
    return [path]


def build_all(fmu_dir, names=None, backend=DEFAULT_BACKEND, platforms=None, report=None, fmi=2, force=False):
    """Build the default FMUs (or the named ones) of ``backend`` and FMI version ``fmi`` under
    ``fmu_dir`` where they are not up to date (:func:`build`); returns the paths written."""
    names = names or [f.model_name for f in FMUS if f.default]
    return [path for name in names for path in build(name, fmu_dir, backend, platforms, report, fmi, force)]


def built_info(fmu_path):
    """The build record of an FMU we built (a dict), or None (not built by us, or changed since it
    was built: :func:`~.common.build_record`)."""
    return build_record(fmu_path)


def built_digest(fmu_path):
    """Source digest recorded in a built FMU, or None if it has none (not built by us)."""
    return (built_info(fmu_path) or {}).get("source_digest")


def current_digest(model_name, backend=DEFAULT_BACKEND, fmi=2):
    """The source digest an FMU of ``backend`` and FMI version ``fmi`` built now would record."""
    if backend == "native":
        return native_source_digest(model_name, fmi)
    from .pythonfmu import source_digest
    return source_digest(FMUS_BY_NAME[model_name], fmi)


def is_stale(model_name, fmu_path, backend=DEFAULT_BACKEND, fmi=2):
    """True if ``fmu_path`` is missing, was built from other sources than the current ones, or is
    not as it was built (a member changed, missing or added)."""
    return built_digest(fmu_path) != current_digest(model_name, backend, fmi)


@functools.cache
def declared_description(model_name, fmi=2, backend=DEFAULT_BACKEND):
    """The modelDescription of built-in model ``model_name`` and FMI version ``fmi`` (an fmpy
    ``ModelDescription``) made from its declaration as the builds make it, without building: the
    variables, value references, types, units, starts, default experiment and ModelStructure of
    ``backend``'s FMU (what the scenario loader checks a scenario against; tested equal to the built
    ones): the native one's with its Model Exchange interface and locals, the pythonfmu one's without.
    Its GUID (instantiation token) is ``"declared"``: a built FMU's is its sources' digest."""
    from fmpy import read_model_description

    from .model_description import complete_model_description
    from .native import description_header
    from ..fmu.models import MODELS
    header = description_header(model_name, "declared", [], check_fmi_version(fmi), backend == "native")
    xml = complete_model_description(header,
                                     MODELS[model_name], FMUS_BY_NAME[model_name].default_experiment)
    archive = io.BytesIO()
    with zipfile.ZipFile(archive, "w") as z:
        z.writestr("modelDescription.xml", xml)
    archive.seek(0)
    return read_model_description(archive)


class BuiltinFmus:
    """The built-in FMUs under ``fmu_dir``, as a scenario loader and a runner ask for them:
    :meth:`description` and :meth:`location` answer without building (loading a scenario is pure),
    :meth:`path` gives an FMU of a backend, built on first use and again when its sources changed
    (the runner asks for it, :meth:`dipole_fmu.scenario.Scenario.resolved`); :meth:`parameter_problems`
    checks values with the model's own analysis."""

    names = tuple(FMUS_BY_NAME)
    backends = BACKENDS
    default_backend = DEFAULT_BACKEND
    fmi_versions = FMI_VERSIONS

    def __init__(self, fmu_dir, report=None):
        self.fmu_dir = Path(fmu_dir)
        #: ``report(line)`` hears what a first use builds (the command line says it on stderr)
        self.report = report

    def location(self, name, backend=DEFAULT_BACKEND, fmi=2):
        """Where the FMU file of built-in model ``name``, ``backend`` and FMI version ``fmi`` is (or
        will be, once :meth:`path` built it)."""
        return fmu_path(self.fmu_dir, name, backend, fmi)

    @staticmethod
    def description(name, backend=DEFAULT_BACKEND, fmi=2):
        """The modelDescription of that FMU, from the declaration (:func:`declared_description`)."""
        return declared_description(name, fmi, backend)

    def path(self, name, backend=DEFAULT_BACKEND, fmi=2):
        """The FMU file of built-in model ``name``, ``backend`` and FMI version ``fmi``, built here
        when it is missing or stale."""
        path = fmu_path(self.fmu_dir, name, backend, fmi)
        native, host = backend == "native", HOST_PLATFORM[check_fmi_version(fmi)]
        if is_stale(name, path, backend, fmi) or (native and host not in built_info(path).get("platforms", [])):
            if self.report is not None:
                self.report(f"building {name} ({backend}, FMI {fmi}.0) for {host} into {path.parent}")
            build(name, self.fmu_dir, backend, [host] if native else None, fmi=fmi)  # what a run needs here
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
