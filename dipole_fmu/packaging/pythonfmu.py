"""Build the pythonfmu FMUs (FMI 2.0, with pythonfmu) and the pythonfmu3 FMUs (FMI 3.0, with
pythonfmu3, its fork), self-contained, with a complete modelDescription.

For each FMU the build

1. copies the library modules the FMU needs (:data:`CORE_FILES`) into a package with a
   content-addressed name ``dipole_core_<hash>``, and writes the FMU's script from
   ``fmu_src/fmu_script.py.template`` (FMI 3.0: ``fmu_script3.py.template``) as a module
   ``<Model>_<hash>`` importing that package.  The FMU then runs where dipole_fmu is not
   installed, and FMUs built from different sources never share cached modules in one
   process (Python caches modules by name; FMUs built from the same sources share them
   harmlessly);
2. runs pythonfmu's (or pythonfmu3's) ``FmuBuilder`` (which zips the script, the bundle and its
   binaries);
3. rewrites modelDescription.xml with :func:`complete_model_description` (units,
   descriptions, start values, ModelStructure with true dependencies, InitialUnknowns);
4. replaces the linux64 (FMI 3.0: x86_64-linux) binary by the status shim
   (``fmu_src/fmi2_status_shim.c``, ``fmi3_status_shim.c``, compiled here with the C compiler)
   that forwards to pythonfmu's binary, turns the problems the model logs as errors into
   fmi2Error or fmi3Error and refuses what pythonfmu's binary would crash on (a C compiler is a
   prerequisite: without one the build stops with a one-line :class:`BuildError`, rather than
   ship an FMU with another error contract), and drops pythonfmu's binaries of the other
   platforms (Windows), which have no shim: the FMU declares only the platform where its
   contract holds;
5. validates the result with ``fmpy.validate_fmu`` and refuses to leave an invalid FMU.
"""
import hashlib
import shutil
import string
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass
from pathlib import Path

from ..fmu.interface import FIRST_VALUE_REFERENCE, INTEGER, REAL, value_references
from ..fmu.models import MODELS
from .common import FMUS_BY_NAME, BuildError, FmuSource, c_compiler, fmu_source_dir, place, seal
from .documentation import fmu_documentation
from .model_description import complete_model_description

PACKAGE_ROOT = Path(__file__).resolve().parents[1]

#: Library files bundled into every FMU (relative to the dipole_fmu package): the laws and plants
#: (``core/``) and the FMI-facing models (``fmu/``), every module of both.
CORE_FILES = tuple(sorted(p.relative_to(PACKAGE_ROOT).as_posix() for folder in ("core", "fmu")
                          for p in (PACKAGE_ROOT / folder).glob("*.py")))
#: The build's own modules (what they write into every FMU is part of its source digest).
BUILD_FILES = ("packaging/pythonfmu.py", "packaging/model_description.py", "packaging/documentation.py")
SHIM_INFO = "resources/dipole_shim.txt"


@dataclass(frozen=True)
class PythonFmiVersion:
    """What differs between the FMI 2.0 build (pythonfmu) and the FMI 3.0 one (pythonfmu3)."""

    builder: str  # the module of FmuBuilder
    template: str  # the FMU script's template in fmu_src/
    shim: str  # the status shim's source in fmu_src/
    platform: str  # the binaries/ folder of this machine
    token: str  # the modelDescription attribute the shim checks at instantiation


VERSIONS = {
    2: PythonFmiVersion("pythonfmu.builder", "fmu_script.py.template", "fmi2_status_shim.c", "linux64", "guid"),
    3: PythonFmiVersion("pythonfmu3.builder", "fmu_script3.py.template", "fmi3_status_shim.c", "x86_64-linux",
                        "instantiationToken"),
}
SCRIPT_TEMPLATE = VERSIONS[2].template


