"""Scenario files: the shipped ones reach their goals; each kind of mistake is one clear line."""
import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import cli_in_process

from dipole_fmu.scenario import SCENARIO_DIR, ScenarioError, load_scenario

SHIPPED = sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))
FIG3 = (SCENARIO_DIR / "fig3_unicycle.toml").read_text()


def _cli(*args, cwd, figures=False):
    return cli_in_process(*args, cwd=cwd, figures=figures)


@pytest.mark.parametrize("name", [pytest.param(s, marks=pytest.mark.slow) if s == "two_robots" else s
                                  for s in SHIPPED])  # (two_robots: over 5 s)
def test_shipped_scenarios_reach_their_goals(fmu_dir, tmp_path, name):
    r = _cli("run", name, "--out", str(tmp_path / name), "--fmu-dir", str(fmu_dir), cwd=tmp_path, figures=True)
    assert r.returncode == 0, r.stdout + r.stderr
    summary = json.loads((tmp_path / name / "summary.json").read_text())
    if "[stop]" not in (SCENARIO_DIR / f"{name}.toml").read_text():
        assert summary["status"] == "completed"  # two_robots: goals checked in test_reliability
        return
    assert summary["status"] == "goal reached" and summary["goal"]["reached"]
    assert (tmp_path / name / "results.csv").read_text().count("\n") == summary["steps"] + 2
    if name == "fig3_unicycle":
        assert summary["goal"]["heading_reached"] == "opposite"  # D(q0) < 0: arrives at theta = pi
    if name == "unicycle_goal_pose":
        assert summary["goal"]["heading_reached"] == "goal"
    if name == "brockett_x1_zero":
        assert "controller.branch: 1 switch\n" in r.stdout


def test_unreached_goal_says_so_and_exits_non_zero(fmu_dir, tmp_path):
    r = _cli("run", "fig3_unicycle", "--stop-time", "1", "--out", str(tmp_path / "o"), "--fmu-dir", str(fmu_dir),
             cwd=tmp_path)
    assert r.returncode == 3 and "NOT reached" in r.stdout and "goal not reached" in r.stderr
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())  # (it said "completed" and "goal")
    assert summary["status"] == "not converged" and summary["goal"]["reached"] is False
    assert summary["goal"]["heading_reached"] is None and summary["goal"]["nearest_heading"] in ("goal", "opposite")
    assert "not converged" in r.stdout.splitlines()[0]


def test_bad_set_override_is_one_line(fmu_dir, tmp_path):
    for arg, message in [("controller.k=-1", "parameter k = -1.0 must be a finite number > 0"),("controller.kk=1", "unknown variable 'kk' (did you mean 'k'?)"),
                         ("controler.k=1", "unknown component 'controler' (did you mean 'controller'?)"),
                         ("controller.k=fast", "expected a number, got 'fast'"),
                         ("controller.u1=1", "u1 is an output"), ("k=1", "expected COMPONENT.NAME=VALUE")]:
        r = _cli("run", "fig3_unicycle", "--set", arg, "--fmu-dir", str(fmu_dir), cwd=tmp_path)
        assert r.returncode == 2 and r.stderr.count("\n") == 1 and message in r.stderr, r.stderr


