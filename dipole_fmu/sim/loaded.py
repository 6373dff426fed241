"""FMUs extracted and loaded once per process, keyed by their content.

A parameter sweep instantiates the same FMUs thousands of times in one process.  Extracting an
FMU for every instance and loading a fresh copy of its library (a new path each time) grew the
process by ~0.3 MB an instance until loading failed.  :func:`load_fmu` extracts each FMU once,
under a folder named by the SHA-256 of the file, so that every instance of it uses the same
library path (the dynamic loader then maps it once); the cache is keyed by the content, not the
path, so an FMU rebuilt in place is extracted anew, never served from the old copy.  The cache
holds its own handle to each library, so fmpy's ``freeInstance`` (which also unloads the library)
never unmaps code that other instances, or pythonfmu's interpreter state, still use.  The folders
go at exit; those of a process that ended without its exit handlers (named by its process id) are
removed by the next process's first extraction.
"""
from __future__ import annotations

import atexit
import ctypes
import hashlib
import io
import os
import shutil
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path

from fmpy import extract, platform, platform_tuple, read_model_description, sharedLibraryExtension
from ..errors import FmuLoadError


@dataclass(frozen=True)
class LoadedFmu:
    """An FMU extracted and its library loaded (its co-simulation interface's, else its model
    exchange interface's)."""

    path: Path
    digest: str
    unzip_dir: str
    model_description: object
    library_path: str
    library: ctypes.CDLL


_LOADED = {}
_FOLDERS = []

#: The largest FMU file, and the most its members may unpack to (a zip bomb is refused).
MAX_FMU_FILE_BYTES = 1 << 30
MAX_FMU_UNPACKED_BYTES = 1 << 30


def file_digest(path):
    """SHA-256 of a file, in hex."""
    with open(path, "rb") as f:
        return hashlib.file_digest(f, "sha256").hexdigest()


#: extraction folders: <temp>/dipole_fmu_<process id>_<digest>_<random>
_PREFIX = "dipole_fmu_"
#: an SSP archive's (:func:`dipole_fmu.scenario.ssp.read_ssp`): <temp>/dipole_fmu_ssp_<process id>_<random>
SSP_PREFIX = "dipole_fmu_ssp_"


def load_fmu(path):
    """The :class:`LoadedFmu` of an ``.fmu`` file, extracted and loaded on first use.

    Raises
    ------
    FmuLoadError
        Not a zip file, no valid modelDescription, neither a co-simulation nor a model-exchange
        interface, or no binary for this platform (or one that does not load).
    """
    path = Path(path)
    try:
        if path.stat().st_size > MAX_FMU_FILE_BYTES:
            raise FmuLoadError(f"{path}: larger than {MAX_FMU_FILE_BYTES:,} bytes")
        data = path.read_bytes()  # hashed and extracted from the same bytes
    except OSError as exc:
        raise FmuLoadError(f"{path}: cannot read: {exc.strerror}") from None
    digest = hashlib.sha256(data).hexdigest()
    loaded = _LOADED.get(digest)
    if loaded is not None:
        return loaded
    if not _FOLDERS:
        remove_orphaned_extractions()  # (once a process, at its first extraction)
    folder = tempfile.mkdtemp(prefix=f"{_PREFIX}{os.getpid()}_{digest[:12]}_")
    try:
        loaded = _load(path, data, digest, folder)
    except BaseException:
        shutil.rmtree(folder, ignore_errors=True)
        raise
    _FOLDERS.append(folder)
    _LOADED[digest] = loaded
    return loaded


