"""Sweeps (dipole_fmu.sweep): the points, one point's row, and sweeps on Dask: a real scheduler and
workers as separate processes, a worker killed mid-sweep, a point that crashes its worker, resuming."""
import json
import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from dipole_fmu.scenario import SCENARIO_DIR, find_scenario, load_scenario
from dipole_fmu.sweep.points import Axis, SweepError, parse_axis, sweep_points
from dipole_fmu.sweep.run import OUTCOME_COLUMNS, SweepSpec, local_scenario, run_point

from conftest import cli_in_process

GRID = ["--grid", "plant.x0=-2:2:7", "--grid", "plant.y0=-1.5:1.5:4", "--grid", "plant.theta0=-3.14159:3.14159:3"]


def _cli(*args, cwd, **kwargs):
    return subprocess.run([sys.executable, "-m", "dipole_fmu.cli", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, **kwargs)


def test_a_grid_is_inclusive_and_a_full_turn_does_not_repeat_its_end():
    units = {"plant.theta0": "rad", "plant.x0": "m", "controller.k": None}
    x = parse_axis("plant.x0=-2:2:5", units.get)
    assert x.values() == [-2.0, -1.0, 0.0, 1.0, 2.0] and not x.periodic
    theta = parse_axis("plant.theta0=-3.14159:3.14159:16", units.get)
    values = theta.values()
    assert theta.periodic and len(values) == 16 and values[0] == -3.14159
    assert values[-1] == pytest.approx(3.14159 - 2 * 3.14159 / 16) and max(values) < 3.14159
    half = parse_axis("plant.theta0=0:3.14159:3", units.get)  # half a turn: both ends are headings of their own
    assert not half.periodic and half.values() == [0.0, 3.14159 / 2, 3.14159]
    points = sweep_points([x, theta])
    assert len(points) == 80 and points[1] == {"plant.x0": -2.0, "plant.theta0": values[1]}  # the last axis fastest


def test_samples_are_uniform_within_the_ranges_and_reproducible():
    axes = [Axis("plant.x0", -2.0, 2.0, 41), Axis("controller.k", 0.5, 3.0, 2)]
    a, b = sweep_points(axes, samples=2000, seed=7), sweep_points(axes, samples=2000, seed=7)
    assert a == b and a != sweep_points(axes, samples=2000, seed=8)
    k = np.array([p["controller.k"] for p in a])
    assert k.min() >= 0.5 and k.max() < 3.0 and abs(k.mean() - 1.75) < 0.05


@pytest.mark.parametrize("text,said", [("plant.x0=-2:2", "expected COMPONENT.NAME=START:STOP:COUNT"),
                                       ("plant.x0=a:2:3", "START and STOP must be numbers"),
                                       ("plant.x0=-2:2:0", "COUNT must be at least 1"),
                                       ("plant.x0=-2:2:2.5", "COUNT must be a whole number"),
                                       ("plant.x0=1:1:3", "START equals STOP")])
def test_bad_axes_are_refused_naming_the_option(text, said):
    with pytest.raises(SweepError, match=said):
        parse_axis(text)


def test_command_line_refusals_are_one_line(fmu_dir, tmp_path):
    for grid, said in ((["plant.x=-1:1:3"], "--grid plant.x: x is an output"),
                       (["plant.u1=-1:1:3"], "is an input driven by the connection"),
                       (["robot.x0=-1:1:3"], "unknown component 'robot'"),
                       (["plant.x0=-1:1:3", "plant.x0=0:1:2"], "plant.x0 is swept twice")):
        r = cli_in_process("sweep", "fig3_unicycle", *[a for g in grid for a in ("--grid", g)], "--out", tmp_path / "o",
                 "--fmu-dir", fmu_dir, cwd=tmp_path)
        assert r.returncode == 2 and said in r.stderr and r.stderr.count("\n") == 1, r.stderr


@pytest.fixture(scope="module")
def fig3(fmu_dir):
    from dipole_fmu.packaging.backends import BuiltinFmus
    sc = load_scenario(find_scenario("fig3_unicycle"), BuiltinFmus(fmu_dir), backend="native")
    return sc.with_overrides(stop_time=10.0)


def one_by_one(fig3, points):
    """The rows of the points run one at a time in this process."""
    scenario = local_scenario(SweepSpec.of(fig3))
    return [run_point(scenario, values) for values in points]


def _same_rows(table, expected):
    rows = table.to_pylist()
    assert [r["id"] for r in rows] == list(range(len(expected)))
    for row, want in zip(rows, expected):
        for column in OUTCOME_COLUMNS:
            if column != "wall_time_s":
                assert row[column] == want[column] or (row[column] != row[column] and want[column] != want[column]), \
                    (row["id"], column, row[column], want[column])


def test_a_point_row_has_what_the_summary_has(fig3):
    row = one_by_one(fig3, [{"plant.x0": -2.0, "plant.y0": 0.5, "plant.theta0": 0.0}])[0]
    assert row["status"] == "goal reached" and row["converged"] and 8 < row["time_to_goal"] < 9
    assert row["distance"] < 1e-3 and row["path_length"] > 2.0 and 0 < row["max_abs_u1"] <= 1.0
    assert row["effort_u2"] > 0 and row["branch_switches"] == 0 and row["steps"] == round(row["time_to_goal"] / 1e-3)
    refused = one_by_one(fig3, [{"controller.k": -1.0}])[0]
    assert refused["status"] == "refused" and "parameter k = -1.0 must be a finite number > 0" in refused["message"]


def test_a_wheel_limited_point_reports_the_largest_wheel_speed_commanded(fmu_dir, tmp_path):
    # the row's peak from the plant's applied outputs equals the largest (|u1| + |u2| b/2)/r of the
    # commands the plant was given (every recorded command but the last, after which no step is made)
    from dipole_fmu.packaging.backends import BuiltinFmus
    from dipole_fmu.testing.run import run_cosim
    path = find_scenario("unicycle_wheel_limits")
    sc = load_scenario(path, BuiltinFmus(fmu_dir), backend="native").with_overrides(stop_time=2.0)
    for saturation in (0, 1):
        row = run_point(local_scenario(SweepSpec.of(sc)), {"plant.saturation": saturation})
        run = run_cosim(path, fmu_dir, tmp_path / str(saturation), backend="native", stop_time=2.0,
                        sets={"plant.saturation": saturation})
        u1, u2 = run.columns["controller.u1"][:-1], run.columns["controller.u2"][:-1]
        commanded = np.max((np.abs(u1) + np.abs(u2) * 0.3 / 2) / 0.05)
        assert commanded > 1000 and row["peak_wheel_speed"] == pytest.approx(commanded, rel=1e-12)
    assert run_point(local_scenario(SweepSpec.of(load_scenario(find_scenario("fig3_unicycle"), BuiltinFmus(fmu_dir),
                     backend="native").with_overrides(stop_time=1.0))), {})["peak_wheel_speed"] is None  # no wheels


def _start_cluster(tmp_path, workers=2):
    """A Dask scheduler and ``workers`` single-threaded workers, each its own process."""
    file = tmp_path / "scheduler.json"
    dask = [sys.executable, "-m", "distributed.cli.dask_scheduler"]
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    scheduler = subprocess.Popen(dask + ["--scheduler-file", str(file), "--port", "0", "--no-dashboard"], **quiet)
    deadline = time.time() + 60
    while not file.is_file() and time.time() < deadline:
        time.sleep(0.1)
    procs = [scheduler] + [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", "--scheduler-file",
                                             str(file), "--nthreads", "1", "--nworkers", "1", "--no-nanny",
                                             "--no-dashboard"], **quiet) for _ in range(workers)]
    from distributed import Client
    with Client(scheduler_file=str(file), timeout="60s") as client:
        client.wait_for_workers(workers, timeout=60)
    return file, procs