def test_set_overrides_a_parameter(fmu_dir, tmp_path):
    r = _cli("run", "fig7_brockett", "--set", "controller.k=5", "--set", "plant.x3_0=0.5", "--master", "jacobi",
             "--out", str(tmp_path / "o"), "--fmu-dir", str(fmu_dir), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert s["master"] == "jacobi"
    assert s["parameters"]["controller"]["k"] == 5.0 and s["parameters"]["plant"]["x3_0"] == 0.5
    # the values reached the FMUs: x3 starts at 0.5 and decays like exp(-(k - k1) t) = exp(-4 t)
    import numpy as np
    table = np.genfromtxt(tmp_path / "o" / "results.csv", delimiter=",", names=True, deletechars="")
    assert table["plant.x3"][0] == 0.5
    at1 = np.argmin(np.abs(table["time"] - 1.0))
    assert abs(table["plant.x3"][at1] / (0.5 * np.exp(-4.0)) - 1) < 0.05  # k = 3: off by 7x


@pytest.mark.parametrize("sets", [("controller.k=2", "controller.k1=0.5"), ("controller.k1=0.5", "controller.k=2")])
def test_set_checks_the_combination_once_all_values_are_applied(fmu_dir, tmp_path, sets):
    # k = 2 with the scenario's k1 = 1 is invalid (k > 2 k1), with k1 = 0.5 valid: order must not matter
    args = [a for item in sets for a in ("--set", item)]
    r = _cli("run", "fig7_brockett", *args, "--stop-time", "1", "--out", str(tmp_path / "o"),
             "--fmu-dir", str(fmu_dir), cwd=tmp_path)
    assert r.returncode == 3, r.stderr
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert s["parameters"]["controller"]["k"] == 2.0 and s["parameters"]["controller"]["k1"] == 0.5


def test_set_can_complete_an_invalid_combination_of_the_file(fmu_dir, tmp_path):
    path = tmp_path / "k2.toml"
    text = (SCENARIO_DIR / "fig7_brockett.toml").read_text()
    assert "k = 3.0, k1 = 1.0" in text
    path.write_text(text.replace("k = 3.0, k1 = 1.0", "k = 2.0, k1 = 1.0"))
    bad = _cli("run", str(path), "--fmu-dir", str(fmu_dir), cwd=tmp_path)
    assert bad.returncode == 2 and f"{path}: components.controller.parameters" in bad.stderr, bad.stderr
    r = _cli("run", str(path), "--set", "controller.k1=0.5", "--stop-time", "1", "--out", str(tmp_path / "o"),
             "--fmu-dir", str(fmu_dir), cwd=tmp_path)
    assert r.returncode == 3, r.stderr


def test_set_of_an_invalid_combination_names_every_value(fmu_dir, tmp_path):
    r = _cli("run", "fig7_brockett", "--set", "controller.k1=1.5", "--set", "controller.k=2.5",
             "--fmu-dir", str(fmu_dir), cwd=tmp_path)
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert "--set controller.k1=1.5 --set controller.k=2.5" in r.stderr and "k must be > 2*k1" in r.stderr


def test_set_of_a_connected_input_is_refused(fmu_dir, tmp_path):
    r = _cli("run", "fig3_unicycle", "--set", "controller.x=5", "--fmu-dir", str(fmu_dir), cwd=tmp_path)
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert "controller.x is an input driven by the connection plant.x -> controller.x" in r.stderr


def test_scenario_value_for_a_connected_input_is_refused(fmu_dir, tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(FIG3.replace("parameters = { k = 1.0,", "parameters = { x = 5.0, k = 1.0,"))
    with pytest.raises(ScenarioError, match="parameters.x: controller.x is an input driven by the connection"):
        load_scenario(path, fmu_dir)


BAD = [
    ("x = [", "invalid TOML"),
    (FIG3.replace('fmu = "UnicyclePlant"', 'fmu = "UnicyclePlnt"'), "components.plant.fmu: unknown FMU 'UnicyclePlnt' (did you mean 'UnicyclePlant'?)"),
    (FIG3.replace('from = "plant.y"', 'from = "plant.yy"'), "connections[1].from: plant has no variable 'yy'"),
    (FIG3.replace('from = "plant.theta"\nto = "controller.theta"', 'from = "plant.x"\nto = "controller.theta"'), "unit mismatch"),
    (FIG3.replace('from = "plant.y"\nto = "controller.y"', 'from = "controller.u1"\nto = "plant.x"'), "is an output, not an input"),
    (FIG3.replace('[[connections]]\nfrom = "controller.u2"\nto = "plant.u2"', ''), "input plant.u2 is not connected"),
    (FIG3.replace("step = 1e-3", "step = -1e-3"), "step must be > 0"),
    (FIG3.replace("step = 1e-3", "step = 100.0"), "longer than the run"),
    (FIG3.replace("step = 1e-3", 'step = "fast"'), "simulation.step: expected a number"),
    (FIG3.replace("k = 1.0,", "kk = 1.0,"), "components.controller.parameters.kk: unknown variable 'kk' (did you mean 'k'?)"),
    (FIG3.replace('master = "gauss-seidel"', 'master = "newton"'), "unknown master 'newton'"),
    (FIG3.replace("[output]", "[outputs]"), "unknown key 'outputs' (did you mean 'output'?)"),
    (FIG3.replace("[simulation]", "[simulaton]"), "unknown key 'simulaton' (did you mean 'simulation'?)"),
    (FIG3.replace("stop_time = 30.0", "stoptime = 30.0"), "unknown key 'stoptime' (did you mean 'stop_time'?)"),
    (FIG3.replace('fmu = "UnicyclePlant"', 'fmu = "missing/Robot.fmu"'), "unknown FMU 'missing/Robot.fmu'"),
    (FIG3.replace("k = 1.0,", 'k = "1.0",'), "parameters.k: expected a number, got '1.0'"),
    (FIG3.replace("heading_mode = 0", "heading_mode = 0.5"), "heading_mode is an Integer (32 bits), got 0.5"),
    (FIG3.replace('from = "plant.x"', "from = 3"), "connections[0].from: expected 'component.variable', got 3"),
    (FIG3.replace("goal = [0.0, 0.0, 0.0]", "goal = [0.0, 0.0]"), "'state' and 'goal' must be lists of the same length"),
    (FIG3.replace("step = 1e-3", "step = 0.0"), "step must be > 0"),
    ("name = 'x'\n[simulation]\nstep = 0.1\nstop_time = 1.0\n", "components: expected one [components.NAME] table"),
    (FIG3.replace("k = 1.0,", "k = -1.0,"),
     "components.controller.parameters: DipoleUnicycleController: parameter k = -1.0 must be a finite number > 0"),
    (FIG3.replace("epsilon = 1e-3", "epsilon = 3.0"), "need epsilon < epsilon_exit (the band"),
    (FIG3.replace("stop_time = 30.0", "stop_time = inf"), "simulation.stop_time: expected a finite number, got inf"),
    (FIG3.replace("step = 1e-3", "step = 1e-12"), "gives more than 100,000,000 steps"),
    (FIG3.replace('master = "gauss-seidel"', 'master = "gauss-seidel"\nbackend = "rust"'),
     "simulation.backend: unknown backend 'rust'; choose from python, native"),
    (FIG3.replace('[components.plant]\nfmu = "UnicyclePlant"', '[components.plant]\nfmu = "UnicyclePlant"\nbackend = 1'),
     "components.plant.backend: unknown backend 1; choose from python, native"),
    (FIG3.replace('name = "fig3_unicycle"', "name = 5"), "name: expected a simple name"),
    (FIG3.replace('name = "fig3_unicycle"', 'name = "../../x"'), "name: expected a simple name"),
]


@pytest.mark.parametrize("text,message", BAD)
def test_malformed_scenarios_give_one_readable_line(fmu_dir, tmp_path, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path, fmu_dir)
    assert message in str(info.value) and str(path) in str(info.value)
    r = _cli("run", str(path), "--fmu-dir", str(fmu_dir), cwd=tmp_path)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "Traceback" not in r.stderr and message in r.stderr


@pytest.mark.parametrize("name", ["fig7_brockett", "brockett_x1_zero", "unicycle_goal_pose"])
def test_run_writes_figures_with_the_reference(fmu_dir, tmp_path, name, saved_figures):
    # x1_zero and goal_pose switch branch: the reference must go through the switches
    r = _cli("run", name, "--reference", "--stop-time", "5", "--out", str(tmp_path / "o"),
             "--fmu-dir", str(fmu_dir), cwd=tmp_path, figures=True)
    assert r.returncode == 3 and "goal not reached within 5 s" in r.stderr, r.stderr
    assert "warning" not in r.stderr, r.stderr  # figures not written would say so
    assert sorted(p.name for p in (tmp_path / "o").glob("*.png")) == ["inputs.png", "path.png", "states.png"]
    assert sorted(saved_figures) == ["inputs.png", "path.png", "states.png"]
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    deviation = summary["reference"]["controller"]["max_deviation"]
    assert "max deviation from the continuous reference (controller)" in r.stdout
    # every state panel and the u1, u2 panels draw the co-simulation and the reference the summary measured
    panels = saved_figures["states.png"].axes[::2] + saved_figures["inputs.png"].axes[:2]  # (beside a state: its deviation)
    steps = summary["steps"]
    columns = [*(c for c in deviation if c.startswith("plant.")), "controller.u1", "controller.u2"]
    assert len(panels) == len(columns) == 5
    for ax, column in zip(panels, columns):
        cosim, reference = ax.get_lines()[:2]  # (then the goal line of a state)
        assert reference.get_label() == "continuous reference" and reference.get_linestyle() == "--"
        assert np.array_equal(cosim.get_xdata(), reference.get_xdata()) and len(cosim.get_xdata()) == steps + 1
        assert np.max(np.abs(cosim.get_ydata() - reference.get_ydata())) == deviation[column], column
    branch = saved_figures["inputs.png"].axes[2].get_lines()[0].get_ydata()
    assert (len(set(branch)) > 1) == (name != "fig7_brockett")  # the runs that switch branch, drawn so


@pytest.mark.parametrize("mode,status", [(1, "fmi2Warning"), (2, "fmi2Discard"), (4, "fmi2Fatal")])
@pytest.mark.parametrize("master", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("backend", ["python", "native"])
def test_failing_fmu_mid_run_keeps_the_results_up_to_the_failure(fmu_dir, tmp_path, mode, status, master, backend):
    text = FIG3.replace('fmu = "UnicyclePlant"', 'fmu = "FaultyUnicyclePlant"').replace(
        "theta0 = -1.5707963267948966 }", f"theta0 = -1.5707963267948966, fail_time = 0.5, fail_mode = {mode} }}")
    path = tmp_path / "faulty.toml"
    path.write_text(text)
    r = _cli("run", str(path), "--master", master, "--out", str(tmp_path / "o"), "--fmu-dir", str(fmu_dir),
             "--backend", backend, cwd=tmp_path)
    assert r.returncode == 1 and "Traceback" not in r.stderr and r.stderr.count("\n") == 1
    assert "plant at t=0.5: fmi2DoStep returned " + status in r.stderr
    assert "injected fault in doStep at t=0.5" in r.stderr
    rows = (tmp_path / "o" / "results.csv").read_text().splitlines()
    assert len(rows) == 1 + 501 and rows[-1].startswith("0.5,")  # t = 0 ... 0.5, every row complete
    assert all(len(row.split(",")) == len(rows[0].split(",")) for row in rows)
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["status"] == "failed" and summary["end_time"] == 0.5 and "fmi2DoStep" in summary["message"]


def test_bad_files_and_paths_are_one_line_errors(fmu_dir, tmp_path):
    not_zip = tmp_path / "Broken.fmu"
    not_zip.write_text("not a zip")
    broken = tmp_path / "broken.toml"
    broken.write_text(FIG3.replace('fmu = "UnicyclePlant"', 'fmu = "Broken.fmu"'))
    latin = tmp_path / "latin.toml"
    latin.write_bytes("name = 'caf\xe9'\n".encode("latin-1"))
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    (tmp_path / "adir").mkdir()
    cases = [
        (("run", str(broken)), "components.plant.fmu:", "not a readable FMU (zip) file"),
        (("run", str(latin)), "latin.toml", "not a UTF-8 text file"),
        (("run", str(tmp_path / "adir")), "adir", "is a directory"),
        (("run", "fig7_brockett", "--stop-time", "1", "--out", str(a_file / "sub")), "a_file", ""),
        (("run", "fig7_brockett", "--stop-time", "inf"), "stop_time must be finite", ""),
        (("run", "fig7_brockett", "--step", "1e-300"), "more than 100,000,000 steps", ""),
        (("export-ssp", "fig7_brockett", "-o", str(tmp_path / "adir")), "adir", "is a directory"),
        (("build", "--out", str(a_file), "--fmu", "BrockettPlant"), "a_file", ""),
    ]
    for args, first, second in cases:
        r = _cli(*args, "--fmu-dir", str(fmu_dir), cwd=tmp_path) if args[0] != "build" else _cli(*args, cwd=tmp_path)
        assert r.returncode == 2, (args, r.stderr)
        assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr, (args, r.stderr)
        assert first in r.stderr and second in r.stderr, (args, r.stderr)


def test_fmu_message_is_reported_when_the_failing_fmu_is_not_the_last_loaded(fmu_dir, tmp_path):
    # the faulty plant first: its message must not be lost to the controller instantiated after it
    text = FIG3.replace('fmu = "UnicyclePlant"', 'fmu = "FaultyUnicyclePlant"').replace(
        "theta0 = -1.5707963267948966 }", "theta0 = -1.5707963267948966, fail_time = 0.5, fail_mode = 2 }")
    head, rest = text.split("[components.controller]")
    ctrl, plant = rest.split("[components.plant]")
    path = tmp_path / "plant_first.toml"
    path.write_text(head + "[components.plant]" + plant.split("[[connections]]", 1)[0] + "[components.controller]"
                    + ctrl + "[[connections]]" + plant.split("[[connections]]", 1)[1])
    r = _cli("run", str(path), "--out", str(tmp_path / "o"), "--fmu-dir", str(fmu_dir), cwd=tmp_path)
    assert r.returncode == 1 and "injected fault in doStep at t=0.5" in r.stderr, r.stderr


def test_second_run_into_the_same_folder_is_refused(fmu_dir, tmp_path):
    from dipole_fmu.runner import output_lock
    out = tmp_path / "o"
    out.mkdir()
    with output_lock(out):  # another run holds the folder
        r = _cli("run", "fig3_unicycle", "--out", str(out), "--fmu-dir", str(fmu_dir), cwd=tmp_path)
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert "another run is writing into this folder" in r.stderr and f"process {__import__('os').getpid()}" in r.stderr
    assert not (out / "results.csv").exists()
    r = _cli("run", "fig3_unicycle", "--stop-time", "0.5", "--out", str(out), "--fmu-dir", str(fmu_dir), cwd=tmp_path)
    assert r.returncode == 3, r.stderr  # the lock is released with its holder


def test_fmu_failing_to_instantiate_leaves_the_previous_results_untouched(fmu_dir, tmp_path):
    out = tmp_path / "o"
    r = _cli("run", "fig3_unicycle", "--stop-time", "0.5", "--out", str(out), "--fmu-dir", str(fmu_dir), cwd=tmp_path)
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.suffix in (".csv", ".json")}
    from conftest import cli_in_process, edited_fmu
    # its script module does not exist: the shim refuses to instantiate (pythonfmu's binary crashed)
    broken = edited_fmu(fmu_dir / "UnicyclePlant.fmu", tmp_path / "Broken.fmu", lambda name, data: (
        b"no_such_module" if name == "resources/slavemodule.txt" else data))
    path = tmp_path / "broken.toml"
    path.write_text(FIG3.replace('fmu = "UnicyclePlant"', f'fmu = "{broken}"'))
    r = _cli("run", str(path), "--out", str(out), "--fmu-dir", str(fmu_dir), cwd=tmp_path)
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert f"{broken}: fmi2Instantiate of 'plant' failed: UnicyclePlant: fmi2Instantiate refused: no Python script" \
        in r.stderr
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.suffix in (".csv", ".json")} == before


def test_disk_full_ends_the_csv_on_a_whole_row_and_says_which_file(fmu_dir, tmp_path):
    import resource
    import signal

    def limit_file_size():  # writes past 1.5 MB fail with EFBIG, as on a full disk
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (1_500_000, 1_500_000))
    out = tmp_path / "o"  # two_robots: 40 s at h = 1e-3, 12 columns, about 8 MB of CSV
    r = subprocess.run([sys.executable, "-m", "dipole_fmu.cli", "run", "two_robots", "--out", str(out),
                        "--fmu-dir", str(fmu_dir)], capture_output=True, text=True, cwd=tmp_path,
                       preexec_fn=limit_file_size)
    assert r.returncode == 4 and r.stderr.count("\n") == 1, r.stderr
    assert f"{out / 'results.csv'}: cannot write after t = " in r.stderr
    text = (out / "results.csv").read_text()
    assert text.endswith("\n") and 500_000 < len(text) <= 1_500_000  # (the blocks follow the loop's speed)
    widths = {len(line.split(",")) for line in text.splitlines()}
    assert widths == {13}  # time and 12 variables on every line, the last one whole
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed" and "results.csv: cannot write" in summary["message"]


