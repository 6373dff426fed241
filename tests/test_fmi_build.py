"""The build: fmpy validation, modelDescription content, self-contained FMUs, fmpy simulate."""
import math
import shutil
import subprocess
import sys
import textwrap
import zipfile

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from dipole_fmu.fmu.models import MODELS
from dipole_fmu.packaging.backends import FMUS_BY_NAME, is_stale
from dipole_fmu.packaging.pythonfmu import bundle_name, script_module, source_digest
from dipole_fmu.core.plants import brockett_step, unicycle_step

NAMES = list(FMUS_BY_NAME)
UNITS = {"m", "rad", "m/s", "rad/s", "1/s"}


@pytest.mark.parametrize("name", NAMES)
def test_fmpy_validate_finds_no_problem(fmu_of_each_backend, name):
    fmu = fmu_of_each_backend
    assert validate_fmu(str(fmu(name))) == []
    # `fmpy validate` (its command-line entry point, in this process: no interpreter start a model)
    import contextlib
    import io
    from unittest import mock
    from fmpy.cli import main
    out = io.StringIO()
    with mock.patch.object(sys, "argv", ["fmpy", "validate", str(fmu(name))]), contextlib.redirect_stdout(out), \
            pytest.raises(SystemExit) as ended:
        main()
    assert ended.value.code in (0, None)
    assert "No problems found" in out.getvalue(), out.getvalue()


@pytest.mark.parametrize("name", NAMES)
def test_model_description_is_complete(fmu_of_each_backend, name):
    md = read_model_description(str(fmu_of_each_backend(name)))
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    units = {u.name for u in md.unitDefinitions}
    assert units <= UNITS | {"m2", "m2/s", "1/(m.s)", "s"}
    by_name = {v.name: v for v in md.modelVariables}
    inputs = {v.name for v in md.modelVariables if v.causality == "input"}
    for v in md.modelVariables:
        assert v.description
        if v.causality in ("input", "parameter"):
            assert v.start is not None
        dimensionless = ("h", "d", "epsilon", "epsilon_exit", "s", "z_upper", "z_lower", "z_wrap", "z_alpha_wrap",
                         "z_bearing_wrap")
        if v.type == "Real" and v.name not in dimensionless:
            assert v.unit is not None, v.name
    outputs = {u.variable.name: {d.name for d in u.dependencies} for u in md.outputs}
    assert set(outputs) == {v.name for v in md.modelVariables if v.causality == "output"}
    initial = {u.variable.name for u in md.initialUnknowns}
    derivatives = {u.variable.name for u in md.derivatives}  # (the native FMUs' Model Exchange)
    assert initial == set(outputs) | derivatives
    assert derivatives == ({f"der({s})" for s in MODELS[name].states} if name.endswith("Plant") and md.modelExchange
                           else set())
    if name.endswith("Plant"):
        # the state has no direct feedthrough; what the wheel plant applies of its inputs is algebraic in
        # them in Model Exchange (in co-simulation it is held from the last step: a dependency it does not use)
        assert all(deps == set() for out, deps in outputs.items() if out in MODELS[name].states)
        assert all(deps <= {"u1", "u2"} for deps in outputs.values())
        assert by_name["u1"].unit == "m/s"
    else:
        assert outputs["u1"] and all(deps <= inputs for deps in outputs.values())
        assert outputs["u2"] == inputs


def test_units_match_across_connections(fmu):
    for ctrl, plant in [("DipoleUnicycleController", "UnicyclePlant"), ("DipoleBrockettController", "BrockettPlant")]:
        c = {v.name: v for v in read_model_description(str(fmu(ctrl))).modelVariables}
        p = {v.name: v for v in read_model_description(str(fmu(plant))).modelVariables}
        for name in ("u1", "u2"):
            assert c[name].unit == p[name].unit and p[name].causality == "input"
        for v in p.values():
            if v.causality == "output":
                assert c[v.name].unit == v.unit and c[v.name].causality == "input"


def _input_file(tmp_path, rows):
    path = tmp_path / "input.csv"
    path.write_text("time,u1,u2\n" + "\n".join(",".join(map(repr, r)) for r in rows) + "\n")
    return path


@pytest.mark.parametrize("name,outs,step", [("UnicyclePlant", ("x", "y", "theta"), unicycle_step),
                                            ("BrockettPlant", ("x1", "x2", "x3"), brockett_step)])
