"""Shared fixtures: the FMUs, built once per test session."""
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from dipole_fmu.packaging.backends import BACKENDS, FMUS_BY_NAME, build_all, fmu_path
from dipole_fmu.packaging.platforms import HOST_PLATFORM

pytest_plugins = ["pytester"]  # the pytest plugin's own tests run pytest in pytest

# hypothesis fails an example that takes over 200 ms by default: a loaded machine's scheduling, not
# the code under test; the examples' hang guard is the test's own
from hypothesis import settings as _hypothesis_settings  # noqa: E402

_hypothesis_settings.register_profile("dipole", deadline=None)
_hypothesis_settings.load_profile("dipole")


#: the third-party co-simulation engines a test of these modules runs (besides the tools of fmi_tool)
_ENGINES = ("ecos", "container", "libcosim", "omsimulator")


def pytest_collection_modifyitems(config, items):
    """The layers: ``external`` (a third-party tool or engine runs our FMUs), ``emulated`` (wine or
    qemu runs a binary of another platform); ``slow``: the tests of the cross-built binaries, and
    where a test is marked (over ~5 s)."""
    for item in items:
        name = item.name.lower()
        if "fmi_tool" in getattr(item, "fixturenames", ()) or (
                item.path.name == "test_interop.py" and any(e in name for e in _ENGINES)):
            item.add_marker(pytest.mark.external)
        if "hosts" in getattr(item, "fixturenames", ()) and "another_platform" in name:
            item.add_marker(pytest.mark.emulated)
        if "cross_dir" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.slow)


def pytest_sessionfinish(session, exitstatus):
    session.config.dipole_exit_status = int(exitstatus)


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config):
    # A process that loaded several pythonfmu 0.7.0 binaries can abort in interpreter
    # finalization, after the tests ran and were reported (README, "Known pythonfmu 0.7.0
    # behaviour"): leave with pytest's own exit status instead.
    status = getattr(config, "dipole_exit_status", None)
    if status is not None:
        for module in ("dipole_fmu.scenario.ssp", "dipole_fmu.sim.loaded"):  # atexit does not run after os._exit
            if module in sys.modules:
                sys.modules[module].remove_extractions()  # the FMUs this process unpacked
        if "dipole_fmu.sim.loaded" in sys.modules:  # and those of the processes it started that were killed
            sys.modules["dipole_fmu.sim.loaded"].remove_orphaned_extractions()
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(status)


def _build_fmus(out, fmi, platforms):
    """Every FMU of both backends and FMI version ``fmi`` (the test-support ones included) under
    ``out``, the native ones for ``platforms`` (None: every platform whose toolchain is here)."""
    build_all(out, list(FMUS_BY_NAME), "python", fmi=fmi)
    build_all(out, list(FMUS_BY_NAME), "native", platforms, fmi=fmi)


#: what the session's FMU folders are built by (name -> build(folder)), in the order they are wanted
BUILDS = {"fmi2": lambda out: _build_fmus(out, 2, [HOST_PLATFORM[2]]),
          "fmi3": lambda out: _build_fmus(out, 3, [HOST_PLATFORM[3]])}


def _test_cache():
    """The tests' cache folder (``~/.cache/dipole-fmu/test-fmus``), kept across test sessions."""
    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "dipole-fmu" / "test-fmus"