def test_summary_is_written_atomically(tmp_path, monkeypatch):
    from dipole_fmu import files as results
    path = tmp_path / "summary.json"
    results.write_json(path, {"status": "completed"})

    def full(*args, **kwargs):
        raise OSError(28, "No space left on device")
    monkeypatch.setattr(results.json, "dump", full)
    with pytest.raises(results.ResultWriteError, match=f"{path}: cannot write: No space left on device"):
        results.write_json(path, {"status": "failed"})
    assert json.loads(path.read_text()) == {"status": "completed"}
    assert [p.name for p in tmp_path.iterdir()] == ["summary.json"]  # no temporary file left


@pytest.mark.parametrize("make,message", [
    (lambda p: p.write_text("a = " + "[" * 5000 + "]" * 5000), "invalid TOML: nested too deeply"),
    (lambda p: p.write_bytes(b"\xef\xbb\xbf" + FIG3.encode()), None),  # a UTF-8 BOM is fine
    (lambda p: p.write_text(FIG3 + "\n# " + "x" * (1 << 20)), "larger than 1,048,576 bytes"),
    (lambda p: __import__("os").mkfifo(p), "not a regular file"),
])
def test_unreadable_scenario_files_are_one_line_errors(fmu_dir, tmp_path, make, message):
    path = tmp_path / "s.toml"
    make(path)
    r = _cli("run", str(path), "--stop-time", "0.2", "--out", str(tmp_path / "o"), "--fmu-dir", str(fmu_dir),
             cwd=tmp_path)
    if message is None:
        assert r.returncode == 3, r.stderr
        return
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "Traceback" not in r.stderr, r.stderr
    assert message in r.stderr