def test_fmpy_simulate_gives_the_exact_solution(fmu, tmp_path, name, outs, step):
    inp = _input_file(tmp_path, [(0.0, 0.8, -1.2), (10.0, 0.8, -1.2)])
    out = tmp_path / "out.csv"
    cmd = [sys.executable, "-m", "fmpy.cli", "simulate", str(fmu(name)), "--input-file", str(inp),
           "--stop-time", "3", "--output-interval", "0.5", "--output-file", str(out)]
    r = subprocess.run(cmd, capture_output=True, text=True)
    from conftest import pythonfmu_exit_abort
    assert r.returncode == 0 or pythonfmu_exit_abort(r, fmu(name)), r.stderr[-1000:]
    data = np.genfromtxt(out, delimiter=",", names=True)
    assert len(data) == 7  # every point to the stop time: the output is complete
    md = read_model_description(str(fmu(name)))
    start = tuple(float(v.start) for v in md.modelVariables if v.causality == "parameter")
    for row in data:
        # exact solution of the kinematics for the constant input (one arc / line)
        exact = step(*start, 0.8, -1.2, float(row["time"]))
        assert np.allclose([row[o] for o in outs], exact, rtol=0, atol=1e-12)


def test_simulate_fmu_with_piecewise_constant_input(fmu):
    # input changes at t = 1: fmpy applies the held value per step, our plant is exact per step
    signal = np.array([(0.0, 1.0, 0.5), (1.0, 1.0, 0.5), (1.0, -0.5, 2.0), (4.0, -0.5, 2.0)],
                      dtype=[("time", float), ("u1", float), ("u2", float)])
    res = simulate_fmu(str(fmu("UnicyclePlant")), stop_time=2.0, step_size=0.01, output_interval=0.01,
                       input=signal, start_values={"x0": 0.0, "y0": 0.0, "theta0": 0.0})
    q = unicycle_step(0.0, 0.0, 0.0, 1.0, 0.5, 1.0)
    q = unicycle_step(*q, -0.5, 2.0, 1.0)
    assert np.allclose([res["x"][-1], res["y"][-1], res["theta"][-1]], q, atol=1e-12)


BLOCKED_RUN = textwrap.dedent("""
    import importlib.abc, sys
    class Block(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if name == "dipole_fmu" or name.startswith("dipole_fmu."):
                raise ImportError("dipole_fmu is blocked in this test")
    sys.meta_path.insert(0, Block())
    for m in [m for m in sys.modules if m.startswith("dipole_fmu")]:
        del sys.modules[m]
    from fmpy import simulate_fmu
    import numpy as np
    sig = np.array([(0.0, 0.5, 0.1), (5.0, 0.5, 0.1)], dtype=[("time", float), ("u1", float), ("u2", float)])
    plant = simulate_fmu(sys.argv[1], stop_time=1.0, step_size=0.1, input=sig)
    ctrl = simulate_fmu(sys.argv[2], stop_time=0.1, step_size=0.1, start_values={"x": -1.0, "y": 0.5})
    assert "dipole_fmu" not in sys.modules
    print(repr(float(plant["x"][-1])), repr(float(ctrl["u1"][-1])))
""")


