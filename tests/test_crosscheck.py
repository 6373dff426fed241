"""Reference results: the FMI Cross-Check tree of every FMU we ship, run by the FMU Compliance
Checker and fmusim against its references, and the reference trajectory of every shipped scenario."""
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import cli_in_process
from fmpy.util import read_ref_opt_file

from dipole_fmu.packaging.backends import FMUS, BuiltinFmus
from dipole_fmu.scenario import SCENARIO_DIR
from dipole_fmu.sim.reading import read_results
from dipole_fmu.testing import compare_with_reference
from dipole_fmu.testing.crosscheck import MAX_REF_BYTES, STEP, STOP, TOLERANCE, check_folder, decimated, write_tree
from dipole_fmu.testing.references import ATOL, RTOL, reference_path
from dipole_fmu.testing.run import run_cosim

SHIPPED = sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))


@pytest.fixture(scope="module")
def tree(fmi3_dir, tmp_path_factory):
    """The tree of the FMUs built for this platform."""
    out = tmp_path_factory.mktemp("crosscheck")
    return out, write_tree(out, BuiltinFmus(fmi3_dir))


@pytest.fixture(scope="module")
def shipped_tree(cross_dir, tmp_path_factory):
    """The tree of the FMUs as shipped: every platform's binary in the native ones."""
    out = tmp_path_factory.mktemp("crosscheck-shipped")
    return out, write_tree(out, BuiltinFmus(cross_dir))


def _folder(entries, backend, platform, fmi=2):
    return [e for e in entries if e.backend == backend and e.platform == platform and e.fmi == fmi]


def test_the_tree_has_every_shipped_fmu_for_every_platform_in_its_place(shipped_tree):
    out, entries = shipped_tree
    models = {f.model_name for f in FMUS if f.default}  # every model built by default
    for backend, platforms in (("native", ("linux64", "win64", "darwin64", "aarch64-linux")), ("python", ("linux64",))):
        for platform in platforms:
            assert {e.model_name for e in _folder(entries, backend, platform)} == models, (backend, platform)
    for backend, tuples in (("native", ("x86_64-linux", "x86_64-windows", "x86_64-darwin", "aarch64-darwin",
                                        "aarch64-linux")), ("python", ("x86_64-linux",))):
        for platform in tuples:
            assert {e.model_name for e in _folder(entries, backend, platform, 3)} == models, (backend, platform)
    for e in entries:  # the rules' folders, and the parallel tree for what they have no folder for
        parts = e.folder.relative_to(out).parts
        assert parts[0] == ("fmus" if e.fmi == 2 and e.platform in ("linux64", "win64", "darwin64") else "beyond-rules")
        assert parts[1:4] == (f"{e.fmi}.0", "cs", e.platform) and parts[4] in ("dipole-fmu-native", "dipole-fmu-pythonfmu")
        name = e.model_name
        ref = (e.folder / f"{name}_ref.csv").read_text()
        assert len(ref.encode()) <= MAX_REF_BYTES and ref.startswith('"time",')
        assert 1 < ref.split("\n")[0].count(",") + 1 <= 11  # time and at most 10 variables
        opts = read_ref_opt_file(str(e.folder / f"{name}_ref.opt"))
        assert (opts["StartTime"], opts["StopTime"], opts["StepSize"]) == (0.0, STOP, STEP)
        assert (e.folder / f"{name}_in.csv").is_file() and (e.folder / f"{name}.fmu").is_file()


@pytest.mark.slow  # (over 5 s)
def test_every_folder_of_this_platform_validates_and_matches_its_reference(tree):
    out, entries = tree
    here = [e for e in entries if e.platform in ("linux64", "x86_64-linux")]
    shipped = len([f for f in FMUS if f.default])
    assert len(here) == shipped * 2 * 2  # both backends, both FMI versions
    for e in here:
        problems, comparison = check_folder(e.folder)  # fmpy's cross-check validation, then a standalone run
        assert problems == [] and comparison.ok, (e.folder, problems)
    # one reference a model and FMI version: the pythonfmu FMUs are checked against the native run
    refs = {(e.model_name, e.fmi, (e.folder / f"{e.model_name}_ref.csv").read_text()) for e in here}
    assert len(refs) == shipped * 2