def source_digest(source: FmuSource, fmi=2):
    """Content hash of everything that goes into one FMU of FMI version ``fmi`` (library files,
    script template, shim, its documentation's generator)."""
    version = VERSIONS[fmi]
    h = hashlib.sha256(b"" if fmi == 2 else b"fmi3\0")
    for rel in CORE_FILES:
        h.update(rel.encode() + b"\0" + (PACKAGE_ROOT / rel).read_bytes() + b"\0")
    h.update(source.model_name.encode() + b"\0" + (fmu_source_dir() / version.template).read_bytes())
    for rel in (version.shim, "shim_core.h", f"native/fmi{fmi}_not_provided.h"):
        h.update((fmu_source_dir() / rel).read_bytes())
    for rel in BUILD_FILES:  # (its build: the modelDescription, the shim's table, its documentation and icon)
        h.update(rel.encode() + b"\0" + (PACKAGE_ROOT / rel).read_bytes() + b"\0")
    return h.hexdigest()


def export_library(fmi=2):
    """The installed pythonfmu's (pythonfmu3's) binary for this machine, which the status shim forwards to.

    Taken from the installed distribution, not from the FMU its builder wrote: in a process that has
    run a pythonfmu FMU, ``import pythonfmu`` may find the copy of its Python modules that every such
    FMU carries (its binary puts the FMU's resources folder on ``sys.path``), whose builder then finds
    no binaries beside itself and writes an FMU without any (seen in the tests' worker processes)."""
    from importlib import metadata
    package, version = VERSIONS[fmi].builder.split(".")[0], VERSIONS[fmi]
    try:
        path = Path(metadata.distribution(package).locate_file(
            f"{package}/resources/binaries/{version.platform}/libpythonfmu-export.so"))
    except metadata.PackageNotFoundError:
        raise BuildError(f"FMI {fmi}.0 FMUs of the python backend are built with {package}, which is not installed "
                         f"(pip install {package})") from None
    if not path.is_file():
        raise BuildError(f"{package} has no binary for {version.platform} ({path} is missing)")
    return path


def compile_shim(target, fmi=2):
    """Compile the status shim of FMI version ``fmi`` into ``target`` (a shared library)."""
    import fmpy

    compiler = c_compiler()
    headers = Path(fmpy.__file__).parent / "c-code"
    cmd = [compiler, "-shared", "-fPIC", "-O2", "-I", str(headers), str(fmu_source_dir() / VERSIONS[fmi].shim),
           "-ldl", "-pthread", "-o", str(target)]
    result = subprocess.run(cmd, capture_output=True, text=True)
    if result.returncode != 0:
        raise BuildError(f"compiling the status shim failed: {result.stderr.strip()}")
    return True


def bundle_name(digest):
    """Package name of the bundled library for a source digest."""
    return f"dipole_core_{digest[:12]}"


def script_module(model_name, digest):
    """Module name of an FMU's script: unique per source digest, since Python caches modules by
    name and two builds of one FMU from different sources must not share one in a process."""
    return f"{model_name}_{digest[:12]}"


def _stage(source: FmuSource, digest, stage_dir: Path, template=SCRIPT_TEMPLATE):
    package = bundle_name(digest)
    core = stage_dir / package
    for rel in CORE_FILES:
        target = core / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(PACKAGE_ROOT / rel, target)
    (core / "__init__.py").write_text(
        f'"""dipole_fmu library modules bundled into the FMU (source digest {digest[:12]})."""\n')
    script = stage_dir / f"{script_module(source.model_name, digest)}.py"
    template = string.Template((fmu_source_dir() / template).read_text())
    script.write_text(template.substitute(model_name=source.model_name, package=package))
    return script, core


def shim_info(model_class, token, fmi):
    """resources/dipole_shim.txt, what the status shim reads (fmu_src/shim_core.h): the instantiation
    token, the model name, FMI 3.0's time value reference (-1 for FMI 2.0), the value reference of
    the first variable and the variable table (type and name, from that value reference on) the
    shim's messages name."""
    types = {2: {REAL: "Real", INTEGER: "Integer"}, 3: {REAL: "Float64", INTEGER: "Int32"}}[fmi]
    rows = [f"{types[v.type]} {v.name}" for v in model_class.interface]
    time_vr = value_references(model_class.interface)["time"] if fmi == 3 else -1
    return "\n".join([token, model_class.model_name, str(time_vr), str(FIRST_VALUE_REFERENCE), str(len(rows)),
                      *rows]) + "\n"


