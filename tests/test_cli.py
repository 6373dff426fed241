"""The dipole-fmu command line."""
import subprocess
import sys
import zipfile
from pathlib import Path

from conftest import cli_in_process
from fmpy.validation import validate_fmu


def _cli(*args, cwd=None, figures=False):
    return cli_in_process(*args, cwd=cwd, figures=figures)


def test_build_writes_valid_fmus(tmp_path):
    r = _cli("build", "--out", str(tmp_path / "fmus"), "--fmu", "BrockettPlant", "--fmu", "UnicyclePlant",
             "--platforms", "linux64")
    assert r.returncode == 0, r.stderr
    built = sorted(p.relative_to(tmp_path / "fmus").as_posix() for p in (tmp_path / "fmus").rglob("*.fmu"))
    assert built == ["native/BrockettPlant.fmu", "native/UnicyclePlant.fmu"]  # (native: the default backend)
    assert all(validate_fmu(str(p)) == [] for p in (tmp_path / "fmus").rglob("*.fmu"))


def test_build_native_writes_valid_fmus_into_native(tmp_path):
    r = _cli("build", "--backend", "native", "--out", str(tmp_path / "fmus"), "--fmu", "DipoleBrockettController")
    assert r.returncode == 0, r.stderr
    built = tmp_path / "fmus" / "native" / "DipoleBrockettController.fmu"
    assert r.stdout.splitlines()[0].startswith(f"built {built} (linux64") and validate_fmu(str(built)) == []
    assert all(line.startswith(("built ", "skipped DipoleBrockettController for ")) for line in r.stdout.splitlines())
    assert r.stdout.splitlines()[-1].startswith("built ") and " FMU" in r.stdout.splitlines()[-1]  # (the count, the time)


def test_unknown_fmu_is_one_line_and_exit_2(tmp_path):
    r = _cli("build", "--out", str(tmp_path), "--fmu", "Nope")
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and "Nope" in r.stderr and "Traceback" not in r.stderr