@pytest.mark.parametrize("backend", ["native", "python"])
def test_the_compliance_checker_reproduces_every_reference_with_its_inputs(tree, backend, fmi_tool, tmp_path):
    from dipole_fmu.interop.native_host import native_environment
    out, entries = tree
    for e in _folder(entries, backend, "linux64"):
        name, work = e.model_name, tmp_path / e.model_name
        (work / "unpack").mkdir(parents=True)
        # (-k cs: the references are co-simulation results; the native FMUs' Model Exchange is checked
        # in test_model_exchange.py)
        r = subprocess.run([str(fmi_tool("fmuCheck.linux64")), "-k", "cs", "-n", "0", "-h", repr(STEP), "-s", repr(STOP),
                            "-i", str(e.folder / f"{name}_in.csv"), "-t", str(work / "unpack"), "-o",
                            str(work / "out.csv"), "-e", str(work / "check.log"), str(e.folder / f"{name}.fmu")],
                           capture_output=True, text=True, env={} if backend == "native" else native_environment(),
                           timeout=300)
        log = (work / "check.log").read_text()
        # the native FMUs exit 0; the pythonfmu ones are judged by the checker's report (their exit-time
        # abort, README): no warning, no error, and the output complete
        assert "\t0 Warning(s)" in log and "\t0 Error(s)" in log, log[-600:]
        assert r.returncode == 0 or backend == "python", r.stderr[-600:]
        comparison = compare_with_reference(work / "out.csv", e.folder / f"{name}_ref.csv", **TOLERANCE)
        assert comparison.ok, (name, comparison.verdict)


@pytest.mark.parametrize("backend", ["native", "python"])
def test_fmusim_reproduces_the_fmi3_references(tree, backend, fmi_tool, tmp_path):
    from dipole_fmu.interop.native_host import native_environment
    out, entries = tree
    for e in _folder(entries, backend, "x86_64-linux", 3):
        name = e.model_name
        r = subprocess.run([str(fmi_tool("fmusim")), "--interface-type", "cs", "--stop-time", repr(STOP),
                            "--output-interval", repr(STEP), "--input-file", str(e.folder / f"{name}_in.csv"),
                            "--output-file", str(tmp_path / f"{name}.csv"), str(e.folder / f"{name}.fmu")],
                           capture_output=True, text=True, env={} if backend == "native" else native_environment(),
                           timeout=300)
        assert r.returncode == 0, r.stdout + r.stderr
        comparison = compare_with_reference(tmp_path / f"{name}.csv", e.folder / f"{name}_ref.csv", **TOLERANCE)
        assert comparison.ok, (name, comparison.verdict)


def test_checking_another_fmu_against_a_folder_on_the_command_line(tree, fmi3_dir, tmp_path):
    out, entries = tree
    cli = str(Path(sys.executable).with_name("dipole-fmu"))
    folder = _folder(entries, "native", "linux64")[0].folder
    r = subprocess.run([cli, "cross-check", "--check", str(folder)], capture_output=True, text=True)
    assert r.returncode == 0 and "1 of 1 model folders match" in r.stdout, r.stdout + r.stderr
    other = next(e for e in _folder(entries, "native", "linux64") if e.model_name != folder.name)
    r = subprocess.run([cli, "cross-check", "--check", str(folder), "--fmu",
                        str(other.folder / f"{other.model_name}.fmu")], capture_output=True, text=True)
    assert r.returncode == 1 and r.stdout.startswith("FAILED ") and "0 of 1 model folders match" in r.stdout
    r = subprocess.run([cli, "cross-check", "--check", str(tmp_path)], capture_output=True, text=True)
    assert r.returncode == 2 and "not a model folder of a cross-check tree" in r.stderr


def test_a_reference_is_decimated_to_the_size_limit_keeping_the_last_point():
    t = np.linspace(0.0, 10.0, 100_001)
    rows = np.column_stack([np.sin(t), np.cos(t)])
    text, every = decimated(["a", "b"], t, rows, limit=200_000)
    assert len(text.encode()) <= 200_000 and every > 1
    lines = text.splitlines()
    assert lines[0] == '"time","a","b"' and float(lines[-1].split(",")[0]) == 10.0


@pytest.mark.parametrize("scenario_name", SHIPPED)
def test_every_shipped_scenario_matches_its_reference_trajectory(fmi3_dir, scenario_name, tmp_path):
    # a change of behaviour shows as the variable and the first time it differs
    # (python -m dipole_fmu.testing.references writes them anew after a deliberate change)
    path = SCENARIO_DIR / f"{scenario_name}.toml"
    result = run_cosim(path, fmi3_dir, tmp_path / "run", backend="native", fmi=2)
    comparison = compare_with_reference(result, read_results(reference_path(path)), RTOL, ATOL)
    assert comparison.ok, comparison.verdict


def _cli(*args, cwd):
    return cli_in_process(*args, cwd=cwd)


