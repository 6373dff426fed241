"""Shared fixtures: the FMUs, built once per test session."""
import os
import shutil
import subprocess
import sys
from pathlib import Path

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


#: what the C of the native FMUs and of the formulas is compiled with
STRICT_C = ("-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-O2", "-ffp-contract=off")


def compile_c(target, sources, *flags, libs=()):
    """Compile C ``sources`` into ``target`` with the machine's C compiler (skip without one);
    ``libs`` (``-lm``) come after the sources, as the linker needs them."""
    gcc = shutil.which("gcc") or shutil.which("cc")
    if gcc is None:
        pytest.skip("no C compiler (gcc or cc) on this machine")
    subprocess.run([gcc, *map(str, flags), *map(str, sources), *libs, "-o", str(target)], check=True,
                   capture_output=True)
    return target


def edited_fmu(source, target, edit):
    """Copy an FMU, replacing members: ``edit(name, data)`` returns the new bytes of each member."""
    import zipfile
    with zipfile.ZipFile(source) as zin, zipfile.ZipFile(target, "w") as zout:
        for item in zin.infolist():
            zout.writestr(item, edit(item.filename, zin.read(item)))
    return target


@pytest.fixture(scope="session")
def fmu(fmu_dir):
    """Path of a built FMU by model name."""
    return lambda name: fmu_dir / f"{name}.fmu"


#: The offline build kit of the third-party FMI tools (read-only, beside the repository).
FMI_CHECKERS_KIT = Path(os.environ.get("DIPOLE_FMI_CHECKERS_KIT",
                                       Path(__file__).resolve().parents[2] / "shared" / "tools" / "fmi-checkers"))
FMI_TOOLS = {  # tool -> (build script of the kit, folder under the cache prefix)
    "fmuCheck.linux64": ("build.sh", "bin"),
    "fmusim": ("build.sh", "bin"),
    "OMSimulator": ("build-omsimulator.sh", "omsimulator/bin"),
}


def _fmi_tool(name):
    """Path of a third-party FMI tool: on PATH, in the kit's cache, or built there now (cached)."""
    found = shutil.which(name)
    if found:
        return Path(found)
    prefix = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "fmi-checkers"
    script, folder = FMI_TOOLS[name]
    path = prefix / folder / name
    built = ""
    if not path.is_file() and (FMI_CHECKERS_KIT / script).is_file():
        # CI (.ci/run) builds the tools before the tests; here a missing one is built now (cached)
        r = subprocess.run(["bash", str(FMI_CHECKERS_KIT / script)], capture_output=True, text=True)
        built = f"; the kit's build failed: {' '.join(r.stderr.split())[-300:]}" if r.returncode else ""
    if path.is_file():
        return path
    reason = (f"{name} is not built: run bash {FMI_CHECKERS_KIT / script} (the kit of "
              f"../shared/tools/fmi-checkers){built}")
    if os.environ.get("DIPOLE_REQUIRE_FMI_TOOLS"):
        pytest.fail(reason)
    pytest.skip(reason)


@pytest.fixture(scope="session")
def fmi_tool():
    """``fmi_tool(name)``: path of fmuCheck.linux64, fmusim or OMSimulator (skips if unavailable,
    fails instead when DIPOLE_REQUIRE_FMI_TOOLS is set, as in CI)."""
    return _fmi_tool


@pytest.fixture(autouse=True)
def close_figures():
    """Close the matplotlib figures a test made (make_figures returns them open)."""
    yield
    if "matplotlib.pyplot" in sys.modules:
        sys.modules["matplotlib.pyplot"].close("all")


@pytest.fixture(scope="session")
def feedthrough_fmu(tmp_path_factory):
    """The Reference-FMUs' Feedthrough model (every FMI type as input, output and parameter) as an
    FMI 2.0 co-simulation FMU, compiled from the kit's Reference-FMUs sources: a third-party FMU."""
    import tarfile
    import zipfile
    archive = next(FMI_CHECKERS_KIT.glob("Reference-FMUs-*.tar.gz"), None)
    if archive is None:
        reason = f"no Reference-FMUs sources in {FMI_CHECKERS_KIT}"
        pytest.fail(reason) if os.environ.get("DIPOLE_REQUIRE_FMI_TOOLS") else pytest.skip(reason)
    work = tmp_path_factory.mktemp("feedthrough")
    with tarfile.open(archive) as tar:
        top = tar.getnames()[0].split("/")[0]
        wanted = [m for m in tar.getmembers() if m.name.split("/")[1:2] in (["include"], ["src"], ["Feedthrough"])]
        tar.extractall(work, members=wanted, filter="data")
    src = work / top
    (work / "all.c").write_text('#define FMI_VERSION 2\n#include "fmi2Functions.c"\n#include "model.c"\n'
                                '#include "cosimulation.c"\n')
    library = compile_c(work / "Feedthrough.so", [work / "all.c"], "-shared", "-fPIC", "-O2", "-DDISABLE_PREFIX",
                        "-I", src / "include", "-I", src / "src", "-I", src / "Feedthrough")
    fmu = work / "Feedthrough.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        z.write(src / "Feedthrough" / "FMI2.xml", "modelDescription.xml")
        z.write(library, "binaries/linux64/Feedthrough.so")
    return fmu