def test_a_device_is_not_read_as_a_scenario(fmu_dir, tmp_path):
    r = subprocess.run([sys.executable, "-m", "dipole_fmu.cli", "run", "/dev/zero", "--fmu-dir", str(fmu_dir)],
                       capture_output=True, text=True, cwd=tmp_path, timeout=60)
    assert r.returncode == 2 and "/dev/zero: not a regular file" in r.stderr, r.stderr


@pytest.mark.parametrize("name", ["robot.a", "robot,a", 'robot"a', "1robot"])
def test_component_names_are_plain_identifiers(fmu_dir, tmp_path, name):
    path = tmp_path / "s.toml"
    path.write_text(FIG3.replace("[components.plant]", f"[components.{__import__('json').dumps(name)}]"))
    with pytest.raises(ScenarioError, match="a component name is a letter or '_'"):
        load_scenario(path, fmu_dir)


def test_a_start_time_too_large_for_the_step_is_refused(fmu_dir, tmp_path):
    path = tmp_path / "late.toml"
    path.write_text(FIG3.replace("stop_time = 30.0", "start_time = 1e14\nstop_time = 100000000000001.0"))
    r = _cli("run", str(path), "--fmu-dir", str(fmu_dir), cwd=tmp_path)
    assert r.returncode == 2 and "is too small for times up to 100000000000001.0" in r.stderr, r.stderr


