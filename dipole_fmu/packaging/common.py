"""What both builds share: the FMUs there are (:data:`FMUS`), the build record, the C compiler,
and the one error a build raises."""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import zipfile
import zlib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from ..compiler import find_c_compiler
from ..errors import BuildError

#: the build record inside every FMU we build (model name, source digest, backend, and the SHA-256
#: of every other member: :func:`seal`)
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


def seal(fmu_path, info):
    """Add the build record ``info`` to the built FMU ``fmu_path`` (a zip holding every other member
    already), with the SHA-256 of each member under ``contents``: :func:`build_record` checks them, so
    that an FMU changed since (a truncated binary) is not taken for a built one."""
    with zipfile.ZipFile(fmu_path) as z:
        contents = {i.filename: hashlib.sha256(z.read(i)).hexdigest() for i in z.infolist() if not i.is_dir()}
    if BUILD_INFO in contents:
        raise BuildError(f"{fmu_path}: holds a build record before it is sealed")
    with zipfile.ZipFile(fmu_path, "a", zipfile.ZIP_DEFLATED) as z:
        z.writestr(BUILD_INFO, json.dumps({**info, "contents": contents}, indent=2))


#: the build records found, by the FMU file's path and stat (a file changed since is read again)
_RECORDS = {}


def build_record(fmu_path):
    """The build record (a dict) of an FMU we built and that is as built: every member there with the
    bytes :func:`seal` recorded, no other; None otherwise (missing, not ours, damaged, changed).
    Checked once a process for each state of the file (its path, inode, size and modification time:
    a sweep or a test session asks thousands of times)."""
    try:
        st = os.stat(fmu_path)
    except OSError:
        return None
    key = (os.fspath(fmu_path), st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns)
    if key not in _RECORDS:
        _RECORDS[key] = _read_build_record(fmu_path)
    return _RECORDS[key]


def _read_build_record(fmu_path):
    try:
        with zipfile.ZipFile(fmu_path) as z:
            record = json.loads(z.read(BUILD_INFO))
            members = [i for i in z.infolist() if not i.is_dir() and i.filename != BUILD_INFO]
            contents = record.get("contents") if isinstance(record, dict) else None
            if not isinstance(contents, dict) or sorted(contents) != sorted(i.filename for i in members):
                return None
            if any(hashlib.sha256(z.read(i)).hexdigest() != contents[i.filename] for i in members):
                return None
    except (OSError, KeyError, ValueError, EOFError, RuntimeError, NotImplementedError, zipfile.BadZipFile,
            zlib.error):  # (what reading a damaged zip raises: the FMU is not as built)
        return None
    return record


def refuse_folder(final):
    """``final`` (a Path), where an FMU is to be written, unless a folder (or a link to one) is there:
    a :class:`BuildError` naming it (a build would otherwise move the FMU into it)."""
    final = Path(final)
    if final.is_dir():
        raise BuildError(f"{final}: a folder is where the FMU goes; move it away or build into another folder")
    return final


def place(built, final):
    """Move the built FMU file ``built`` to ``final`` (created or replaced at once: a reader sees the
    old file or the new one); a folder there, or a link to one, is refused (:class:`BuildError`),
    not filled."""
    final = refuse_folder(final)
    final.parent.mkdir(parents=True, exist_ok=True)
    partial = final.with_name(f".{final.name}.{os.getpid()}.partial")  # (beside it: the same file system)
    try:
        shutil.copyfile(built, partial)
        os.replace(partial, final)  # (a link there is replaced, not followed)
    finally:
        partial.unlink(missing_ok=True)
    return final