def test_every_subpackage_is_installed():
    """pyproject.toml lists packages explicitly: a new subpackage must be added there."""
    import tomllib
    from pathlib import Path
    root = Path(__file__).parents[1]
    listed = set(tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {"dipole_fmu" + ("." + ".".join(p.parent.relative_to(root / "dipole_fmu").parts) if p.parent != root / "dipole_fmu" else "")
             for p in (root / "dipole_fmu").rglob("__init__.py")}
    assert found <= listed, found - listed


def test_version():
    from dipole_fmu import __version__
    r = _cli("--version")
    assert r.returncode == 0 and r.stdout.strip() == f"dipole-fmu {__version__}"


def test_build_without_a_c_compiler_is_one_line(tmp_path):
    import os
    env = dict(os.environ, PATH=str(tmp_path / "empty"))  # no gcc, no cc
    r = subprocess.run([sys.executable, "-m", "dipole_fmu.cli", "build", "--out", str(tmp_path / "f"),
                        "--fmu", "UnicyclePlant"], capture_output=True, text=True, env=env)
    assert r.returncode == 1 and r.stderr.count("\n") == 1, r.stderr
    assert "dipole-fmu: build error: no C compiler found" in r.stderr and "apt-get install gcc" in r.stderr
    assert not (tmp_path / "f" / "UnicyclePlant.fmu").exists()


def test_unknown_scenario_lists_the_shipped_ones(tmp_path):
    r = _cli("run", "fig3", cwd=tmp_path)
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert "no such scenario file" in r.stderr and "shipped scenarios: brockett_x1_zero, fig3_unicycle" in r.stderr


def _fig3(tmp_path, edit):
    from dipole_fmu.scenario import SCENARIO_DIR
    path = tmp_path / "edited.toml"
    path.write_text(edit((SCENARIO_DIR / "fig3_unicycle.toml").read_text()))
    return str(path)


def test_a_control_character_in_a_name_gives_a_one_line_error(fmu_dir, tmp_path):
    scenario = _fig3(tmp_path, lambda t: t.replace('[components.plant]', '[components."pla\\nnt"]'))
    r = _cli("run", scenario, "--fmu-dir", str(fmu_dir), "--out", str(tmp_path / "o"), cwd=tmp_path)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "components.pla\\nnt: a component name" in r.stderr, \
        r.stderr


def test_extreme_values_and_control_characters_print_no_warnings(fmu_dir, tmp_path):
    # a description with control characters: figures with the rest of the text, no glyph warnings
    scenario = _fig3(tmp_path, lambda t: t.replace('description = "Paper', 'description = "\\u0001\\u0007 bell '
                                                   '\\u001b[31m Paper').replace("stop_time = 30.0", "stop_time = 0.5"))
    r = _cli("run", scenario, "--fmu-dir", str(fmu_dir), "--backend", "native", "--out", str(tmp_path / "o"),
             cwd=tmp_path, figures=True)
    assert r.returncode == 3 and r.stderr == "dipole-fmu: goal not reached within 0.5 s\n", r.stderr
    assert len(list((tmp_path / "o").glob("*.png"))) >= 3
    # a start at 1.7e308: matplotlib cannot draw axes out there; one line says so, no numpy warnings
    scenario = _fig3(tmp_path, lambda t: t.replace("x0 = 0.1,", "x0 = 1.7e308,").replace("stop_time = 30.0",
                                                                                          "stop_time = 0.5"))
    r = _cli("run", scenario, "--fmu-dir", str(fmu_dir), "--backend", "native", "--out", str(tmp_path / "p"),
             cwd=tmp_path, figures=True)
    lines = r.stderr.splitlines()
    assert r.returncode == 3 and len(lines) <= 2 and "Warning:" not in r.stderr and "overflow" not in r.stderr, lines
    assert (tmp_path / "p" / "summary.json").is_file() and (tmp_path / "p" / "results.csv").is_file()


def test_a_sweep_prints_no_dask_warnings(fmu_dir, tmp_path):
    import socket
    busy = socket.socket()  # Dask's default dashboard port, taken
    try:
        busy.bind(("127.0.0.1", 8787))
        busy.listen(1)
    except OSError:
        pass
    try:
        r = _cli("sweep", "fig3_unicycle", "--grid", "plant.x0=-1:1:2", "--stop-time", "1", "--backend", "native",
                 "--workers", "1", "--out", str(tmp_path / "s"), "--fmu-dir", str(fmu_dir), cwd=tmp_path)
    finally:
        busy.close()
    assert r.returncode == 0, r.stderr
    assert "8787" not in r.stderr and "Warning" not in r.stderr and "warn" not in r.stderr.lower(), r.stderr


def test_a_full_disk_during_a_sweep_names_the_file(monkeypatch, tmp_path):
    from dipole_fmu.sim import results
    from dipole_fmu.errors import ResultWriteError
    from dipole_fmu.sweep import execute, folder
    from dipole_fmu.sweep.points import Axis

    class Full:
        def __init__(self, path, *args, **kwargs):
            self.path = path

        def __enter__(self):
            raise OSError(28, "No space left on device")

        def __exit__(self, *exc):
            return False
    monkeypatch.setattr(folder, "replaced_atomically", Full)
    axes = [Axis("plant.x0", 0.0, 1.0, 2)]
    try:
        folder.write_part(tmp_path, axes, [{"plant.x0": 0.0}], [(0, dict.fromkeys(execute.OUTCOME_COLUMNS))])
    except ResultWriteError as exc:
        assert str(exc) == f"{tmp_path / 'part-00000000-00000000.parquet'}: cannot write: No space left on device"
    else:
        raise AssertionError("no error")
    assert results is not None


def test_an_output_interval_beyond_the_step_limit_is_one_line(fmu_dir, tmp_path):
    for interval, said in (("1e308", "is more than"), ("inf", "must be a finite number > 0")):
        r = _cli("run", "fig3_unicycle", "--output-interval", interval, "--fmu-dir", str(fmu_dir), "--out",
                 str(tmp_path / "o"), cwd=tmp_path)
        assert r.returncode == 2 and said in r.stderr and r.stderr.count("\n") == 1, r.stderr


def test_the_run_help_names_every_master_and_an_unknown_one_is_one_line(fmu_dir, tmp_path):
    from dipole_fmu.cli import make_parser
    from dipole_fmu.sim.master import MASTERS
    run_help = next(a for a in make_parser()._subparsers._group_actions[0].choices["run"]._actions
                    if "--master" in a.option_strings).help
    assert all(name in run_help for name in MASTERS)
    r = cli_in_process("run", "fig3_unicycle", "--master", "newton", "--fmu-dir", str(fmu_dir), "--out", tmp_path / "o")
    assert r.returncode == 2 and r.stderr == ("dipole-fmu: error: --master: unknown master 'newton'; choose from "
                                              "gauss-seidel, jacobi, continuous\n"), r.stderr


def test_list_names_every_shipped_scenario_and_model():
    from dipole_fmu.fmu.models import MODELS
    from dipole_fmu.scenario import SCENARIO_DIR
    r = _cli("list")
    assert r.returncode == 0 and r.stderr == ""
    lines = r.stdout.splitlines()
    for path in SCENARIO_DIR.glob("*.toml"):
        assert any(line.split()[0] == path.stem and len(line.split()) > 3 for line in lines), path.stem
    for name, model in MODELS.items():
        line = next(line for line in lines if line.split()[0] == name)
        assert model.role in line and "inputs" in line and "outputs" in line


def test_a_closed_stdout_ends_quietly_with_the_commands_own_status():
    # `dipole-fmu list | true`: the reader is gone before the first line (without the console
    # script's stdout this ended in "dipole-fmu: error: Broken pipe" and status 2)
    import shutil
    cli = shutil.which("dipole-fmu") or str(Path(sys.executable).with_name("dipole-fmu"))
    p = subprocess.Popen([cli, "list"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    p.stdout.close()
    err = p.stderr.read().decode()
    assert p.wait() == 0 and err == ""


def _bounded_memory():
    """(a child's preexec_fn) 1 GiB of address space: a command that reads /dev/zero fails instead of
    filling the machine."""
    import resource
    resource.setrlimit(resource.RLIMIT_AS, (1 << 30, 1 << 30))


def test_list_reads_the_scenarios_folder_with_runs_checks_one_line_a_bad_file(tmp_path):
    import os
    folder = tmp_path / "scenarios"
    folder.mkdir()
    (folder / "a_good.toml").write_text('description = "red \\u001b[31m, bell \\u0007, tab \\t: escaped"\n')
    (folder / "b_bom.toml").write_bytes(b'\xef\xbb\xbfdescription = "with a BOM, which run accepts"\n')
    (folder / "c_latin1.toml").write_bytes(b'description = "caf\xe9"\n')
    (folder / "d_syntax.toml").write_text('description = \n')
    (folder / "e_zero.toml").symlink_to("/dev/zero")  # (read whole: 7.7 GB)
    os.mkfifo(folder / "f_fifo.toml")  # (read: a hang)
    (folder / "g_folder.toml").mkdir()
    (folder / "h_number.toml").write_text("description = 5\n")
    code = ("import sys, pathlib, dipole_fmu.scenario as s; s.SCENARIO_DIR = pathlib.Path(sys.argv[1]); "
            "from dipole_fmu.cli import console_main; sys.argv[1:] = ['list']; console_main()")
    r = subprocess.run([sys.executable, "-c", code, str(folder)], capture_output=True, text=True, timeout=30,
                       preexec_fn=_bounded_memory)
    assert r.returncode == 2, (r.stdout, r.stderr)
    listed = [line.split()[0] for line in r.stdout.splitlines() if line.startswith("  ")]
    assert listed[:2] == ["a_good", "b_bom"] and "DipoleUnicycleController" in listed, r.stdout  # (the models too)
    assert "  a_good                   red \\x1b[31m, bell \\x07, tab \\t: escaped" in r.stdout.splitlines()
    assert "\x1b" not in r.stdout and "\x07" not in r.stdout
    errors = r.stderr.splitlines()
    said = {"c_latin1": "not a UTF-8 text file", "d_syntax": "invalid TOML", "e_zero": "not a regular file",
            "f_fifo": "not a regular file", "g_folder": "is a directory", "h_number": "description: expected a string"}
    assert len(errors) == len(said), r.stderr
    for line, (name, what) in zip(errors, said.items()):
        assert line.startswith(f"dipole-fmu: error: {folder / name}.toml: ") and what in line, (name, line)


def test_a_closed_standard_stream_is_as_a_reader_gone_for_every_command(fmu_dir, tmp_path):
    # `dipole-fmu list >&-`: two tracebacks and exit 120 (Python's sys.stdout is None); run the same
    for args, said in ((("list",), "scenarios (dipole-fmu run NAME):"),
                       (("run", "fig7_brockett", "--no-figures", "--fmu-dir", fmu_dir, "--out", tmp_path / "run"),
                        "results in")):
        for closed in (">&-", "2>&-", ">&- 2>&-"):
            command = " ".join(f"'{a}'" for a in map(str, args))
            r = subprocess.run(["bash", "-c", f"'{sys.executable}' -c 'from dipole_fmu.cli import console_main; "
                                f"console_main()' {command} {closed}"], capture_output=True, text=True, timeout=60)
            assert r.returncode == 0, (args, closed, r)
            assert r.stderr == "" and (said in r.stdout) == (closed == "2>&-"), (args, closed, r)
    # the result file did not take the free descriptor 1 (the run's rows are all in it, and only they)
    rows = (tmp_path / "run" / "results.csv").read_text().splitlines()
    assert rows[0].startswith("time,") and all(line[0].isdigit() for line in rows[1:]) and len(rows) > 100


def test_no_figures_writes_the_results_and_the_summary_only(fmu_dir, tmp_path):
    r = _cli("run", "fig7_brockett", "--stop-time", "0.5", "--no-figures", "--fmu-dir", fmu_dir, "--out", tmp_path / "o")
    assert r.returncode == 3, r.stderr  # (the goal is not reached in 0.5 s)
    assert sorted(p.name for p in (tmp_path / "o").iterdir() if not p.name.startswith(".")) == ["results.csv",
                                                                                               "summary.json"]


def test_a_build_with_nothing_to_do_says_up_to_date_and_rewrites_nothing(tmp_path):
    out = tmp_path / "fmus"
    r = _cli("build", "--out", out, "--fmu", "UnicyclePlant", "--platforms", "linux64")
    assert r.returncode == 0 and r.stdout.splitlines()[0] == f"built {out / 'native' / 'UnicyclePlant.fmu'} (linux64)"
    fmu = out / "native" / "UnicyclePlant.fmu"
    before = (fmu.stat().st_mtime_ns, fmu.read_bytes())
    r = _cli("build", "--out", out, "--fmu", "UnicyclePlant", "--platforms", "linux64")
    assert r.returncode == 0 and r.stdout == f"up to date: 1 native FMI 2.0 FMU in {out / 'native'} (--force rebuilds them)\n"
    assert (fmu.stat().st_mtime_ns, fmu.read_bytes()) == before
    # --platforms adds to what the FMU holds (it once replaced a five-platform FMU with a one-platform one)
    r = _cli("build", "--out", out, "--fmu", "UnicyclePlant", "--platforms", "win64")
    assert r.returncode == 0 and r.stdout.splitlines()[0] == f"built {fmu} (linux64, win64)", r.stdout
    with zipfile.ZipFile(fmu) as z:
        assert sorted(n for n in z.namelist() if n.startswith("binaries/") and not n.endswith("/")) == [
            "binaries/linux64/UnicyclePlant.so", "binaries/win64/UnicyclePlant.dll"]
    r = _cli("build", "--out", out, "--fmu", "UnicyclePlant", "--platforms", "linux64", "--force")
    assert r.returncode == 0 and r.stdout.splitlines()[0] == f"built {fmu} (linux64, win64)"  # (still both)


def test_a_line_said_on_stderr_is_written_whole_with_its_newline(monkeypatch):
    # (stderr writes through: print wrote the newline apart, and an interrupted first-use build left
    # "dipole-fmu: building ... into out/fmus/native" open)
    from dipole_fmu.commands import say
    writes = []

    class Recorder:
        def write(self, text):
            writes.append(text)
            return len(text)

        def flush(self):
            pass
    monkeypatch.setattr(sys, "stderr", Recorder())
    say("building UnicyclePlant (native, FMI 2.0) for linux64 into out/fmus/native")
    assert writes == ["dipole-fmu: building UnicyclePlant (native, FMI 2.0) for linux64 into out/fmus/native\n"]