def test_algebraic_loop_error_names_the_file(fmu_dir, tmp_path):
    # two Brockett controllers whose h (m2) feeds the other's x3 (m2): h depends on x3 directly
    path = tmp_path / "loop.toml"
    path.write_text("""
[simulation]
step = 0.01
stop_time = 1.0
[components.a]
fmu = "DipoleBrockettController"
[components.b]
fmu = "DipoleBrockettController"
[components.plant]
fmu = "BrockettPlant"
""" + "".join(f'[[connections]]\nfrom = "{s}"\nto = "{d}"\n' for s, d in [
        ("plant.x1", "a.x1"), ("plant.x2", "a.x2"), ("plant.x1", "b.x1"), ("plant.x2", "b.x2"),
        ("a.h", "b.x3"), ("b.h", "a.x3"), ("a.u1", "plant.u1"), ("a.u2", "plant.u2")]))
    r = _cli("run", str(path), "--out", str(tmp_path / "o"), "--fmu-dir", str(fmu_dir), cwd=tmp_path)
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert f"{path}: algebraic loop through direct feedthrough between: a, b" in r.stderr
    assert not (tmp_path / "o" / "results.csv").exists()


def test_long_text_is_cut_in_figures(fmu_dir, tmp_path):
    import dataclasses
    from dipole_fmu.analysis.plots import TITLE_LINES, make_figures
    from dipole_fmu.runner import run_scenario
    scenario = load_scenario(SCENARIO_DIR / "fig3_unicycle.toml", fmu_dir)
    scenario = dataclasses.replace(scenario, description="x" * 200_000, stop_time=0.5, step=0.01)
    result = run_scenario(scenario, tmp_path / "o")
    for fig in make_figures(scenario, result.loops, result.t, result.data).values():
        lines = fig._suptitle.get_text().splitlines()  # wrapped, at most TITLE_LINES lines, the last one saying it goes on
        assert len(lines) == TITLE_LINES and lines[-1].endswith("…") and max(map(len, lines)) <= 200
        assert fig.get_size_inches()[0] < 20