def test_a_check_runs_the_folders_own_inputs_wherever_the_folder_is(tree, tmp_path):
    import shutil
    out, entries = tree
    entry = _folder(entries, "native", "linux64")[0]
    name = entry.model_name
    copy = tmp_path / "elsewhere" / name  # a model folder copied out of its tree
    shutil.copytree(entry.folder, copy)
    r = _cli("cross-check", "--check", copy, cwd=tmp_path)
    assert r.returncode == 0 and r.stdout.startswith(f"ok {copy}"), r.stdout + r.stderr
    inputs = (copy / f"{name}_in.csv").read_text().splitlines()
    changed = [inputs[0]] + [",".join(line.split(",")[:1] + ["5.0"] * (line.count(","))) for line in inputs[1:]]
    (copy / f"{name}_in.csv").write_text("\n".join(changed) + "\n")
    r = _cli("cross-check", "--check", copy, cwd=tmp_path)
    assert r.returncode == 1 and f"FAILED {copy}" in r.stdout and "leaves the band" in r.stdout, r.stdout + r.stderr
    (copy / f"{name}_in.csv").unlink()
    r = _cli("cross-check", "--check", copy, cwd=tmp_path)
    assert r.returncode == 2 and f"{name}_in.csv: no such file" in r.stderr and r.stderr.count("\n") == 1


@pytest.mark.parametrize("opt,said", [
    ("StartTime,0.0\nStopTime,4.0\nStepSize,0.0\n", "StepSize 0.0 must be > 0"),
    ("StartTime,0.0\nStopTime,4.0\nStepSize,-0.001\n", "StepSize -0.001 must be > 0"),
    ("StartTime,0.0\nStopTime,4.0\nStepSize,nan\n", "must be finite"),
    ("StartTime,0.0\nStopTime,4.0\nStepSize,1e-12\n", "more than the 1,000,000 a check runs"),
    ("StartTime,0.0\nStopTime,1e12\nStepSize,0.001\n", "more than the 1,000,000 a check runs"),
    ("StartTime,0.0\nStopTime,-1e12\nStepSize,0.001\n", "StopTime -1000000000000.0 > StartTime"),
    ("StartTime,0.0\nStopTime,4.0\n", "no StepSize")])
def test_a_bad_ref_opt_is_refused_before_anything_runs(tree, tmp_path, opt, said):
    _check_edited(tree, tmp_path, "_ref.opt", opt.encode(), said)


@pytest.mark.parametrize("text,said", [(b"", "not a reference result"), (b"\xff\xfe garbage", "cannot be read"),
                                       (b'"time","x"\n', "no rows")])
def test_a_bad_ref_csv_is_one_line(tree, tmp_path, text, said):
    _check_edited(tree, tmp_path, "_ref.csv", text, said)


def _check_edited(tree, tmp_path, suffix, data, said):
    """--check of a copy of a model folder whose <Model><suffix> holds ``data``: one line saying ``said``."""
    import shutil
    entry = _folder(tree[1], "native", "linux64")[0]
    copy = tmp_path / entry.model_name
    shutil.copytree(entry.folder, copy)
    (copy / f"{entry.model_name}{suffix}").write_bytes(data)
    r = _cli("cross-check", "--check", copy, cwd=tmp_path)
    assert r.returncode == 2 and said in r.stderr and r.stderr.count("\n") == 1, r.stderr


def test_writing_a_tree_follows_no_symbolic_link_and_deletes_no_file_it_did_not_write(fmi3_dir, tmp_path):
    from dipole_fmu.testing.crosscheck import CrossCheckError
    target = tmp_path / "elsewhere"
    target.mkdir()
    (target / "precious.txt").write_text("mine")
    out = tmp_path / "tree"
    out.mkdir()
    (out / "fmus").symlink_to(target)
    with pytest.raises(CrossCheckError, match=r"tree/fmus: is a symbolic link"):
        write_tree(out, BuiltinFmus(fmi3_dir), ("native",), (2,))
    assert [p.name for p in target.iterdir()] == ["precious.txt"]
    (out / "fmus").unlink()
    entries = write_tree(out, BuiltinFmus(fmi3_dir), ("native",), (2,))
    folder = entries[0].folder
    (folder / "notes.txt").write_text("mine")
    again = write_tree(out, BuiltinFmus(fmi3_dir), ("native",), (2,))  # rewritten over an existing tree
    assert (folder / "notes.txt").read_text() == "mine" and again[0].folder == folder
    (out / "link").symlink_to(target)
    r = _cli("cross-check", out / "link", "--backend", "native", "--fmi", "2", "--fmu-dir", fmi3_dir, cwd=tmp_path)
    assert r.returncode == 2 and "link: is a symbolic link" in r.stderr and r.stderr.count("\n") == 1, r.stderr