def _stop(procs):
    for p in procs:
        if p.poll() is None:
            p.kill()
        p.wait(timeout=30)


@pytest.mark.slow  # (over 5 s)
def test_a_sweep_on_a_scheduler_and_two_workers_equals_the_points_one_by_one(fig3, fmu_dir, tmp_path):
    import pyarrow.parquet as pq
    file, procs = _start_cluster(tmp_path)
    try:
        r = _cli("sweep", "fig3_unicycle", *GRID, "--stop-time", 10, "--backend", "native", "--scheduler", file,
                 "--out", tmp_path / "s", "--fmu-dir", fmu_dir, "--batch-size", 5, cwd=tmp_path)
    finally:
        _stop(procs)
    assert r.returncode == 0, r.stderr
    table = pq.read_table(tmp_path / "s" / "points.parquet")
    points = sweep_points([parse_axis(g, {"plant.theta0": "rad"}.get) for g in GRID[1::2]])
    assert len(points) == 84 and table.column("plant.theta0").to_pylist()[:3] == [p["plant.theta0"] for p in points[:3]]
    _same_rows(table, one_by_one(fig3, points))
    summary = json.loads((tmp_path / "s" / "summary.json").read_text())
    assert summary["done"] == 84 and summary["backend"] == "native" and summary["workers"] == 2
    assert 0 < summary["fraction_converged"] < 1 and "84 of 84 points" in r.stdout
    rate = summary["throughput"]  # of the points this run computed
    assert rate["points"] == 84 and rate["steps"] == sum(table.column("steps").to_pylist())
    assert rate["points_per_s"] == pytest.approx(84 / summary["wall_time_s"]) and 0 < rate["loop_share"] < 1