@pytest.mark.parametrize("edit,message", [
    (lambda name, data: __import__("re").sub(rb"<CoSimulation[^>]*/>", b"", data) if name == "modelDescription.xml"
     else data, "has neither a CoSimulation nor a ModelExchange interface"),
    (lambda name, data: None if name.startswith("binaries/linux64/") else data, "no binary for this platform (linux64)"),
    (lambda name, data: b"not a library" if name == "binaries/linux64/UnicyclePlant.so" else data, "does not load"),
])
def test_third_party_fmu_problems_name_the_file(fmu_dir, tmp_path, edit, message):
    import zipfile
    broken = tmp_path / "Other.fmu"
    with zipfile.ZipFile(fmu_dir / "UnicyclePlant.fmu") as zin, zipfile.ZipFile(broken, "w") as zout:
        for item in zin.infolist():
            data = edit(item.filename, zin.read(item))
            if data is not None:
                zout.writestr(item, data)
    path = tmp_path / "s.toml"
    path.write_text(FIG3.replace('fmu = "UnicyclePlant"', f'fmu = "{broken}"'))
    r = _cli("run", str(path), "--fmu-dir", str(fmu_dir), cwd=tmp_path)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "internal error" not in r.stderr, r.stderr
    assert f"{broken}: " in r.stderr and message in r.stderr


def test_ctrl_c_during_the_first_use_build_is_one_line(tmp_path):
    import signal
    import time
    import os
    temp = tmp_path / "tmp"
    temp.mkdir()
    proc = subprocess.Popen([sys.executable, "-m", "dipole_fmu.cli", "run", "--fmu-dir", str(tmp_path / "fmus"),
                             "--out", str(tmp_path / "o")], stderr=subprocess.PIPE, text=True, cwd=tmp_path,
                            env=dict(os.environ, TMPDIR=str(temp)))
    deadline = time.monotonic() + 60
    while not list(temp.glob("dipole_fmu_build_*")) and time.monotonic() < deadline:
        time.sleep(0.01)  # until the first FMU build has started
    proc.send_signal(signal.SIGINT)  # wherever it lands before the run (build, instantiation): one line
    err = proc.communicate(timeout=120)[1]
    said = [line for line in err.splitlines() if not line.startswith("dipole-fmu: building ")]  # (the first use says so)
    assert proc.returncode == 130 and len(said) == 1 and "Traceback" not in err, err
    assert "interrupted" in err
    # nothing half-built: no file but a whole FMU (the folders a build makes first may stay, empty)
    assert not [p for p in (tmp_path / "fmus").rglob("*") if p.is_file() and p.suffix != ".fmu"]