def test_fmus_run_where_dipole_fmu_cannot_be_imported(fmu, tmp_path):
    script = tmp_path / "blocked.py"
    script.write_text(BLOCKED_RUN)
    result = subprocess.run([sys.executable, str(script), str(fmu("UnicyclePlant")),
                             str(fmu("DipoleUnicycleController"))], capture_output=True, text=True, cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    x, u1 = map(float, result.stdout.split())
    assert math.isclose(x, unicycle_step(0.1, 0.5, -math.pi / 2, 0.5, 0.1, 1.0)[0], abs_tol=1e-12)
    assert math.isclose(u1, math.tanh(math.hypot(-1.0, 0.5)))


def test_bundle_and_script_module_are_content_addressed(fmu):
    source = FMUS_BY_NAME["UnicyclePlant"]
    digest = source_digest(source)
    module = script_module("UnicyclePlant", digest)
    with zipfile.ZipFile(fmu("UnicyclePlant")) as z:
        names = z.namelist()
        script = z.read(f"resources/{module}.py").decode()
        assert z.read("resources/slavemodule.txt").decode().strip() == module
    assert any(n.startswith(f"resources/{bundle_name(digest)}/") for n in names)
    assert "dipole_fmu" not in script and f"from {bundle_name(digest)}.fmu import models, slave" in script
    assert not is_stale("UnicyclePlant", fmu("UnicyclePlant"), "python")


@pytest.mark.parametrize("backend", ["native", "python"])
def test_readme_fmpy_simulate_example_prints_what_the_readme_shows(fmu_dir, backend, tmp_path):
    from dipole_fmu.packaging.backends import fmu_path
    fmu = lambda name: fmu_path(fmu_dir, name, backend)  # noqa: E731
    from pathlib import Path
    readme = (Path(__file__).parents[1] / "README.md").read_text()
    shown = readme.split("    cat out/plant.csv\n", 1)[1].split('    "time"', 1)[1].split("\n\n", 1)[0]
    expected = ['"time"' + shown.splitlines()[0]] + [line.strip() for line in shown.splitlines()[1:]]
    (tmp_path / "u.csv").write_text("time,u1,u2\n0,0.5,0.2\n5,0.5,0.2\n")
    r = subprocess.run([sys.executable, "-m", "fmpy.cli", "simulate", str(fmu("UnicyclePlant")), "--input-file",
                        "u.csv", "--stop-time", "5", "--output-interval", "1", "--output-file", "plant.csv"],
                       capture_output=True, cwd=tmp_path)
    assert (tmp_path / "plant.csv").read_text().splitlines() == expected
    # a pythonfmu binary may abort the process at exit after complete output (README, "Known limits")
    assert r.returncode == 0 or backend == "python", r.stderr


def test_two_builds_of_one_fmu_from_different_sources_run_their_own_code(fmu, tmp_path, monkeypatch):
    # Python caches modules by name: the second build must not be served the first one's script
    from dipole_fmu.packaging import pythonfmu as build
    from dipole_fmu.sim.instance import FmuInstance
    variant = tmp_path / "src"
    shutil.copytree(build.fmu_source_dir(), variant)
    template = (variant / build.SCRIPT_TEMPLATE).read_text()
    (variant / build.SCRIPT_TEMPLATE).write_text(template + textwrap.indent(textwrap.dedent("""
        def do_step(self, current_time, step_size):  # the variant steps twice as far
            return super().do_step(current_time, 2 * step_size)
        """), " " * 8))
    monkeypatch.setattr(build, "fmu_source_dir", lambda: variant)
    other = build.build_fmu("UnicyclePlant", tmp_path / "variant")
    finals = []
    for path in (fmu("UnicyclePlant"), other, fmu("UnicyclePlant")):
        p = FmuInstance(path, "p")
        p.initialize(u1=0.5, u2=0.2)
        p.doStep(0.0, 0.1)
        finals.append(p.get("x")[0])
        p.free()
    start = (0.1, 0.5, -math.pi / 2)
    assert finals[0] == finals[2] == unicycle_step(*start, 0.5, 0.2, 0.1)[0]
    assert finals[1] == unicycle_step(*start, 0.5, 0.2, 0.2)[0]


@pytest.mark.slow  # (over 5 s)
def test_a_process_that_ran_a_pythonfmu_fmu_still_builds_complete_ones(fmu, tmp_path):
    # a pythonfmu FMU puts its copy of pythonfmu's modules on sys.path, so that `import pythonfmu`
    # then finds that copy, whose builder has no binaries beside it: the build takes pythonfmu's
    # binary from the installed distribution
    code = textwrap.dedent(f"""
        import sys, zipfile
        from fmpy.validation import validate_fmu
        from dipole_fmu.packaging.pythonfmu import build_fmu
        from dipole_fmu.sim.instance import FmuInstance
        p = FmuInstance({str(fmu("UnicyclePlant"))!r}, "p"); p.initialize(); p.free()
        assert "resources" in sys.modules["pythonfmu"].__file__  # the FMU's copy
        built = build_fmu("BrockettPlant", {str(tmp_path)!r})
        names = zipfile.ZipFile(built).namelist()
        assert "binaries/linux64/BrockettPlant.pythonfmu.so" in names and validate_fmu(str(built)) == []
        """)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]


@pytest.mark.parametrize("link", [False, True])
def test_a_folder_in_an_fmus_place_is_refused_and_left_as_it_was(tmp_path, link):
    # (it once swallowed the FMU: "built X.fmu", the file moved inside the folder)
    from dipole_fmu.errors import BuildError
    from dipole_fmu.packaging.backends import build, fmu_path
    for backend in ("native", "python"):
        where = fmu_path(tmp_path / "fmus", "UnicyclePlant", backend)
        where.parent.mkdir(parents=True, exist_ok=True)
        folder = tmp_path / f"folder-{backend}"
        folder.mkdir()
        (folder / "mine.txt").write_text("kept")
        if link:
            where.symlink_to(folder, target_is_directory=True)
        else:
            folder.rename(where)
            folder = where
        with pytest.raises(BuildError, match=f"^{where}: a folder is where the FMU goes"):
            build("UnicyclePlant", tmp_path / "fmus", backend, fmi=2)
        assert sorted(p.name for p in folder.iterdir()) == ["mine.txt"]


