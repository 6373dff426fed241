"""The platforms a native FMU is compiled for, and their toolchains.

FMI 2.0 (:data:`PLATFORMS`):

=============== ========================= ======================================================
platform        binary                    toolchain (how to install it)
=============== ========================= ======================================================
linux64         binaries/linux64/M.so     the machine's C compiler (gcc or cc)
win64           binaries/win64/M.dll      x86_64-w64-mingw32-gcc (Debian gcc-mingw-w64-x86-64),
                                          runtime linked statically: the DLL needs only Windows'
                                          own KERNEL32.dll and msvcrt.dll
darwin64        binaries/darwin64/M.dylib ``zig cc`` (PyPI ziglang) for x86_64 and arm64, merged
                                          into one universal Mach-O by llvm-lipo (Debian llvm):
                                          FMI 2.0 has one darwin64 folder for both Macs
aarch64-linux   binaries/linux64/M.so     aarch64-linux-gnu-gcc (Debian gcc-aarch64-linux-gnu),
                in a separate FMU         FMI 2.0 names no folder for ARM and fmpy on aarch64
                                          loads binaries/linux64
=============== ========================= ======================================================

FMI 3.0 (:data:`FMI3_PLATFORMS`) names a folder for each platform tuple, so one FMU holds them all,
each binary for one architecture (no universal Mach-O): ``x86_64-linux``, ``x86_64-windows``,
``x86_64-darwin``, ``aarch64-darwin`` and ``aarch64-linux``, with the toolchains of the FMI 2.0
platforms above (zig alone for the two darwin tuples).

Every binary is compiled from the same staged sources with the same floating-point flags
(``-ffp-contract=off``, no ``-ffast-math``).
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

from .common import BuildError, c_compiler

#: warnings and floating point: the same for every platform
COMMON_FLAGS = ("-std=c99", "-O2", "-ffp-contract=off", "-Wall", "-Wextra", "-pedantic", "-Werror")
ELF_FLAGS = ("-fPIC", "-shared", "-fvisibility=hidden", "-Wl,-z,defs")


def zig():
    """The ``zig`` executable of PyPI's ziglang, or None."""
    try:
        import ziglang
    except ImportError:
        return shutil.which("zig")
    path = Path(ziglang.__file__).parent / ("zig.exe" if sys.platform == "win32" else "zig")
    return str(path) if path.is_file() else None


def llvm_lipo():
    """``llvm-lipo`` (Debian's llvm puts it in /usr/bin as llvm-lipo-<version>), or None."""
    found = shutil.which("llvm-lipo")
    if found:
        return found
    for folder in os.environ.get("PATH", "").split(os.pathsep):
        for candidate in sorted(Path(folder).glob("llvm-lipo-*"), reverse=True) if Path(folder).is_dir() else ():
            return str(candidate)
    return None