def test_a_failed_final_summary_leaves_running_not_an_old_status(fmu_dir, tmp_path, monkeypatch):
    import dataclasses
    from dipole_fmu import runner
    from dipole_fmu.errors import ResultWriteError
    out = tmp_path / "o"
    scenario = dataclasses.replace(load_scenario(SCENARIO_DIR / "fig3_unicycle.toml", fmu_dir), stop_time=0.2)
    runner.run_scenario(scenario, out)
    assert json.loads((out / "summary.json").read_text())["status"] == "not converged"  # (0.2 s: far from the goal)
    real, calls = runner.write_json, []

    def failing_second(path, summary):
        calls.append(summary["status"])
        if len(calls) == 2:
            raise ResultWriteError(f"{path}: cannot write: No space left on device")
        real(path, summary)
    monkeypatch.setattr(runner, "write_json", failing_second)
    with pytest.raises(ResultWriteError, match="summary.json: cannot write"):
        runner.run_scenario(scenario, out)
    assert calls[0] == "running" and json.loads((out / "summary.json").read_text())["status"] == "running"


def test_output_files_get_the_usual_mode(fmu_dir, tmp_path):
    import os
    import stat
    r = subprocess.run(["sh", "-c", f"umask 022 && {sys.executable} -m dipole_fmu.cli run fig3_unicycle --stop-time 0.2"
                        f" --out {tmp_path / 'o'} --fmu-dir {fmu_dir}; run=$?; {sys.executable} -m dipole_fmu.cli"
                        f" export-ssp fig3_unicycle -o {tmp_path / 'x.ssp'} --fmu-dir {fmu_dir}; echo $run $?"],
                       capture_output=True, text=True)
    assert r.stdout.splitlines()[-1] == "3 0", r.stderr  # the run is too short to reach the goal
    for path in (tmp_path / "o" / "summary.json", tmp_path / "x.ssp", tmp_path / "o" / "results.csv"):
        assert stat.S_IMODE(os.stat(path).st_mode) == 0o644, path