@pytest.mark.parametrize("backend", ["native", "python"])
def test_an_fmu_changed_since_its_build_is_stale_not_up_to_date(fmu_dir, backend, tmp_path):
    # (a truncated binary was "up to date", and the run then died of SIGBUS)
    from conftest import edited_fmu
    from dipole_fmu.packaging.backends import built_info, fmu_path, held_platforms
    built = fmu_path(fmu_dir, "UnicyclePlant", backend)
    binary = "binaries/linux64/UnicyclePlant.so"
    for n, edit in enumerate([lambda name, data: data[:len(data) // 2] if name == binary else data,
                              lambda name, data: data + b"\0" if name == "modelDescription.xml" else data]):
        damaged = fmu_path(tmp_path / str(n), "UnicyclePlant", backend)
        damaged.parent.mkdir(parents=True)
        edited_fmu(built, damaged, edit)
        assert built_info(damaged) is None and is_stale("UnicyclePlant", damaged, backend)
        assert held_platforms("UnicyclePlant", tmp_path / str(n), backend) == []  # (build() then rebuilds it)
    with zipfile.ZipFile(built) as z, zipfile.ZipFile(tmp_path / "more.fmu", "w") as out:
        for item in z.infolist():
            out.writestr(item, z.read(item))
        out.writestr("binaries/linux64/extra.so", b"")  # a member added
    assert built_info(tmp_path / "more.fmu") is None
    assert not is_stale("UnicyclePlant", built, backend) and built_info(built)["backend"] == backend  # (the intact one)


def test_every_library_module_an_fmu_is_made_from_is_in_its_source_digest(monkeypatch):
    # (editing core/, Brockett's band default say, left the native FMUs "up to date" with the old starts)
    from pathlib import Path
    import dipole_fmu
    from dipole_fmu.packaging.backends import current_digest
    package = Path(dipole_fmu.__file__).parent
    files = sorted(p for folder in ("core", "fmu") for p in (package / folder).glob("*.py"))
    files += [package / "packaging" / n for n in ("model_description.py", "documentation.py")]
    real = Path.read_bytes
    for backend in ("native", "python"):
        before = current_digest("DipoleBrockettController", backend)
        for edited in files:
            monkeypatch.setattr(Path, "read_bytes", lambda self: real(self) + (b"#" if self == edited else b""))
            assert current_digest("DipoleBrockettController", backend) != before, (backend, edited)
            monkeypatch.setattr(Path, "read_bytes", real)


#: a process that runs python FMUs through fmpy in-process (the host is Python) and exits normally
FMPY_IN_PROCESS = textwrap.dedent("""
    import sys
    from fmpy import simulate_fmu
    for path in sys.argv[1:]:
        simulate_fmu(path, stop_time=0.05, step_size=0.01)
    print("ran", len(sys.argv) - 1)
""")
EXIT_LOOP = ("DipoleUnicycleController", "UnicyclePlant")


def memcheck_errors_at_exit(log):
    """The invalid reads and writes in a memcheck log whose stack is in an FMU's binaries or in the
    process's exit (the errors of loading numpy's libraries, in ld.so, are not)."""
    blocks, block = [], []
    for line in log.splitlines():
        text = line.split("== ", 1)[-1] if line.startswith("==") else line
        if text.strip():
            block.append(text)
        elif block:
            blocks.append(block)
            block = []
    return ["\n".join(b) for b in blocks if b[0].startswith("Invalid ")
            and any(w in s for s in b for w in ("/binaries/", "_dl_fini", "__run_exit_handlers"))]


@pytest.mark.slow  # (the process under valgrind: 20-60 s)
@pytest.mark.parametrize("fmi", [2, 3])
def test_memcheck_finds_no_invalid_access_at_exit_of_a_process_that_ran_python_fmus(fmi3_dir, tmp_path, fmi):
    # pythonfmu's binary released its interpreter state twice at exit (its static destructor, then
    # finalizePythonInterpreter at unload: fmu_src/shim_core.h): glibc aborted the host now and then
    from dipole_fmu.packaging.backends import fmu_path
    valgrind = shutil.which("valgrind") or pytest.skip("valgrind is not installed")
    log = tmp_path / "memcheck.log"
    paths = [str(fmu_path(fmi3_dir, name, "python", fmi)) for name in EXIT_LOOP]
    r = subprocess.run([valgrind, "--tool=memcheck", f"--log-file={log}", sys.executable, "-c", FMPY_IN_PROCESS,
                        *paths], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0 and r.stdout.split() == ["ran", "2"], r.stderr[-2000:]
    assert memcheck_errors_at_exit(log.read_text()) == []


@pytest.mark.slow  # (5 processes)
def test_processes_that_ran_the_python_fmi3_fmus_through_fmpy_exit_0(fmi3_dir):
    from dipole_fmu.packaging.backends import fmu_path
    paths = [str(fmu_path(fmi3_dir, name, "python", 3)) for name in EXIT_LOOP]
    for _ in range(5):
        r = subprocess.run([sys.executable, "-c", FMPY_IN_PROCESS, *paths], capture_output=True, text=True,
                           timeout=300)
        assert (r.returncode, r.stdout.split()) == (0, ["ran", "2"]), r.stderr[-2000:]