def _build_cached(which, out):
    """Fill ``out`` as :data:`BUILDS` ``[which]`` does, by way of a folder of the tests' cache kept
    across test sessions (``session-<key>/<which>``, one per checkout and interpreter): ``build_all``
    rebuilds there only the FMUs whose sources changed (the others are "up to date"), under a lock
    (two test runs of one checkout build it one after the other), then the folder is copied."""
    import fcntl
    import hashlib
    from importlib import metadata
    versions = [metadata.version(p) for p in ("pythonfmu", "pythonfmu3")]  # (their builders write the python FMUs)
    key = hashlib.sha256(repr((str(Path(__file__).resolve().parents[1]), sys.prefix, versions)).encode())
    cache = _test_cache() / f"session-{key.hexdigest()[:12]}"
    cache.mkdir(parents=True, exist_ok=True)
    os.utime(cache)
    for old in _test_cache().glob("session-*"):  # those of checkouts unused for a month (~6 MB each)
        if old != cache and time.time() - old.stat().st_mtime > 30 * 86400:
            shutil.rmtree(old, ignore_errors=True)
    with open(cache / f"{which}.lock", "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        BUILDS[which](cache / which)
        shutil.copytree(cache / which, out, dirs_exist_ok=True)


def _built_once(tmp_path_factory, name):
    """The folder :data:`BUILDS` ``[name]`` fills, made once a test session (from the FMUs of
    :func:`_build_cached`, rebuilt only where their sources changed): by the first pytest-xdist
    worker that asks for it (the others wait on a lock, in the folder the workers share; one that would
    wait builds another folder meanwhile, so that two workers build at once), then copied, so that
    each worker's tests may change their own copy."""
    import fcntl
    worker = os.environ.get("PYTEST_XDIST_WORKER")
    root = tmp_path_factory.getbasetemp().parent if worker else tmp_path_factory.getbasetemp()

    def build(which, wait):
        shared = root / f"built-{which}"
        with open(root / f"built-{which}.lock", "a") as lock:
            try:
                fcntl.flock(lock, fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
            except BlockingIOError:
                return None  # another worker is building it
            if not (shared / ".complete").is_file():
                shutil.rmtree(shared, ignore_errors=True)
                _build_cached(which, shared)
                (shared / ".complete").touch()
        return shared

    shared = build(name, wait=False)
    if shared is None:  # being built by another worker: build the next one meanwhile, then wait
        for other in BUILDS:
            if other != name and not (root / f"built-{other}" / ".complete").is_file():
                build(other, wait=False)
                break
        shared = build(name, wait=True)
    return shared


def _copy_built(shared, out):
    shutil.copytree(shared, out, dirs_exist_ok=True, ignore=shutil.ignore_patterns(".complete"))
    return out


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory):
    """Directory with every FMI 2.0 FMU of both backends, freshly built for this machine's platform
    (the test-support ones included): pythonfmu ones in it, native ones in its native/ subfolder.
    Built once a session (:func:`_built_once`), each worker's its own copy."""
    shared = _built_once(tmp_path_factory, "fmi2")
    return _copy_built(shared, tmp_path_factory.mktemp("fmus"))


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


@pytest.fixture(scope="session")
def c_host(tmp_path_factory):
    """The project's C test host (tests/c_host/fmi_host.c), compiled."""
    import fmpy
    return compile_c(tmp_path_factory.mktemp("c_host") / "fmi2_host", [Path(__file__).parent / "c_host" / "fmi_host.c"],
                     "-O2", "-Wall", "-I", Path(fmpy.__file__).parent / "c-code", libs=["-ldl"])


def cli_in_process(*args, cwd=None, figures=False):
    """``dipole-fmu ARGS`` in this process (no interpreter start-up: ~1 s a call saved), as a
    ``subprocess.CompletedProcess`` with its exit status and what it printed; ``cwd`` is the working
    folder meanwhile. A test of how the process itself ends (signals, exit codes of the console
    script) runs the real command instead. A ``run`` draws its figures only with ``figures=True``
    (~1.5 s a run; the figures' own tests and the shipped scenarios' runs ask for them)."""
    import contextlib
    import io
    from dipole_fmu.cli import main
    if args and args[0] == "run" and not figures and "--no-figures" not in args:
        args = (*args, "--no-figures")
    out, err = io.StringIO(), io.StringIO()
    before = os.getcwd()
    try:
        if cwd is not None:
            os.chdir(cwd)
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = main([str(a) for a in args])
            except SystemExit as exc:  # argparse's usage errors and --help
                code = exc.code if isinstance(exc.code, int) else 2
    finally:
        os.chdir(before)
    return subprocess.CompletedProcess(["dipole-fmu", *map(str, args)], code, out.getvalue(), err.getvalue())


def pythonfmu_exit_abort(completed, fmu_path):
    """A host run of a pythonfmu 0.7 FMU that ended in its known exit-time abort (SIGABRT from glibc's
    heap checks after the last FMI call; README, "Known pythonfmu 0.7.0 behaviour"): the caller then
    checks the output whole. Never for a native FMU."""
    from fmpy import read_model_description
    tool = read_model_description(str(fmu_path)).generationTool or ""
    return completed.returncode in (-6, 134) and "pythonfmu" in tool.lower() and "pythonfmu3" not in tool.lower()


def driven_outputs(fmu_path, outputs, inputs, steps=50, h=0.01):
    """The ``outputs`` of an FMU over ``steps`` steps of ``h``, its ``inputs`` set to sin(k + i)
    before each: how a test tells two builds of one FMU apart (or not)."""
    import math
    from dipole_fmu.sim.instance import FmuInstance
    with FmuInstance(fmu_path, "driven") as f:
        f.initialize()
        values = []
        for k in range(steps):
            f.set(**{n: math.sin(k + i) for i, n in enumerate(inputs)})
            values.append(f.get(*outputs))
            f.doStep(k * h, h)
    return values


def edited_fmu(source, target, edit):
    """Copy an FMU, replacing members: ``edit(name, data)`` returns the new bytes of each member."""
    import zipfile
    with zipfile.ZipFile(source) as zin, zipfile.ZipFile(target, "w") as zout:
        for item in zin.infolist():
            zout.writestr(item, edit(item.filename, zin.read(item)))
    return target


@pytest.fixture(scope="session")
def fmu(fmu_dir):
    """Path of a built pythonfmu FMU by model name."""
    return lambda name: fmu_path(fmu_dir, name, "python")


@pytest.fixture(scope="session")
def native_fmu(fmu_dir):
    """Path of a built native FMU by model name."""
    return lambda name: fmu_path(fmu_dir, name, "native")


@pytest.fixture(scope="module", params=BACKENDS)
def fmu_of_each_backend(request, fmu_dir):
    """Path of a built FMU by model name, once per backend (a test using it runs for each)."""
    return lambda name: fmu_path(fmu_dir, name, request.param)


@pytest.fixture(scope="session")
def fmi3_dir(fmu_dir, tmp_path_factory):
    """``fmu_dir`` with the FMI 3.0 FMUs of both backends built too (under ``fmi3/``; once a session)."""
    shared = _built_once(tmp_path_factory, "fmi3")
    return _copy_built(shared, fmu_dir)


@pytest.fixture(scope="session")
def cross_dir(tmp_path_factory, fmi3_dir):
    """Like ``fmi3_dir``, the native FMUs with a binary for every platform whose toolchain is here
    (what is shipped): for the tests of the other platforms' binaries, which only read them (marked
    ``slow``). The cross builds take most of a minute: they are kept in a cache
    (``~/.cache/dipole-fmu/test-fmus``) under the digest of every FMU's sources and the platforms
    built, and made again when either changes (the cache holds the newest only)."""
    import hashlib
    import tempfile
    from dipole_fmu.packaging.backends import current_digest
    from dipole_fmu.packaging.platforms import PLATFORMS
    here = sorted(name for name, p in PLATFORMS.items() if p.missing() is None)
    key = hashlib.sha256(repr((here, [current_digest(name, backend, fmi) for fmi in (2, 3) for backend in BACKENDS
                                      for name in sorted(FMUS_BY_NAME)])).encode()).hexdigest()[:16]
    cache = _test_cache()
    out = cache / f"cross-{key}"
    if not out.is_dir():
        cache.mkdir(parents=True, exist_ok=True)
        work = Path(tempfile.mkdtemp(prefix=".building-", dir=cache))
        try:
            for fmi in (2, 3):  # the native FMUs for every platform; the pythonfmu ones (one platform) as built
                build_all(work, list(FMUS_BY_NAME), "native", None, fmi=fmi)
                for name in FMUS_BY_NAME:
                    source, target = fmu_path(fmi3_dir, name, "python", fmi), fmu_path(work, name, "python", fmi)
                    target.parent.mkdir(parents=True, exist_ok=True)
                    shutil.copy2(source, target)
        except BaseException:
            shutil.rmtree(work, ignore_errors=True)
            raise
        try:
            work.rename(out)  # whole or not at all (another test process may have won: its copy is the same)
        except OSError:
            shutil.rmtree(work, ignore_errors=True)
        for old in cache.iterdir():
            if old != out and old.name.startswith("cross-"):
                shutil.rmtree(old, ignore_errors=True)
    return out


@pytest.fixture(scope="module", params=[(b, v) for v in (2, 3) for b in BACKENDS], ids=lambda p: f"{p[0]}-fmi{p[1]}")
def fmu_of_each_kind(request, fmi3_dir):
    """Path of a built FMU by model name, once per backend and FMI version."""
    backend, fmi = request.param
    return lambda name: fmu_path(fmi3_dir, name, backend, fmi)


#: The third-party FMI tools' sources and their build script, in the repository.
FMI_TOOLS_DIR = Path(__file__).resolve().parents[1] / "third_party" / "fmi-tools"
FMI_TOOLS = {  # tool -> (what build.sh builds it as, folder under the cache prefix)
    "fmuCheck.linux64": ("checkers", "bin"),
    "fmusim": ("checkers", "bin"),
    "OMSimulator": ("omsimulator", "omsimulator/bin"),
}


def _missing(reason):
    """Skip for a tool or source that cannot be had here, or fail where CI requires every tool."""
    if os.environ.get("DIPOLE_REQUIRE_FMI_TOOLS"):
        pytest.fail(reason)
    pytest.skip(reason)


def _tools_prefix():
    """Where build.sh puts the tools (its default PREFIX)."""
    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "fmi-checkers"


def _tool_path(name):
    """Path of a third-party FMI tool on PATH or in the tools' cache, or None."""
    found = shutil.which(name)
    if found:
        return Path(found)
    path = _tools_prefix() / FMI_TOOLS[name][1] / name
    return path if path.is_file() else None


#: how long each target of build.sh takes on 2 cores (its own estimates), said when it is built
TOOL_BUILD_TIMES = {"checkers": "about 30 s", "omsimulator": "about 3-5 minutes"}
#: the environment variable by which a failed build of a target is known to the test workers (which
#: then skip its tests instead of building it again)
_BUILD_FAILED = "DIPOLE_TESTS_FMI_TOOLS_BUILD_FAILED_{}"


def _build_tools(target, say=lambda line: None):
    """Build ``target`` of third_party/fmi-tools/build.sh into the tools' cache unless its tools are
    there, under a lock in the cache: one build at a time, however many test workers and pytest runs
    want it (the others wait, then find it built). Returns what a failed build said, else None;
    ``say(line)`` hears what is built, for how long, and who is waited for."""
    import fcntl
    names = [name for name, (t, _) in FMI_TOOLS.items() if t == target]
    failed = os.environ.get(_BUILD_FAILED.format(target.upper()))
    if failed is not None or all(map(_tool_path, names)):
        return failed
    if not (FMI_TOOLS_DIR / "build.sh").is_file():
        return f"no {FMI_TOOLS_DIR / 'build.sh'} (the repository's third_party/ is incomplete)"
    prefix = _tools_prefix()
    prefix.mkdir(parents=True, exist_ok=True)
    with open(prefix / f".build-{target}.lock", "a") as lock:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            say(f"dipole-fmu tests: waiting for another run's build of {' and '.join(names)}")
            fcntl.flock(lock, fcntl.LOCK_EX)
        if all(map(_tool_path, names)):
            return None
        say(f"dipole-fmu tests: building {' and '.join(names)} from third_party/fmi-tools into {prefix} "
            f"(once; {TOOL_BUILD_TIMES[target]} on 2 cores)")
        start = time.monotonic()
        r = subprocess.run(["bash", str(FMI_TOOLS_DIR / "build.sh"), target], capture_output=True, text=True)
        if r.returncode == 0 and all(map(_tool_path, names)):
            say(f"dipole-fmu tests: built {' and '.join(names)} in {time.monotonic() - start:.0f} s")
            return None
        failed = " ".join((r.stderr or r.stdout).split())[-300:] or f"exit status {r.returncode}"
        os.environ[_BUILD_FAILED.format(target.upper())] = failed  # (the workers started after this inherit it)
        say(f"dipole-fmu tests: the build of {' and '.join(names)} failed (their tests "
            f"{'fail' if os.environ.get('DIPOLE_REQUIRE_FMI_TOOLS') else 'skip'}): {failed}")
        return failed


def _tool_builds_wanted(config):
    """The targets of build.sh whose tools this run's tests may run: the tests that run a tool are
    ``external`` (which ``-m`` may deselect), and their files ask for it, ``fmi_tool("NAME")`` (of
    the files and folders given)."""
    import re
    from _pytest.mark.expression import Expression
    if config.option.markexpr:
        expression = Expression.compile(config.option.markexpr)
        if not any(expression.evaluate(lambda mark, **_: mark in {"external", *other})
                   for other in ((), ("slow",), ("emulated",), ("slow", "emulated"))):
            return []
    files = []
    for arg in config.args:
        path = config.invocation_params.dir / arg.split("::")[0]
        if not path.exists():  # (--pyargs, or what pytest will refuse)
            return list(TOOL_BUILD_TIMES)
        files += sorted(path.rglob("test_*.py")) if path.is_dir() else [path]
    texts = [f.read_text(errors="replace") for f in files]
    return [target for target in TOOL_BUILD_TIMES if any(re.search(rf"fmi_tool\(\s*[\"']{re.escape(name)}[\"']", text)
                                                         for name, (t, _) in FMI_TOOLS.items() if t == target
                                                         for text in texts)]


def pytest_sessionstart(session):
    """The third-party tools this run's tests use built before the tests start, once, here: in the
    pytest-xdist controller before it starts its workers, or without xdist (:func:`_build_tools`),
    with one line saying what is built (also under ``-q``)."""
    config = session.config
    if hasattr(config, "workerinput") or config.option.collectonly or config.option.showfixtures \
            or config.option.show_fixtures_per_test:
        return
    reporter = config.pluginmanager.get_plugin("terminalreporter")
    say = reporter.write_line if reporter is not None else lambda line: print(line, file=sys.stderr, flush=True)
    for target in _tool_builds_wanted(config):
        _build_tools(target, say)


def _fmi_tool(name):
    """Path of a third-party FMI tool: on PATH, in the tools' cache, or built there now from the
    sources in third_party/fmi-tools (once: the cache keeps it; usually built before the tests
    started, :func:`pytest_sessionstart`)."""
    target = FMI_TOOLS[name][0]
    failed = _build_tools(target)
    path = _tool_path(name)
    if path is not None:
        return path
    said = f"; the build said: {failed}" if failed else ""
    _missing(f"{name} could not be built here: run bash third_party/fmi-tools/build.sh {target} (it needs cmake, "
             f"make, gcc and g++; Debian: apt-get install cmake make gcc g++){said}")


@pytest.fixture(scope="session")
def fmi_tool():
    """``fmi_tool(name)``: path of fmuCheck.linux64, fmusim or OMSimulator (skips if unavailable,
    fails instead when DIPOLE_REQUIRE_FMI_TOOLS is set, as in CI)."""
    return _fmi_tool


@pytest.fixture
def saved_figures(monkeypatch):
    """The matplotlib figures this test's code saves, by file name (still written): what a test of
    a figure's content reads, instead of judging the PNG's size."""
    from matplotlib.figure import Figure
    saved, savefig = {}, Figure.savefig

    def recording(self, fname, *args, **kwargs):
        saved[Path(fname).name] = self
        return savefig(self, fname, *args, **kwargs)
    monkeypatch.setattr(Figure, "savefig", recording)
    return saved


@pytest.fixture(autouse=True)
def close_figures():
    """Close the matplotlib figures a test made (make_figures returns them open)."""
    yield
    if "matplotlib.pyplot" in sys.modules:
        sys.modules["matplotlib.pyplot"].close("all")


def reference_fmu(tmp_path_factory, model, fmi=2):
    """A model of the Reference-FMUs as an FMI 2.0 or 3.0 co-simulation FMU, compiled from the kit's
    Reference-FMUs sources: a third-party FMU (skipped, or failed in CI, without the kit)."""
    import tarfile
    import zipfile
    archive = next(FMI_TOOLS_DIR.glob("Reference-FMUs-*.tar.gz"), None)
    if archive is None:
        _missing(f"no Reference-FMUs sources in {FMI_TOOLS_DIR} (the repository's third_party/ is incomplete)")
    work = tmp_path_factory.mktemp(f"{model.lower()}{fmi}")
    with tarfile.open(archive) as tar:
        top = tar.getnames()[0].split("/")[0]
        wanted = [m for m in tar.getmembers() if m.name.split("/")[1:2] in (["include"], ["src"], [model])]
        tar.extractall(work, members=wanted, filter="data")
    src = work / top
    (work / "all.c").write_text(f'#define FMI_VERSION {fmi}\n#include "fmi{fmi}Functions.c"\n#include "model.c"\n'
                                '#include "cosimulation.c"\n')
    library = compile_c(work / f"{model}.so", [work / "all.c"], "-shared", "-fPIC", "-O2", "-DDISABLE_PREFIX",
                        "-I", src / "include", "-I", src / "src", "-I", src / model)
    fmu = work / f"{model}.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        z.write(src / model / f"FMI{fmi}.xml", "modelDescription.xml")
        z.write(library, f"binaries/{'linux64' if fmi == 2 else 'x86_64-linux'}/{model}.so")
    return fmu


@pytest.fixture(scope="session")
def feedthrough_fmu(tmp_path_factory):
    """The Reference-FMUs' Feedthrough model (every FMI type as input, output and parameter) as an
    FMI 2.0 co-simulation FMU: a third-party FMU."""
    return reference_fmu(tmp_path_factory, "Feedthrough", 2)


def _native_state_type(model_class):
    """The serialized state of the native FMU of a model (its declaration), as ctypes: the layout of
    StoredState in fmu_src/native/instance.c and ModelState in model.h, sized by the declaration
    (the size is checked)."""
    import ctypes as c

    n_variables = len(model_class.interface)
    if model_class.role == "plant":
        internal = [("plant", c.c_double * len(model_class.states))]
        if model_class.applied_outputs:
            internal.append(("applied", c.c_double * len(model_class.applied_outputs)))
    else:
        n_command = len(model_class.command_type._fields) - 1
        internal = [("branch", c.c_int), ("has_previous", c.c_int), ("previous_d", c.c_double),
                    ("has_pending", c.c_int), ("pending", c.c_double * n_command), ("pending_branch", c.c_int),
                    ("fresh", c.c_int)]

    class Internal(c.Structure):
        _fields_ = internal

    class Model(c.Structure):
        _fields_ = [("real", c.c_double * n_variables), ("integer", c.c_int * n_variables), ("mode", c.c_int),
                    ("interface", c.c_int), ("parameters_unchecked", c.c_int), ("time", c.c_double), ("internal", Internal)]

    class Stored(c.Structure):
        _fields_ = [("magic", c.c_char * 8), ("guid", c.c_char * 48), ("s", Model)]
    return Stored


def edited_state(instance, raw, values=(), branch=None, plant=None, time=None):
    """A serialized FMU state of ``instance`` (either backend) with variable values, the latched
    branch, the plant state or the time replaced: how a test makes a state that must be refused."""
    import json
    values = dict(values)
    if raw.startswith(b"DIPOLEST"):  # native: the C struct
        from dipole_fmu.fmu.models import MODELS
        md = {v.name: v for v in instance.model_description.modelVariables if v.causality != "independent"}
        stored = _native_state_type(MODELS[instance.model_description.modelName]).from_buffer_copy(raw)
        assert len(raw) == len(bytes(stored))
        index = {v.name: i for i, v in enumerate(MODELS[instance.model_description.modelName].interface)}
        for name, value in values.items():  # (the arrays by variable index: model.h)
            array = stored.s.integer if md[name].type == "Integer" else stored.s.real
            array[index[name]] = value
        if branch is not None:
            stored.s.internal.branch = int(branch)
        if plant is not None:
            for i, value in plant.items():
                stored.s.internal.plant[i] = value
        if time is not None:
            stored.s.time = time
        return bytes(stored)
    import struct
    header = struct.Struct("<8s64sQ")  # the status shim's header (fmu_src/shim_core.h): magic, token, length
    magic, token, _ = header.unpack_from(raw)
    assert magic == b"DIPOLEPY"
    state = json.loads(raw[header.size:])  # pythonfmu: our JSON after the shim's header
    state["values"].update(values)
    if branch is not None:
        state["internal"]["branch"] = branch
    if plant is not None:
        for i, value in plant.items():
            state["internal"]["state"][i] = value
    if time is not None:
        state["time"] = time
    payload = json.dumps(state).encode()
    return header.pack(magic, token, len(payload)) + payload