def test_integer_values_beyond_32_bits_are_refused(fmu_dir, tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(FIG3.replace("heading_mode = 0", f"heading_mode = {2**32 + 1}"))
    with pytest.raises(ScenarioError, match="heading_mode is an Integer .32 bits."):
        load_scenario(path, fmu_dir)


@pytest.mark.slow  # (about 5 s)
def test_output_interval_decimates_the_csv_and_the_summary_sees_every_step(fmu_dir, tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(FIG3.replace("[output]\n", "[output]\ninterval = 0.05\n").replace("stop_time = 30.0", "stop_time = 1.0"))
    r = _cli("run", str(path), "--out", str(tmp_path / "o"), "--fmu-dir", str(fmu_dir), "--backend", "native",
             cwd=tmp_path)
    assert r.returncode == 3, r.stderr
    rows = (tmp_path / "o" / "results.csv").read_text().splitlines()[1:]
    times = [float(row.split(",")[0]) for row in rows]
    assert times == pytest.approx([0.05 * k for k in range(21)], abs=1e-12) and len(times) == 21
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["steps"] == 1000 and summary["output_interval"] == pytest.approx(0.05)
    assert summary["loop_steps_per_s"] > 0 and summary["loop_seconds"] <= summary["wall_time_s"]
    # the command line's interval instead, and one that is no multiple of the step
    r = _cli("run", str(path), "--out", str(tmp_path / "p"), "--fmu-dir", str(fmu_dir), "--backend", "native",
             "--output-interval", "0.3", cwd=tmp_path)
    times = [float(row.split(",")[0]) for row in (tmp_path / "p" / "results.csv").read_text().splitlines()[1:]]
    assert times == pytest.approx([0.0, 0.3, 0.6, 0.9, 1.0], abs=1e-12)  # and always the last point
    r = _cli("run", str(path), "--fmu-dir", str(fmu_dir), "--output-interval", "0.0015", cwd=tmp_path)
    assert r.returncode == 2 and "--output-interval: the output interval 0.0015 is not a multiple of the step 0.001" \
        in r.stderr and r.stderr.count("\n") == 1
    bad = tmp_path / "bad.toml"
    bad.write_text(FIG3.replace("[output]\n", "[output]\ninterval = -1.0\n"))
    r = _cli("run", str(bad), "--fmu-dir", str(fmu_dir), cwd=tmp_path)
    assert r.returncode == 2 and "output.interval: the output interval -1.0 must be a finite number > 0" in r.stderr


@pytest.mark.slow  # (over 5 s)
def test_output_format_from_the_file_and_a_bad_one_named(fmu_dir, tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(FIG3.replace("[output]\n", '[output]\nformat = "parquet"\n').replace("stop_time = 30.0",
                                                                                       "stop_time = 0.5"))
    r = _cli("run", str(path), "--out", str(tmp_path / "o"), "--fmu-dir", str(fmu_dir), "--backend", "native",
             cwd=tmp_path)
    assert r.returncode == 3, r.stderr
    assert (tmp_path / "o" / "results.parquet" / "part-000000.parquet").is_file()
    assert not (tmp_path / "o" / "results.csv").exists()
    r = _cli("run", str(path), "--out", str(tmp_path / "c"), "--fmu-dir", str(fmu_dir), "--backend", "native",
             "--format", "csv", cwd=tmp_path)  # the command line's format wins
    assert r.returncode == 3 and (tmp_path / "c" / "results.csv").is_file()
    bad = tmp_path / "bad.toml"
    bad.write_text(FIG3.replace("[output]\n", '[output]\nformat = "hdf5"\n'))
    r = _cli("run", str(bad), "--fmu-dir", str(fmu_dir), cwd=tmp_path)
    assert r.returncode == 2 and r.stderr.count("\n") == 1
    assert "output.format: unknown result format 'hdf5'; choose from csv, parquet" in r.stderr


def test_loading_builds_nothing_and_a_run_builds_what_it_needs(tmp_path):
    from dipole_fmu.scenario import find_scenario, load_scenario
    empty = tmp_path / "fmus"
    scenario = load_scenario(find_scenario("fig7_brockett"), empty, backend="native")
    assert not empty.exists()  # no FMU built, no folder made
    assert not scenario.is_resolved and [scenario.descriptions[c].guid for c in ("controller", "plant")] == \
        ["declared", "declared"]
    resolved = scenario.resolved()
    assert resolved.is_resolved and resolved.resolved() is resolved
    assert sorted(p.name for p in (empty / "native").glob("*.fmu")) == ["BrockettPlant.fmu", "DipoleBrockettController.fmu"]
    assert [c.fmu for c in resolved.components] == [c.fmu for c in scenario.components]  # where loading said
    assert all(resolved.descriptions[c].guid != "declared" for c in ("controller", "plant"))


def _interface(md):
    """What a scenario is checked against: the variables, the model's name and version, the outputs'
    dependencies and the default experiment."""
    variables = [(v.name, v.valueReference, v.causality, v.variability, v.type, v.unit, v.start, v.description,
                  v.initial) for v in md.modelVariables]
    outputs = [(u.variable.name, sorted(d.name for d in (u.dependencies or ()))) for u in md.outputs]
    experiment = md.defaultExperiment
    return (md.modelName, md.fmiVersion, md.coSimulation.modelIdentifier, variables, outputs,
            None if experiment is None else (experiment.startTime, experiment.stopTime, experiment.stepSize))


def test_the_declared_descriptions_equal_the_built_ones(fmi3_dir):
    from dipole_fmu.packaging.backends import BACKENDS, FMUS_BY_NAME, declared_description, fmu_path
    from fmpy import read_model_description
    compared = 0
    for name in FMUS_BY_NAME:
        for fmi in (2, 3):
            for backend in BACKENDS:
                built = read_model_description(str(fmu_path(fmi3_dir, name, backend, fmi)))
                assert _interface(declared_description(name, fmi, backend)) == _interface(built), (name, backend, fmi)
                compared += 1
    assert compared == 4 * len(FMUS_BY_NAME)


@pytest.mark.parametrize("loop", ["compiled", "python"])
def test_a_run_that_cannot_move_stops_at_once_as_stalled(fmu_dir, tmp_path, monkeypatch, loop):
    # at the goal position with the wrong heading the law gives u = 0 (r = 0): such a start never
    # moves; it ran to its stop time saying nothing (and, in the compiled loop, row by row in Python)
    if loop == "python":
        monkeypatch.setenv("DIPOLE_FMU_PYTHON_LOOP", "1")
    r = _cli("run", "fig3_unicycle", "--set", "plant.x0=0", "--set", "plant.y0=0", "--set",
             "plant.theta0=1.5707963267948966", "--no-figures", "--fmu-dir", fmu_dir, "--out", tmp_path / "o",
             cwd=tmp_path)
    assert r.returncode == 3 and r.stderr.count("\n") == 1 and "stalled at t=0.1: the inputs have been 0" in r.stderr
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["status"] == "stalled" and summary["steps"] == 100 and summary["goal"]["reached"] is False
    # a start that moves is no stall, even where its inputs pass through 0
    r = _cli("run", "fig3_unicycle", "--no-figures", "--fmu-dir", fmu_dir, "--out", tmp_path / "p", cwd=tmp_path)
    assert r.returncode == 0 and json.loads((tmp_path / "p" / "summary.json").read_text())["status"] == "goal reached"