@dataclass(frozen=True)
class Platform:
    """One platform: where its binary goes, and how it is compiled."""

    name: str
    folder: str  # binaries/<folder>/
    suffix: str
    install: str  # what to install when the toolchain is missing
    separate: bool = False  # its own FMU (the aarch64 one: its folder is linux64's)

    def missing(self):
        """Why this platform cannot be built here (None: it can)."""
        if self.name == "linux64":
            try:
                c_compiler()
            except BuildError as exc:
                return str(exc)
            return None
        if self.name == "darwin64":
            if zig() is None:
                return "no zig (pip install ziglang)"
            return None if llvm_lipo() else "no llvm-lipo (Debian: apt-get install llvm)"
        return None if shutil.which(self.compiler) else f"no {self.compiler} ({self.install})"

    @property
    def compiler(self):
        return {"win64": "x86_64-w64-mingw32-gcc", "aarch64-linux": "aarch64-linux-gnu-gcc"}.get(self.name)

    def compile(self, sources: Path, c_files, target: Path, target_name, arch=None):
        """Compile the staged ``sources`` into the shared library ``target``, whose name in the FMU is
        ``target_name`` (a Mach-O library carries its own name); ``arch`` (darwin64 only): one
        architecture, ``x86_64`` or ``aarch64``, instead of the universal library of both."""
        inputs = ["-I", str(sources), *(str(sources / f) for f in c_files)]
        if self.name == "darwin64":  # one Mach-O per architecture, merged unless one is asked for
            thin = []
            for one in (arch,) if arch else ("x86_64", "aarch64"):
                out = target if arch else target.with_suffix(f".{one}.dylib")
                _run([zig(), "cc", "-target", f"{one}-macos", *COMMON_FLAGS, "-fPIC", "-shared", "-fvisibility=hidden",
                      f"-Wl,-install_name,@rpath/{target_name}", *inputs, "-o", str(out)], target)
                thin.append(str(out))
            if arch:
                return target
            _run([llvm_lipo(), "-create", *thin, "-output", str(target)], target)
            for out in thin:
                os.remove(out)
            return target
        if self.name == "win64":
            _run([self.compiler, *COMMON_FLAGS, "-shared", "-static", "-static-libgcc", *inputs, "-lm", "-o",
                  str(target)], target)
            return target
        compiler = c_compiler() if self.name == "linux64" else self.compiler
        _run([compiler, *COMMON_FLAGS, *ELF_FLAGS, *inputs, "-lm", "-o", str(target)], target)
        return target


def _run(cmd, target):
    result = subprocess.run(cmd, capture_output=True, text=True)
    if result.returncode != 0:
        raise BuildError(f"compiling {target.name} failed: {' '.join(cmd[:3])}...: {result.stderr.strip()}")


PLATFORMS = {p.name: p for p in (
    Platform("linux64", "linux64", ".so", "Debian: apt-get install gcc"),
    Platform("win64", "win64", ".dll", "Debian: apt-get install gcc-mingw-w64-x86-64"),
    Platform("darwin64", "darwin64", ".dylib", "pip install ziglang; Debian: apt-get install llvm"),
    Platform("aarch64-linux", "linux64", ".so", "Debian: apt-get install gcc-aarch64-linux-gnu", separate=True),
)}


@dataclass(frozen=True)
class Fmi3Platform:
    """One FMI 3.0 platform tuple (its binary goes into ``binaries/<name>/``), compiled with the
    toolchain of an FMI 2.0 platform (``arch``: the one architecture of a darwin tuple)."""

    name: str
    toolchain: str  # a key of PLATFORMS
    arch: str = None
    separate = False  # every tuple has its own folder in the one FMU

    @property
    def folder(self):
        return self.name

    @property
    def suffix(self):
        return PLATFORMS[self.toolchain].suffix

    def missing(self):
        """Why this platform cannot be built here (None: it can)."""
        if self.arch:  # a thin Mach-O: zig alone
            return None if zig() else "no zig (pip install ziglang)"
        return PLATFORMS[self.toolchain].missing()

    def compile(self, sources: Path, c_files, target: Path, target_name):
        return PLATFORMS[self.toolchain].compile(sources, c_files, target, target_name, self.arch)


FMI3_PLATFORMS = {p.name: p for p in (
    Fmi3Platform("x86_64-linux", "linux64"),
    Fmi3Platform("x86_64-windows", "win64"),
    Fmi3Platform("x86_64-darwin", "darwin64", "x86_64"),
    Fmi3Platform("aarch64-darwin", "darwin64", "aarch64"),
    Fmi3Platform("aarch64-linux", "aarch64-linux"),
)}
#: the platforms of each FMI version (2 or 3), and the one of this machine (x86_64 Linux)
PLATFORMS_BY_FMI = {2: PLATFORMS, 3: FMI3_PLATFORMS}
HOST_PLATFORM = {2: "linux64", 3: "x86_64-linux"}