def _load(path, data, digest, folder):
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as archive:
            unpacked = sum(info.file_size for info in archive.infolist())
            if unpacked > MAX_FMU_UNPACKED_BYTES:  # sizes are enforced while reading, too
                raise FmuLoadError(f"{path}: unpacks to {unpacked:,} bytes, more than {MAX_FMU_UNPACKED_BYTES:,}")
            outside = next((n for n in archive.namelist() if not member_inside(n)), None)
            if outside is not None:
                raise FmuLoadError(f"{path}: member {outside!r} is not a path inside the FMU (an absolute path, "
                                   "a drive, a backslash or '..'): refused")
        extract(io.BytesIO(data), unzipdir=folder)
        md = read_model_description(folder)
    except (zipfile.BadZipFile, OSError) as exc:
        raise FmuLoadError(f"{path}: not a readable FMU (zip) file: {exc}") from None
    except FmuLoadError:
        raise
    except Exception as exc:  # fmpy raises XML and validation errors alike
        raise FmuLoadError(f"{path}: invalid modelDescription.xml: {type(exc).__name__}: "
                           + " ".join(str(exc).split())[:300]) from None
    interface = md.coSimulation or md.modelExchange  # (which one an instance needs, the instance checks)
    if interface is None:
        raise FmuLoadError(f"{path}: {md.modelName} has neither a CoSimulation nor a ModelExchange interface")
    here = platform_tuple if str(md.fmiVersion).startswith("3") else platform  # FMI 3.0's folders: x86_64-linux, ...
    library = Path(folder) / "binaries" / here / (interface.modelIdentifier + sharedLibraryExtension)
    if not library.is_file():
        raise FmuLoadError(f"{path}: no binary for this platform ({here}): "
                           f"binaries/{here}/{library.name} is missing")
    try:
        handle = ctypes.CDLL(str(library))
    except OSError as exc:
        raise FmuLoadError(f"{path}: binaries/{here}/{library.name} does not load: {exc}") from None
    return LoadedFmu(path, digest, folder, md, str(library), handle)


_OTHER_LIBRARIES = {}


def interface_library(loaded, identifier):
    """The path and handle of the library of an FMU's interface whose modelIdentifier is
    ``identifier``: the loaded one, or (an FMU whose two interfaces have libraries of their own) the
    other, loaded once."""
    library = Path(loaded.library_path)
    if library.name == identifier + sharedLibraryExtension:
        return loaded.library_path, loaded.library
    key = (loaded.digest, identifier)
    if key not in _OTHER_LIBRARIES:
        other = library.with_name(identifier + sharedLibraryExtension)
        try:
            _OTHER_LIBRARIES[key] = (str(other), ctypes.CDLL(str(other)))
        except OSError as exc:
            raise FmuLoadError(f"{loaded.path}: binaries/{library.parent.name}/{other.name} does not load: "
                               f"{exc}") from None
    return _OTHER_LIBRARIES[key]


def member_inside(name):
    """Whether zip member ``name`` unpacks inside the folder it is unpacked into: a relative path of
    forward slashes, no drive, no ``..`` (the FMI standard's rule for an FMU's paths)."""
    return not (name.startswith("/") or "\\" in name or ":" in name or ".." in name.split("/"))


def loaded_count():
    """How many distinct FMUs this process has loaded."""
    return len(_LOADED)


def remove_extractions():
    """Remove the extraction folders (the libraries stay mapped; called at exit)."""
    while _FOLDERS:
        shutil.rmtree(_FOLDERS.pop(), ignore_errors=True)


def remove_orphaned_extractions():
    """Remove the extraction folders (FMUs' and SSP archives') of processes that ended without their
    exit handlers (killed, aborted, ``os._exit``: a sweep's ended workers, say), named by their
    process id; returns how many."""
    removed = 0
    try:
        entries = list(os.scandir(tempfile.gettempdir()))  # (a scan of names: a glob of the folder took 10 ms)
    except OSError:
        return 0
    for entry in entries:
        pid = _owner(entry.name)
        if pid is not None and pid != os.getpid() and not _process_exists(pid):
            shutil.rmtree(entry.path, ignore_errors=True)
            removed += 1
    return removed


def _owner(name):
    """The process id in the name of an extraction folder, or None (not one)."""
    for prefix, underscores in ((SSP_PREFIX, 4), (_PREFIX, 4)):
        if name.startswith(prefix):
            pid = name[len(prefix):].split("_", 1)[0]
            return int(pid) if pid.isdigit() and name.count("_") >= underscores else None
    return None


def _process_exists(pid):
    """Whether a process ``pid`` runs: signal 0 on POSIX (no psutil import, 10 ms, on every run's
    first extraction), psutil elsewhere."""
    if os.name != "posix":
        import psutil
        return psutil.pid_exists(pid)
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # (another user's)
        return True
    return True


atexit.register(remove_extractions)