@pytest.mark.slow  # (over 5 s)
def test_a_worker_killed_mid_sweep_loses_and_duplicates_nothing(fig3, fmu_dir, tmp_path):
    import pyarrow.parquet as pq
    file, procs = _start_cluster(tmp_path)
    out = tmp_path / "s"
    grid = ["--grid", "plant.x0=-2:2:15", "--grid", "plant.y0=-2:2:15"]  # 225 points, some 30,000 steps long
    try:
        sweep = subprocess.Popen([sys.executable, "-m", "dipole_fmu.cli", "sweep", "fig3_unicycle", *grid, "--backend",
                                  "native", "--scheduler", str(file), "--out", str(out), "--fmu-dir", str(fmu_dir),
                                  "--batch-size", "3"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                 cwd=tmp_path)
        deadline = time.time() + 120
        while time.time() < deadline and not list((out / "points").glob("part-*")):
            time.sleep(0.05)
        at_kill = sum(pq.read_metadata(p).num_rows for p in (out / "points").glob("part-*"))
        procs[1].kill()  # a worker, mid-sweep, with a batch in hand
        stdout, stderr = sweep.communicate(timeout=300)
    finally:
        _stop(procs)
    assert sweep.returncode == 0, stderr
    assert 0 < at_kill < 225  # the kill came mid-sweep (75 batches of 3)
    rows = pq.read_table(out / "points.parquet").to_pylist()
    assert [r["id"] for r in rows] == list(range(225))
    assert {r["status"] for r in rows} <= {"goal reached", "not converged", "stalled"}
    parts = [pq.read_table(p).column("id").to_pylist() for p in sorted((out / "points").glob("part-*"))]
    assert sorted(i for part in parts for i in part) == list(range(225))  # each point in one part only


def _crash_scenario(tmp_path):
    text = (SCENARIO_DIR / "fig3_unicycle.toml").read_text().replace('fmu = "UnicyclePlant"', 'fmu = "FaultyUnicyclePlant"')
    text = text.replace("parameters = { x0 = 0.1, y0 = 0.5, theta0 = -1.5707963267948966 }",
                        "parameters = { x0 = 0.1, y0 = 0.5, theta0 = -1.5707963267948966, fail_mode = 5 }")
    path = tmp_path / "crash.toml"
    path.write_text(text.replace("stop_time = 30.0", "stop_time = 2.0"))
    return path


def test_a_batch_on_reused_instances_gives_the_rows_point_by_point_and_a_failing_point_fails_alone(fmu_dir, tmp_path):
    # the native FMUs serve a batch's points on one set of instances (reset between points); points
    # that fail mid-run (fmi2Discard, fmi2Error, fmi2Fatal: the instance cannot be reset and is made
    # anew) are failed rows, and every point after them is exact: equal to its point-by-point row
    from dipole_fmu.sweep.run import PointRunner
    text = _crash_scenario(tmp_path).read_text().replace("fail_mode = 5", "fail_mode = 2").replace(
        "stop_time = 2.0", "stop_time = 8.0")
    path = tmp_path / "faulty.toml"
    path.write_text(text)
    scenario = load_scenario(path, fmu_dir, backend="native").resolved()
    points = [{"plant.fail_time": 9.0, "plant.x0": 0.2}, {"plant.fail_time": 0.5, "plant.fail_mode": 2.0},
              {"plant.fail_time": 9.0, "plant.x0": 0.3}, {"plant.fail_time": 0.25, "plant.fail_mode": 3.0},
              {"plant.fail_time": 9.0, "plant.y0": -0.4}, {"plant.fail_time": 0.75, "plant.fail_mode": 4.0},
              {"plant.fail_time": 9.0, "plant.theta0": 1.0}, {"plant.fail_time": 9.0, "plant.x0": -50.0}]
    with PointRunner(scenario) as runner:
        assert runner.reuse
        batch = [runner.run(values) for values in points]
    alone = [run_point(scenario, values) for values in points]
    assert [row["status"] == "failed" for row in batch] == [False, True, False, True, False, True, False, False]
    assert {row["status"] for row in batch} == {"failed", "goal reached", "not converged"}
    assert "fmi2Discard" in batch[1]["message"] and "fmi2Error" in batch[3]["message"] and "fmi2Fatal" in batch[5]["message"]
    times = ("wall_time_s", "loop_time_s")
    for mine, reference in zip(batch, alone):
        assert {k: v for k, v in mine.items() if k not in times} == {k: v for k, v in reference.items() if k not in times}


def _in_c(monkeypatch):
    """Count the points the C runs (CompiledBatch.run's rows that are not handed back)."""
    from dipole_fmu.sweep import batch
    counted, run = [0], batch.CompiledBatch.run

    def counting(self, points):
        rows = run(self, points)
        counted[0] += sum(row is not None for row in rows)
        return rows
    monkeypatch.setattr(batch.CompiledBatch, "run", counting)
    return counted


def _without_times(row):
    return {k: v for k, v in row.items() if k not in ("wall_time_s", "loop_time_s")}


def test_a_batch_in_c_gives_the_rows_point_by_point(fig3, monkeypatch):
    # the points after a batch's first in one C call (reset, start values, initialization, loop,
    # statistics, goal and stall tests): the rows of the points one by one, every number; a value
    # the FMU refuses (NaN) and the goal position (a stall) among them
    from dipole_fmu.sweep.run import PointRunner
    in_c = _in_c(monkeypatch)
    rng = np.random.default_rng(29)
    points = [{"plant.x0": float(x), "plant.y0": float(y), "plant.theta0": float(th)}
              for x, y, th in zip(rng.uniform(-2, 2, 120), rng.uniform(-2, 2, 120), rng.uniform(-3.2, 3.2, 120))]
    points[7] = {"plant.x0": 0.0, "plant.y0": 0.0, "plant.theta0": math.pi / 2}
    points[30] = {"plant.x0": float("nan"), "plant.y0": 0.0, "plant.theta0": 0.0}
    points[50] = {"plant.x0": -1.0}  # (other names: the scenario's y0 and theta0, by the Python path)
    scenario = local_scenario(SweepSpec.of(fig3))
    with PointRunner(scenario) as runner:
        batch = runner.run_many(list(enumerate(points)))
    assert [pid for pid, _ in batch] == list(range(len(points)))
    alone = [run_point(scenario, values) for values in points]
    assert {row["status"] for _, row in batch} == {"goal reached", "not converged", "stalled", "refused"}
    for (_, mine), reference in zip(batch, alone):
        assert _without_times(mine) == _without_times(reference)
    # (by the Python path: the first point, the refused one, the one of other names and the one after it)
    assert in_c[0] == len(points) - 4


@pytest.mark.parametrize("mode,said", [(2, "fmi2Discard"), (3, "fmi2Error"), (4, "fmi2Fatal")])
def test_a_point_whose_fmu_fails_in_a_batch_in_c_fails_alone(fmu_dir, tmp_path, monkeypatch, mode, said):
    # the fault-injection plant fails at fail_time: the C hands the point back, the Python path
    # makes its row (after fmi2Fatal the instances are made anew) and the C takes the rest
    from dipole_fmu.sweep.run import PointRunner
    in_c = _in_c(monkeypatch)
    path = tmp_path / "faulty.toml"
    path.write_text(_crash_scenario(tmp_path).read_text().replace("fail_mode = 5", f"fail_mode = {mode}").replace(
        "stop_time = 2.0", "stop_time = 4.0"))
    scenario = load_scenario(path, fmu_dir, backend="native").resolved()
    points = [{"plant.fail_time": t, "plant.x0": x} for t, x in
              ((9.0, 0.2), (9.0, 0.3), (0.5, 0.1), (9.0, -0.4), (1.25, 0.1), (9.0, 1.0), (9.0, -50.0))]
    with PointRunner(scenario) as runner:
        batch = [row for _, row in runner.run_many(list(enumerate(points)))]
    alone = [run_point(scenario, values) for values in points]
    assert [row["status"] == "failed" for row in batch] == [False, False, True, False, True, False, False]
    assert said in batch[2]["message"] and said in batch[4]["message"]
    for mine, reference in zip(batch, alone):
        assert _without_times(mine) == _without_times(reference)
    # the points after each failure: after fmi2Discard and fmi2Error on the reset instances; after
    # fmi2Fatal from the point after the next (that one makes the instances anew)
    assert in_c[0] == (2 if mode == 4 else 4)


def test_a_time_limit_ends_a_point_in_a_batch_in_c(fmu_dir, tmp_path, monkeypatch):
    from dipole_fmu.sweep.run import PointRunner
    in_c = _in_c(monkeypatch)
    scenario = load_scenario(_slow_and_fast(tmp_path, 1e5), fmu_dir, backend="native").resolved()
    with PointRunner(scenario, timeout=0.2) as runner:
        rows = [row for _, row in runner.run_many([(0, {"plant.fail_time": 1e9}), (1, {"plant.fail_time": 2e9})])]
    assert in_c[0] == 1 and [row["status"] for row in rows] == ["timeout", "timeout"]
    assert rows[1]["message"].startswith("the point's time limit of 0.2 s was reached at t = ")
    assert 0 < rows[1]["steps"] < 1e8 and 0.2 <= rows[1]["wall_time_s"] < 1.0


@pytest.mark.slow  # (over 5 s)
def test_a_point_that_crashes_its_worker_fails_alone(fmu_dir, tmp_path):
    # fail_mode 5 aborts the worker's process in the doStep that reaches fail_time: points with
    # fail_time < 2 (the stop time) crash, the others run; a batch holding both keeps the others
    r = _cli("sweep", _crash_scenario(tmp_path), "--grid", "plant.fail_time=0.5:4.5:9", "--backend", "native",
             "--workers", 2, "--retries", 1, "--batch-size", 4, "--out", tmp_path / "s", "--fmu-dir", fmu_dir,
             "--timeout", 30, cwd=tmp_path, timeout=600)
    assert r.returncode == 0, r.stderr
    import pyarrow.parquet as pq
    rows = pq.read_table(tmp_path / "s" / "points.parquet").to_pylist()
    assert [r["id"] for r in rows] == list(range(9))
    for row in rows:
        crashes = row["plant.fail_time"] < 2.0
        assert (row["status"] == "worker lost") == crashes, row
        if crashes:
            assert "KilledWorker" in row["message"]
        else:
            assert row["status"] == "not converged" and row["steps"] == 2000, (row["id"], row["status"], row["message"])


def _crashing_and_healthy(tmp_path, backend, fmu_dir, **kwargs):
    """The fault plant's points over fail_time 0.1 .. 2 on one worker, retries 1: those with fail_time
    < 2 (the stop time) abort their worker, the last runs to its stop time."""
    return _cli("sweep", _crash_scenario(tmp_path), "--grid", "plant.fail_time=0.1:2:6", "--backend", backend,
                "--workers", 1, "--retries", 1, "--out", tmp_path / "s", "--fmu-dir", fmu_dir, "--timeout", 30,
                cwd=tmp_path, **kwargs)


def _crashed_or_computed(out, fail_times):
    import pyarrow.parquet as pq
    rows = pq.read_table(out / "points.parquet").to_pylist()
    assert [r["plant.fail_time"] for r in rows] == pytest.approx(fail_times)
    for row in rows:
        if row["plant.fail_time"] < 2.0:
            assert row["status"] == "worker lost" and "KilledWorker" in row["message"], row
        else:
            assert row["status"] == "not converged" and row["steps"] == 2000, (row["id"], row["status"], row["message"])


@pytest.mark.slow  # (over 5 s)
@pytest.mark.parametrize("backend", ["native", "python"])
def test_a_sweep_whose_points_crash_its_only_worker_computes_the_others(fmu_dir, tmp_path, backend):
    # Dask's cluster closed a nanny whose worker was not back some time after a death (15 s; 1 s
    # here, so that it comes at once): the sweep then had no worker and waited for ever, no point
    # written. Now its nanny stays, and a worker no longer restarted is started again
    env = {**os.environ, "DASK_DISTRIBUTED__DEPLOY__LOST_WORKER_TIMEOUT": "1s"}
    r = _crashing_and_healthy(tmp_path, backend, fmu_dir, env=env, timeout=400)  # (the hang guard: minutes)
    assert r.returncode == 0, r.stderr
    assert "6 of 6 points" in r.stdout and "5 worker lost, 1 not converged" in r.stdout, r.stdout
    _crashed_or_computed(tmp_path / "s", np.linspace(0.1, 2, 6))


@pytest.mark.slow  # (over 5 s)
def test_a_sweep_starts_again_the_local_workers_dask_gave_up(fig3, tmp_path):
    # a nanny whose worker died while starting (a point crashing it at once) is closed, and Dask
    # restarts no worker: the sweep sees a local cluster with no live worker and starts it again
    import threading
    from dipole_fmu.sweep.cluster import SweepWorkers
    from dipole_fmu.sweep.execute import run_sweep
    axes = [parse_axis("plant.x0=-1:1:6")]
    with SweepWorkers(1) as on:
        client = on.client()
        nanny = next(iter(client.cluster.workers.values()))
        client.sync(nanny.close)
        assert client.scheduler_info()["workers"] == {}
        guard = threading.Timer(120, on.stop.__setitem__, ("signal", "SIGTERM"))  # (the hang guard)
        guard.start()
        try:
            summary = run_sweep(fig3.with_overrides(None, None, 1.0, ()), axes, sweep_points(axes), tmp_path / "s",
                                on=on, progress=False)
        finally:
            guard.cancel()
    assert summary["interrupted_by"] is None and summary["done"] == 6, summary
    assert summary["statuses"] == {"not converged": 6}


@pytest.mark.slow  # (over 5 s)
def test_an_interrupted_sweep_resumes_where_it_stopped(fig3, fmu_dir, tmp_path):
    import pyarrow.parquet as pq
    out = tmp_path / "s"
    args = [sys.executable, "-m", "dipole_fmu.cli", "sweep", "fig3_unicycle", *GRID, "--stop-time", "10", "--backend",
            "native", "--workers", "1", "--out", str(out), "--fmu-dir", str(fmu_dir), "--batch-size", "2"]
    sweep = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    deadline = time.time() + 120
    while time.time() < deadline and not list((out / "points").glob("part-*")):
        time.sleep(0.02)
    sweep.send_signal(signal.SIGINT)
    stdout, stderr = sweep.communicate(timeout=120)
    assert sweep.returncode == 130 and "interrupted by SIGINT" in stderr and "Traceback" not in stderr, stderr
    first = pq.read_table(out / "points.parquet").column("id").to_pylist()
    assert 2 <= len(first) < 84
    r = subprocess.run(args, capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    points = sweep_points([parse_axis(g, {"plant.theta0": "rad"}.get) for g in GRID[1::2]])
    _same_rows(pq.read_table(out / "points.parquet"), one_by_one(fig3, points))
    # the same folder with another grid, or other FMUs, is refused
    r = subprocess.run(args[:6] + ["plant.x0=-2:2:8"] + args[7:], capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 2 and "holds another sweep (its grid changed)" in r.stderr


@pytest.mark.slow  # (over 5 s)
def test_versus_polar_runs_both_laws_over_the_same_points_by_the_same_rule(fmu_dir, tmp_path):
    import csv

    import pyarrow.parquet as pq
    from dipole_fmu.packaging.backends import BuiltinFmus
    from dipole_fmu.sweep.versus import versus_scenarios
    runs = versus_scenarios(find_scenario("fig3_unicycle"), BuiltinFmus(fmu_dir), "native", stop_time=20.0,
                            grid=["plant.x0"])
    (_, exact), (_, polar), (_, paper) = runs.values()
    assert exact.descriptions["controller"].modelName == paper.descriptions["controller"].modelName \
        == "DipoleUnicycleController" and polar.descriptions["controller"].modelName == "PolarUnicycleController"
    assert exact.component("controller").start_values["heading_mode"] == 1 and not exact.stop.accept_opposite_heading
    assert not polar.stop.accept_opposite_heading and paper.stop.accept_opposite_heading
    assert paper.component("controller").start_values["heading_mode"] == 0 and polar.backend == exact.backend
    assert ("controller", "h") not in polar.record and ("controller", "u2") in polar.record
    r = _cli("sweep", "fig3_unicycle", "--grid", "plant.x0=-1:1:3", "--grid", "plant.theta0=-3.14159:3.14159:2",
             "--stop-time", 20, "--versus", "polar", "--backend", "native", "--workers", 1, "--out", tmp_path / "v",
             "--fmu-dir", fmu_dir, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    tables = {f: pq.read_table(tmp_path / "v" / f / "points.parquet") for f in ("dipole_exact", "polar_exact", "dipole_paper")}
    values = [t.column("plant.x0").to_pylist() for t in tables.values()]
    assert all(v == values[0] for v in values) and len(values[0]) == 6  # the same points for every law
    rows = {row["rule"]: row for row in csv.DictReader(open(tmp_path / "v" / "versus.csv"))}
    assert list(rows) == ["dipole, exact heading", "polar (Aicardi et al.), exact heading", "dipole, paper's heading rule"]
    for rule, table in zip(rows, tables.values()):
        converged = [c for c in table.column("converged").to_pylist() if c]
        assert float(rows[rule]["fraction_converged"]) == pytest.approx(len(converged) / 6)
        assert float(rows[rule]["max_abs_u1"]) <= 1.0  # both laws within the same speed bound
    assert (tmp_path / "v" / "versus.png").is_file() and "| polar (Aicardi et al.), exact heading |" in r.stdout
    r = cli_in_process("sweep", "fig3_unicycle", "--grid", "controller.k=1:2:2", "--versus", "polar", "--out",
                       tmp_path / "w", "--fmu-dir", fmu_dir, cwd=tmp_path)
    assert r.returncode == 2 and "the controller's own values are not compared" in r.stderr


@pytest.mark.slow  # (over 5 s)
def test_versus_tells_the_slower_than_the_stop_time_from_those_that_do_not_converge(fmu_dir, tmp_path):
    # a stop time of 4 s: most points need longer; the points not converged run again to 40 s
    import csv

    import pyarrow.parquet as pq
    r = _cli("sweep", "fig3_unicycle", "--grid", "plant.x0=-2:2:3", "--grid", "plant.y0=0:0.5:2", "--stop-time", 4,
             "--versus", "polar", "--backend", "native", "--workers", 1, "--out", tmp_path / "v", "--fmu-dir", fmu_dir,
             cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    rows = {row["rule"]: row for row in csv.DictReader(open(tmp_path / "v" / "versus.csv"))}
    for folder, rule in zip(("dipole_exact", "polar_exact", "dipole_paper"), rows):
        first = pq.read_table(tmp_path / "v" / folder / "points.parquet").to_pydict()
        missed = [i for i, (s, c) in enumerate(zip(first["status"], first["converged"])) if s == "not converged"]
        row = {k: float(v) for k, v in rows[rule].items() if k.startswith("fraction")}
        assert sum(row.values()) == pytest.approx(1.0)  # every point counted once (a stalled one: not converging)
        stalled = first["status"].count("stalled")  # (the dipole laws at (0, 0): u = 0)
        if not missed:
            assert row["fraction_slower_than_stop"] == 0.0 and row["fraction_not_converging"] == stalled / 6
            continue
        again = pq.read_table(tmp_path / "v" / folder / "extended" / "points.parquet").to_pydict()
        assert [again[a] for a in ("plant.x0", "plant.y0")] == [[first[a][i] for i in missed] for a in ("plant.x0", "plant.y0")]
        later = [t for t, c in zip(again["time_to_goal"], again["converged"]) if c]
        assert row["fraction_slower_than_stop"] == pytest.approx(len(later) / 6) and all(4.0 < t <= 40.0 for t in later)
    assert float(rows["dipole, exact heading"]["fraction_slower_than_stop"]) > 0  # the stop time cut some runs short


@pytest.mark.slow  # (over 5 s)
def test_an_fmu_error_and_a_time_limit_are_a_points_status_not_the_sweeps(fmu_dir, tmp_path):
    import pyarrow.parquet as pq
    crash = _crash_scenario(tmp_path)
    discard = tmp_path / "discard.toml"
    discard.write_text(crash.read_text().replace("fail_mode = 5", "fail_mode = 2"))
    r = _cli("sweep", discard, "--grid", "plant.fail_time=0.5:4.5:5", "--backend", "native", "--workers", 1,
             "--out", tmp_path / "d", "--fmu-dir", fmu_dir, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    rows = pq.read_table(tmp_path / "d" / "points.parquet").to_pylist()
    assert [row["status"] for row in rows] == ["failed", "failed", "not converged", "not converged", "not converged"]
    assert "fmi2DoStep returned fmi2Discard" in rows[0]["message"] and "t=0.5" in rows[0]["message"]
    # a time limit far below a point's run (on the +x axis facing away: it never converges): status
    # "timeout", the sweep goes on
    away = ["--set", "plant.y0=0", "--set", "plant.theta0=0"]
    r = _cli("sweep", "fig3_unicycle", "--grid", "plant.x0=1:2:2", *away, "--stop-time", 10000, "--timeout", 0.2,
             "--backend", "python", "--workers", 1, "--out", tmp_path / "t", "--fmu-dir", fmu_dir, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    rows = pq.read_table(tmp_path / "t" / "points.parquet").to_pylist()
    assert {row["status"] for row in rows} == {"timeout"} and "time limit of 0.2 s" in rows[0]["message"]
    # the same folder with other FMUs (the other backend) is refused, naming what changed
    r = _cli("sweep", "fig3_unicycle", "--grid", "plant.x0=1:2:2", *away, "--stop-time", 10000, "--timeout", 0.2,
             "--backend", "native", "--workers", 1, "--out", tmp_path / "t", "--fmu-dir", fmu_dir, cwd=tmp_path)
    assert r.returncode == 2 and "its fmus, backend changed" in r.stderr


def _slow_and_fast(tmp_path, stop_time):
    """The fault-injection plant on the fig3 loop without its goal: a point with fail_time 0.5 fails
    at once, one with fail_time 1e9 runs the whole ``stop_time``."""
    path = tmp_path / "slowfast.toml"
    text = _crash_scenario(tmp_path).read_text().split("[stop]")[0]  # no goal to stop at: the whole run
    path.write_text(text.replace("fail_mode = 5", "fail_mode = 2").replace("stop_time = 2.0", f"stop_time = {stop_time}"))
    return path


@pytest.mark.slow  # (over 5 s)
def test_a_sweep_sent_sigterm_mid_batch_stops_at_once_and_resumes_without_duplicates(fmu_dir, tmp_path):
    import psutil
    import pyarrow.parquet as pq
    out = tmp_path / "s"
    # 3 x 2 points, batches of 1 on 2 workers, run in the points' order: the fast points 0 and 2 are
    # written while the slow points 1 and 3 run (1e8 steps, minutes: they do not end here)
    args = [sys.executable, "-m", "dipole_fmu.cli", "sweep", str(_slow_and_fast(tmp_path, 1e5)), "--grid",
            "plant.x0=-1:1:3", "--grid", "plant.fail_time=0.5:1e9:2", "--backend", "native", "--workers", "2",
            "--batch-size", "1", "--out", str(out), "--fmu-dir", str(fmu_dir)]
    tmp = tmp_path / "tmp"  # (the sweep's TMPDIR: its workers' extractions)
    tmp.mkdir()
    sweep = subprocess.Popen(args + ["--timeout", "inf"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                             cwd=tmp_path, env={**os.environ, "TMPDIR": str(tmp)})
    try:
        deadline = time.time() + 120
        while time.time() < deadline and not list((out / "points").glob("part-*")):
            time.sleep(0.02)
        time.sleep(1.0)  # both workers in a slow point now
        family = psutil.Process(sweep.pid).children(recursive=True)
        assert len(family) >= 2
        sweep.send_signal(signal.SIGTERM)
        stdout, stderr = sweep.communicate(timeout=30)  # (the hang guard; the slow points would take minutes)
    finally:
        sweep.kill()  # (a sweep that did not stop: not left running)
    assert sweep.returncode == 143, (sweep.returncode, stderr)
    assert "interrupted by SIGTERM" in stderr and "Traceback" not in stderr, stderr
    _, alive = psutil.wait_procs(family, timeout=30)  # (waited for, not slept through)
    assert [p.pid for p in alive if p.is_running() and p.status() != psutil.STATUS_ZOMBIE] == []
    # the FMUs the ended workers extracted are removed (they were left in TMPDIR)
    assert [p.name for p in tmp.iterdir() if p.name.startswith("dipole_fmu_")] == []
    rows = [row for p in sorted((out / "points").glob("part-*")) for row in pq.read_table(p).to_pylist()]
    written = sorted(row["id"] for row in rows)
    assert written and set(written) <= {0, 2, 4} and len(written) == len(set(written)), [  # the fast ones it received
        (row["id"], row["status"], row["message"], row["wall_time_s"] if "wall_time_s" in row else None) for row in rows]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted_by"] == "SIGTERM" and summary["done"] == len(written)
    # resumed (the slow points shortened by a time limit: their status says so), it completes
    r = subprocess.run(args + ["--timeout", "1"], capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert r.returncode == 0, r.stderr
    rows = pq.read_table(out / "points.parquet").to_pylist()
    assert [row["id"] for row in rows] == list(range(6))
    assert [row["status"] for row in rows] == ["failed", "timeout"] * 3
    assert f"{len(written)} of 6 points were done already" in r.stdout


@pytest.mark.slow  # (over 5 s)
def test_a_large_sweep_of_short_points_stops_on_sigterm_and_keeps_its_rows(fmu_dir, tmp_path):
    # 100,000 points of 2 steps: sent all at once, their batches took minutes to send (a signal unseen
    # meanwhile), and a part a batch was read again at the end (thousands of files): SIGTERM came
    # 30 s before the sweep stopped
    import pyarrow.parquet as pq
    out = tmp_path / "s"
    sweep = subprocess.Popen([sys.executable, "-m", "dipole_fmu.cli", "sweep", "fig3_unicycle", "--grid",
                              "plant.x0=-1:1:1000", "--grid", "plant.y0=-1:1:100", "--stop-time", "0.002", "--backend",
                              "native", "--workers", "2", "--out", str(out), "--fmu-dir", str(fmu_dir)],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    try:
        deadline = time.time() + 120
        while time.time() < deadline and not list((out / "points").glob("part-*")):
            time.sleep(0.02)
        sweep.send_signal(signal.SIGTERM)
        stdout, stderr = sweep.communicate(timeout=30)  # (the hang guard)
    finally:
        sweep.kill()  # (a sweep that did not stop: not left running)
    assert sweep.returncode == 143 and "interrupted by SIGTERM" in stderr and "Traceback" not in stderr, stderr
    ids = [i for p in (out / "points").glob("part-*") for i in pq.read_table(p).column("id").to_pylist()]
    table = pq.read_table(out / "points.parquet")
    summary = json.loads((out / "summary.json").read_text())
    assert 0 < len(ids) == len(set(ids)) == table.num_rows == summary["done"] < 100_000  # each row kept, once
    assert table.column("id").to_pylist() == sorted(ids) and summary["interrupted_by"] == "SIGTERM"
    assert set(table.column("status").to_pylist()) == {"not converged"} and set(table.column("steps").to_pylist()) == {2}
    assert f"{len(ids)} of 100000 points" in stdout


def test_two_sweeps_into_one_folder_at_once_the_second_is_refused(fmu_dir, tmp_path):
    out = tmp_path / "s"
    args = [sys.executable, "-m", "dipole_fmu.cli", "sweep", str(_slow_and_fast(tmp_path, 30000.0)), "--grid",
            "plant.fail_time=1e9:2e9:2", "--backend", "native", "--workers", "1", "--out", str(out), "--fmu-dir",
            str(fmu_dir)]
    first = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    try:
        deadline = time.time() + 60
        while time.time() < deadline and not (out / "sweep.json").is_file():
            time.sleep(0.05)
        second = subprocess.run(args, capture_output=True, text=True, cwd=tmp_path, timeout=120)
        assert second.returncode == 2 and "another run is writing into this folder" in second.stderr, second.stderr
        assert second.stderr.count("\n") == 1
    finally:
        first.send_signal(signal.SIGTERM)
        first.communicate(timeout=60)


def test_a_sweep_has_a_size_limit_refused_before_anything_is_allocated(fmu_dir, tmp_path):
    from dipole_fmu.sweep.points import MAX_POINTS
    for grid, said in ((["plant.x0=-1:1:200000000"], "more than a sweep's 1,000,000 points"),
                       (["plant.x0=-1:1:100000", "plant.y0=-1:1:100000"], "= 10,000,000,000 points, more than"),
                       (["plant.x0=-1:1:12345678901234567890123"], "more than a sweep's 1,000,000 points")):
        started = time.time()
        r = cli_in_process("sweep", "fig3_unicycle", *[a for g in grid for a in ("--grid", g)], "--out", tmp_path / "o",
                 "--fmu-dir", fmu_dir, cwd=tmp_path)
        assert r.returncode == 2 and said in r.stderr and r.stderr.count("\n") == 1, r.stderr
        assert time.time() - started < 30
    r = cli_in_process("sweep", "fig3_unicycle", "--grid", "plant.x0=-1:1:3", "--samples", 300000000, "--out", tmp_path / "o",
             "--fmu-dir", fmu_dir, cwd=tmp_path)
    assert r.returncode == 2 and "more than a sweep's" in r.stderr
    assert MAX_POINTS == 1_000_000 and "1,000,000" in cli_in_process("sweep", "--help", cwd=tmp_path).stdout


@pytest.mark.parametrize("option,value,said", [
    ("--seed", "-1", "--seed: must be a whole number >= 0"), ("--batch-size", "-1", "must be a whole number >= 1"),
    ("--batch-size", "0", "must be a whole number >= 1"), ("--workers", "-1", "must be a whole number >= 1"),
    ("--workers", "0", "must be a whole number >= 1"), ("--timeout", "nan", "must be a number of seconds > 0"),
    ("--timeout", "-5", "must be a number of seconds > 0"), ("--timeout", "0", "must be a number of seconds > 0"),
    ("--retries", "-1", "must be a whole number >= 0"),
    ("--extend", "5", "--extend: only with --versus"), ("--extend", "0.5", "must be a finite number >= 1"),
    ("--samples", "0", "must be a whole number >= 1")])
def test_sweep_options_that_make_no_sense_are_refused(tmp_path, option, value, said):
    r = cli_in_process("sweep", "fig3_unicycle", "--grid", "plant.x0=-1:1:3", option, value, "--out", tmp_path / "o",
             cwd=tmp_path)
    assert r.returncode == 2 and said in r.stderr and r.stderr.count("\n") == 1, r.stderr
    assert not (tmp_path / "o").exists()


def test_a_longer_run_versus_cannot_make_is_refused_before_any_point(fmu_dir, tmp_path):
    r = cli_in_process("sweep", "fig3_unicycle", "--grid", "plant.x0=-1:1:3", "--versus", "polar", "--extend", "1e300",
                       "--backend", "native", "--out", tmp_path / "o", "--fmu-dir", fmu_dir, cwd=tmp_path)
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert "--extend 1e+300: the longer run to 3e+301 s: " in r.stderr and "steps" in r.stderr, r.stderr
    assert not (tmp_path / "o").exists() and "points on" not in r.stdout  # (no point, no cluster)


@pytest.mark.parametrize("scheduler,said", [
    ("", "--scheduler: empty"), ("DIR", "is a directory"), ("missing.json", "no such scheduler file"),
    ("garbage.json", "not a scheduler file"), ("empty.json", "not a scheduler file"),
    ("five.json", "has no \"address\""), ("inproc://x", "the protocol 'inproc' is not one"),
    ("tcp://[::1", "not an address"), ("nonsense://x", "the protocol 'nonsense' is not one")])
def test_a_bad_scheduler_is_one_line(fmu_dir, tmp_path, scheduler, said):
    (tmp_path / "DIR").mkdir()
    (tmp_path / "garbage.json").write_bytes(b"\x00\xff garbage")
    (tmp_path / "empty.json").write_text("")
    (tmp_path / "five.json").write_text('{"address": 5}')
    r = cli_in_process("sweep", "fig3_unicycle", "--grid", "plant.x0=-1:1:3", "--scheduler", scheduler, "--out", tmp_path / "o",
             "--fmu-dir", fmu_dir, cwd=tmp_path)
    assert r.returncode == 2 and said in r.stderr and r.stderr.count("\n") == 1, r.stderr


@pytest.mark.slow  # (over 5 s)
def test_resuming_over_parts_that_are_not_the_sweeps_is_refused_naming_the_part(fmu_dir, tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq
    out = tmp_path / "s"
    args = ["sweep", "fig3_unicycle", "--grid", "plant.x0=-1:1:3", "--stop-time", 2, "--backend", "native",
            "--workers", 1, "--out", out, "--fmu-dir", fmu_dir]
    r = _cli(*args, cwd=tmp_path, timeout=300)
    assert r.returncode == 0, r.stderr
    part = sorted((out / "points").glob("part-*"))[0]
    good = pq.read_table(part)
    bad = {"truncated": lambda p: p.write_bytes(part.read_bytes()[:50]), "empty": lambda p: p.write_bytes(b""),
           "foreign schema": lambda p: pq.write_table(pa.table({"a": [1]}), p),
           "null id": lambda p: pq.write_table(good.set_column(0, "id", pa.array([None] * len(good), pa.int64())), p),
           "string id": lambda p: pq.write_table(good.set_column(0, "id", pa.array(["x"] * len(good))), p),
           "id outside": lambda p: pq.write_table(good.set_column(0, "id", pa.array([7] * len(good), pa.int64())), p),
           "forged status": lambda p: pq.write_table(good.set_column(good.schema.get_field_index("status"), "status",
                                                                     pa.array(["forged"] * len(good))), p),
           "other column types": lambda p: pq.write_table(good.cast(pa.schema(
               [f.with_type(pa.float32()) if f.name == "distance" else f for f in good.schema])), p),
           "a folder": lambda p: p.mkdir()}
    for case, make in bad.items():
        extra = out / "points" / "part-00000090-00000090.parquet"
        make(extra)
        r = cli_in_process(*args, cwd=tmp_path)
        assert r.returncode == 2 and "part-00000090-00000090.parquet" in r.stderr, (case, r.stderr)
        assert r.stderr.count("\n") == 1 and "internal error" not in r.stderr, (case, r.stderr)
        extra.rmdir() if extra.is_dir() else extra.unlink()
    (out / "sweep.json").write_text("[1, 2]")
    r = cli_in_process(*args, cwd=tmp_path)
    assert r.returncode == 2 and "holds a JSON list, not an object" in r.stderr


def test_a_resume_with_another_time_limit_computes_the_timed_out_points_again(fmu_dir, tmp_path):
    import pyarrow.parquet as pq
    out = tmp_path / "s"
    base = ["sweep", str(_slow_and_fast(tmp_path, 20.0)), "--grid", "plant.fail_time=0.5:1e9:2", "--backend", "native",
            "--workers", 1, "--out", out, "--fmu-dir", fmu_dir]
    r = _cli(*base, "--timeout", 1e-300, cwd=tmp_path, timeout=300)  # (any time > 0: the point's limit at once)
    assert r.returncode == 0, r.stderr
    assert [row["status"] for row in pq.read_table(out / "points.parquet").to_pylist()][1] == "timeout"
    r = _cli(*base, "--timeout", "inf", cwd=tmp_path, timeout=300)
    assert r.returncode == 0 and "Traceback" not in r.stderr and "Exception" not in r.stderr, r.stderr
    rows = pq.read_table(out / "points.parquet").to_pylist()
    assert [row["status"] for row in rows] == ["failed", "completed"] and rows[1]["steps"] == 20000  # (no goal)


def test_the_worker_cache_takes_an_fmu_only_by_its_digest(fig3, fmu_dir):
    import hashlib
    from dipole_fmu.packaging.backends import fmu_path
    from dipole_fmu.sweep import run
    spec = SweepSpec.of(fig3)
    digest = spec.digests["plant"]
    planted = run.fmu_cache() / f"{digest}.fmu"
    planted.parent.mkdir(parents=True, exist_ok=True)
    planted.write_bytes(fmu_path(fmu_dir, "BrockettPlant", "native").read_bytes())  # another FMU at that path
    run._WRITTEN.clear()
    scenario = local_scenario(spec)
    assert hashlib.sha256(planted.read_bytes()).hexdigest() == digest
    assert scenario.component("plant").fmu == planted


def test_a_worker_serves_each_sweep_its_own_scenario_over_the_same_fmus(fig3):
    # two sweeps of one worker (a scheduler's, or sweep --versus's rules): the same FMU files,
    # other values and stop times; each batch runs its own sweep's scenario
    from dipole_fmu.sweep.run import run_batch
    paper = SweepSpec.of(fig3.with_overrides(sets=["controller.heading_mode=0"], stop_time=3.0))
    exact = SweepSpec.of(fig3.with_overrides(sets=["controller.heading_mode=1"], stop_time=5.0))
    assert paper.digests == exact.digests
    assert local_scenario(paper).stop_time == 3.0 and local_scenario(exact).stop_time == 5.0
    assert local_scenario(exact).component("controller").start_values["heading_mode"] == 1
    point = [(0, {"plant.x0": -2.0, "plant.y0": 0.5, "plant.theta0": 0.0})]
    (_, first), (_, second) = run_batch(paper, point)[0], run_batch(exact, point)[0]
    assert first["steps"] == 3000 and second["steps"] == 5000


def test_points_at_the_goal_position_are_stalled_not_timed_out(fmu_dir, tmp_path):
    import pyarrow.parquet as pq
    r = _cli("sweep", "fig3_unicycle", "--grid", "plant.x0=0:0.5:2", "--grid", "plant.y0=0:0.5:2", "--grid",
             "plant.theta0=1.5707963267948966:1.5707963267948966:1", "--stop-time", "60", "--timeout", "60",
             "--workers", 1, "--out", tmp_path / "s", "--fmu-dir", fmu_dir, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    rows = {(row["plant.x0"], row["plant.y0"]): row for row in pq.read_table(tmp_path / "s" / "points.parquet").to_pylist()}
    assert rows[(0.0, 0.0)]["status"] == "stalled" and rows[(0.0, 0.0)]["steps"] == 100
    assert rows[(0.0, 0.0)]["converged"] is False
    assert all(row["status"] == "goal reached" for key, row in rows.items() if key != (0.0, 0.0))