def _rewrite_zip(fmu_path: Path, replacements, drop=()):
    tmp = fmu_path.with_suffix(".tmp")
    with zipfile.ZipFile(fmu_path) as zin, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            if item.filename in replacements or item.filename in drop:
                continue
            zout.writestr(item, zin.read(item.filename))
        for name, data in replacements.items():
            zout.writestr(name, data)
    tmp.replace(fmu_path)


def _forget_modules(prefixes):
    for name in list(sys.modules):
        if any(name == p or name.startswith(p + ".") for p in prefixes):
            del sys.modules[name]


def build_fmu(model_name, out_dir, fmi=2):
    """Build one FMU of FMI version ``fmi`` (2: pythonfmu, 3: pythonfmu3).

    Parameters
    ----------
    model_name : str
        One of :data:`FMUS_BY_NAME`.
    out_dir : path-like
        Destination directory (created if needed).
    fmi : int
        2 or 3.

    Returns
    -------
    pathlib.Path
        Path of the ``<model_name>.fmu`` written.
    """
    import importlib

    version = VERSIONS[fmi]
    source = FMUS_BY_NAME[model_name]
    model_class = MODELS[model_name]
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    digest = source_digest(source, fmi)
    try:
        builder = importlib.import_module(version.builder).FmuBuilder
    except ImportError:
        raise BuildError(f"{model_name}: FMI {fmi}.0 FMUs of the python backend are built with "
                         f"{version.builder.split('.')[0]}, which is not installed (pip install "
                         f"{version.builder.split('.')[0]})") from None
    with tempfile.TemporaryDirectory(prefix="dipole_fmu_build_") as tmp:
        stage = Path(tmp) / "stage"
        stage.mkdir()
        script, core = _stage(source, digest, stage, version.template)
        target = Path(tmp) / f"{model_name}.fmu"
        path_before = list(sys.path)
        try:
            # (pythonfmu writes the file it is given, pythonfmu3 <model>.fmu into the folder it is given)
            built = builder.build_FMU(script, dest=target if fmi == 2 else Path(tmp) / "built", project_files=[core])
        except Exception as exc:  # pythonfmu raises bare exceptions; name the FMU
            raise BuildError(f"{model_name}: {version.builder.split('.')[0]} build failed: {exc}") from exc
        finally:
            sys.path[:] = path_before
            _forget_modules([script.stem, bundle_name(digest)])
        if fmi == 3:
            shutil.move(str(built), target)
        with zipfile.ZipFile(target) as z:
            xml = z.read("modelDescription.xml")
            linux = f"binaries/{version.platform}/{model_name}.so"
            pythonfmu_binary = export_library(fmi).read_bytes()
            unshimmed = [n for n in z.namelist() if n.startswith("binaries/") and not
                         n.startswith(f"binaries/{version.platform}/")]
        replacements = {
            "modelDescription.xml": complete_model_description(xml, model_class, source.default_experiment),
        }
        shim = Path(tmp) / "shim.so"
        compile_shim(shim, fmi)
        replacements[linux] = shim.read_bytes()
        replacements[f"binaries/{version.platform}/{model_name}.pythonfmu.so"] = pythonfmu_binary
        token = ET.fromstring(replacements["modelDescription.xml"]).get(version.token)
        replacements[SHIM_INFO] = shim_info(model_class, token, fmi)
        info = {"model_name": model_name, "source_digest": digest, "backend": "python", "fmi_version": f"{fmi}.0",
                "bundle": bundle_name(digest), "status_shim": True}
        replacements.update(fmu_documentation(model_class, fmi, digest, "python"))
        _rewrite_zip(target, replacements, drop=unshimmed)
        seal(target, info)
        from fmpy.validation import validate_fmu  # (here: a command that builds nothing starts without fmpy)
        problems = validate_fmu(str(target))
        if problems:
            raise BuildError(f"{model_name}: the built FMU does not validate: " + "; ".join(problems))
        return place(target, out_dir / f"{model_name}.fmu")


#: The backends an FMU is built with: ``python`` (pythonfmu, the default) and ``native`` (C, no
#: Python inside: :mod:`dipole_fmu.packaging.native`).
