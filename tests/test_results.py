"""Result files (dipole_fmu.sim.results): CSV and Parquet written in blocks, read back by one call,
what a killed run leaves, and the run's statistics against the recorded trajectory."""
import json
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from conftest import cli_in_process

import dipole_fmu
from dipole_fmu.scenario import SCENARIO_DIR
from dipole_fmu.sim.reading import read_results
from dipole_fmu.sim.results import ResultWriter


def _cli(*args, cwd):
    return cli_in_process(*args, cwd=cwd)


def _long_fig3(tmp_path, stop_time):
    """fig3 without its goal stop, up to ``stop_time``."""
    text = (SCENARIO_DIR / "fig3_unicycle.toml").read_text().split("[stop]")[0].replace(
        "stop_time = 30.0", f"stop_time = {stop_time}")
    path = tmp_path / f"long{stop_time:g}.toml"
    path.write_text(text)
    return path


@pytest.mark.slow  # (about 4 s each)
@pytest.mark.parametrize("backend", ["native", "python"])
def test_csv_and_parquet_hold_the_same_run(fmu_dir, tmp_path, backend):
    runs = {}
    for fmt in ("csv", "parquet"):
        r = _cli("run", "fig3_unicycle", "--backend", backend, "--format", fmt, "--out", tmp_path / fmt,
                 "--fmu-dir", fmu_dir, "--stop-time", 3.0, cwd=tmp_path)
        assert r.returncode == 3, r.stderr
        runs[fmt] = read_results(tmp_path / fmt / f"results.{fmt}"), json.loads((tmp_path / fmt / "summary.json").read_text())
    (csv, s_csv), (parquet, s_parquet) = runs["csv"], runs["parquet"]
    assert not (tmp_path / "parquet" / "results.csv").exists()
    assert np.array_equal(csv.time, parquet.time) and list(csv.columns) == list(parquet.columns)
    for name in csv.columns:  # the same doubles; the branch an integer column in Parquet
        assert np.array_equal(csv.columns[name], parquet.columns[name]), name
    assert parquet.columns["controller.branch"].dtype.kind == "i" and parquet.columns["plant.x"].dtype == np.float64
    import pyarrow.parquet as pq  # the folder is one dataset to other readers too
    assert np.array_equal(pq.read_table(tmp_path / "parquet" / "results.parquet").column("plant.x").to_numpy(),
                          csv.columns["plant.x"])
    keys = ("final", "input_extremes", "control_effort", "path_length", "branch_switches", "steps", "end_time")
    assert {k: s_csv[k] for k in keys} == {k: s_parquet[k] for k in keys}


@pytest.mark.slow  # (over 5 s)
def test_a_run_into_a_folder_replaces_the_other_formats_result(fmu_dir, tmp_path):
    out = tmp_path / "o"
    for fmt in ("parquet", "csv", "parquet"):
        assert _cli("run", "fig3_unicycle", "--backend", "native", "--format", fmt, "--out", out, "--fmu-dir", fmu_dir,
                    "--stop-time", 0.5, cwd=tmp_path).returncode == 3
    assert (out / "results.parquet").is_dir() and not (out / "results.csv").exists()
    assert [p.name for p in (out / "results.parquet").iterdir()] == ["part-000000.parquet"]


def test_row_by_row_and_blocks_write_the_same_parquet(tmp_path):
    rng = np.random.default_rng(7)
    n = 700
    values = rng.normal(size=(n, 3))
    values[:, 1] = rng.integers(0, 3, size=n)
    times = np.arange(n) * 0.01
    one = ResultWriter(tmp_path / "one.parquet", ["a.u1", "a.branch", "b.x"], flush_every=100, every=3)
    many = ResultWriter(tmp_path / "many.parquet", ["a.u1", "a.branch", "b.x"], flush_every=100, every=3)
    for t, row in zip(times.tolist(), values.tolist()):
        one.row(t, [row[0], int(row[1]), row[2]])
    for start in range(0, n, 64):
        many.block(times[start:start + 64], values[start:start + 64], [1])
    one.close(), many.close()
    a, b = read_results(tmp_path / "one.parquet"), read_results(tmp_path / "many.parquet")
    assert len(list((tmp_path / "one.parquet").iterdir())) == 3  # 234 rows in blocks of at least 100
    assert np.array_equal(a.time, b.time) and a.time[-1] == times[-1] and len(a.time) == 234
    assert all(np.array_equal(a.columns[c], b.columns[c]) for c in a.columns)
    assert a.columns["a.branch"].dtype.kind == "i" and np.array_equal(a.columns["b.x"], values[::3, 2])


@pytest.mark.parametrize("fmt", ["csv", "parquet"])
def test_read_results_is_bounded_and_keeps_the_last_row(tmp_path, fmt):
    w = ResultWriter(tmp_path / f"r.{fmt}", ["a.x", 'a, "odd"\nname'], flush_every=97)
    for k in range(1001):
        w.row(k * 0.5, [float(k), -float(k)])
    w.close()
    t, data, every = read_results(tmp_path / f"r.{fmt}", max_rows=100)
    assert every == 11 and len(t) == 92 and t[-1] == 500.0 and t[1] == 5.5
    assert list(data) == ["a.x", 'a, "odd"\nname'] and np.array_equal(data["a.x"], 2 * t)
    whole = dipole_fmu.read_results(tmp_path / f"r.{fmt}")
    assert whole.every == 1 and np.array_equal(whole.time, 0.5 * np.arange(1001))


def test_a_partial_last_csv_line_is_left_out(tmp_path):
    w = ResultWriter(tmp_path / "r.csv", ["a.x"])
    for k in range(10):
        w.row(0.1 * k, [float(k)])
    w.close()
    with open(tmp_path / "r.csv", "a") as f:
        f.write("1.0,9")  # what a kill in the middle of a write can leave
    (tmp_path / "summary.json").write_text('{"status": "running", "pid": 1}')  # as a killed run leaves it
    t, data, _ = read_results(tmp_path / "r.csv")
    assert len(t) == 10 and data["a.x"][-1] == 9.0


def test_a_csv_without_its_final_newline_keeps_its_last_row(tmp_path):
    (tmp_path / "ref.csv").write_text("time,x\n" + "\n".join(f"{k / 10!r},{k}" for k in range(1001)))
    t, data, _ = read_results(tmp_path / "ref.csv")
    assert len(t) == 1001 and data["x"][-1] == 1000.0
    (tmp_path / "cut.csv").write_text("time,x\n0.0,1\n0.1,")
    with pytest.raises(ValueError, match="its last line .* is incomplete"):
        read_results(tmp_path / "cut.csv")


def test_read_results_refuses_a_file_whose_first_column_is_not_time_or_that_names_a_column_twice(tmp_path):
    # (the first column was taken for the time whatever its name: a "time" column later hid it)
    (tmp_path / "swapped.csv").write_text("plant.x,time,plant.y\n7,0,1\n9,1,2\n")
    with pytest.raises(ValueError, match="its first column is 'plant.x', not time .*time is column 2"):
        read_results(tmp_path / "swapped.csv")
    (tmp_path / "twice.csv").write_text("time,plant.x,plant.x\n0,1,2\n")
    with pytest.raises(ValueError, match="column 'plant.x' is named twice"):
        read_results(tmp_path / "twice.csv")
    import pyarrow as pa
    import pyarrow.parquet as pq
    pq.write_table(pa.table({"t": [0.0, 1.0], "x": [1.0, 2.0]}), tmp_path / "t.parquet")
    with pytest.raises(ValueError, match="its first column is 't', not time"):
        read_results(tmp_path / "t.parquet")


@pytest.mark.parametrize("fmt", ["csv", "parquet"])
def test_read_results_returns_at_most_max_rows_and_refuses_no_rows(tmp_path, fmt):
    w = ResultWriter(tmp_path / f"r.{fmt}", ["a.n"], flush_every=50)
    for k in range(1001):
        w.row(k * 1.0, [k])
    w.close()
    for n in (1, 2, 3, 10, 100, 999, 1000, 1001, 5000):
        t, data, every = read_results(tmp_path / f"r.{fmt}", max_rows=n)
        assert len(t) <= n and (n < 1001 or len(t) == 1001) and t[-1] == 1000.0 and (n == 1 or t[0] == 0.0), n
        assert len(t) > min(n, 1001) // 2 or n == 1, n  # every n-th row: about as many as asked
    for bad in (0, -1, 2.5):
        with pytest.raises(ValueError, match="max_rows"):
            read_results(tmp_path / f"r.{fmt}", max_rows=bad)


def test_the_csv_reads_back_bit_for_bit_and_equals_the_parquet(tmp_path):
    # the CSV's values are Arrow's shortest round-trip text: every double must read back to its own
    # bits (NaN as a NaN), by read_results and by Python's float, and equal the Parquet result
    rng = np.random.default_rng(11)
    special = [0.0, -0.0, np.nan, np.inf, -np.inf, 5e-324, -5e-324, 2.2250738585072009e-308, 2.2250738585072014e-308,
               1e308, 1.7976931348623157e308, -1.7976931348623157e308, 0.1, 1 / 3, 100.0, 1e16, 1e-5, 1e22, 2.0 ** 53 + 2,
               123456789012345678.0, 9007199254740993.0, 1e-7, 0.30000000000000004]
    random_bits = rng.integers(0, 2 ** 64, size=40_000 * 4, dtype=np.uint64).view(np.float64)
    values = np.concatenate([np.array(special), random_bits, rng.standard_normal(4_000) * 10.0 ** rng.integers(-300, 300, 4_000)])
    values = values[: len(values) // 4 * 4].reshape(-1, 4)
    times = np.arange(len(values), dtype=float) * 0.001
    columns = ["a.x", "a.y", "b.u", "b.v"]
    for fmt in ("csv", "parquet"):
        w = ResultWriter(tmp_path / f"r.{fmt}", columns, format=fmt, flush_every=7_000)
        for start in range(0, len(values), 3_333):  # blocks, as the compiled loop hands them over
            w.block(times[start:start + 3_333], values[start:start + 3_333])
        w.close()
    csv_read, parquet_read = read_results(tmp_path / "r.csv"), read_results(tmp_path / "r.parquet")

    def same_bits(a, b):  # every value's own bits; a NaN reads back as a NaN
        a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        nan = np.isnan(a)
        return np.array_equal(nan, np.isnan(b)) and np.array_equal(a.view(np.uint64)[~nan], b.view(np.uint64)[~nan])
    for read in (csv_read, parquet_read):
        assert same_bits(read.time, times) and list(read.columns) == columns
        assert all(same_bits(read.columns[c], values[:, i]) for i, c in enumerate(columns))
    text = (tmp_path / "r.csv").read_text().splitlines()
    assert text[0] == "time,a.x,a.y,b.u,b.v" and len(text) == len(values) + 1
    by_python = np.array([[float(v) for v in line.split(",")] for line in text[1:]])
    assert same_bits(by_python[:, 1:], values) and same_bits(by_python[:, 0], times)
    assert text[1] == "0,0,-0,nan,inf" and text[2].startswith("0.001,-inf,5e-324,-5e-324,")  # the shortest forms


def test_parquet_keeps_every_integer_exact_uint64_included(tmp_path):
    big = [18446744073709547520, 2 ** 64 - 1, 2 ** 53 + 1, 0]
    w = ResultWriter(tmp_path / "r.parquet", ["a.u", "a.i"], format="parquet", unsigned=["a.u"])
    for k, value in enumerate(big):
        w.row(float(k), [value, -(2 ** 63) + k])
    w.close()
    import pyarrow.parquet as pq
    table = pq.read_table(tmp_path / "r.parquet")
    assert table.column("a.u").to_pylist() == big and table.column("a.i").to_pylist()[0] == -(2 ** 63)
    c = ResultWriter(tmp_path / "r.csv", ["a.u"])
    c.row(0.0, [big[0]])
    c.close()
    assert (tmp_path / "r.csv").read_text().splitlines()[1] == f"0,{big[0]}"


@pytest.mark.slow  # (over 5 s)
@pytest.mark.parametrize("fmt", ["csv", "parquet"])
def test_a_killed_run_leaves_every_block_written_readable(fmu_dir, tmp_path, fmt):
    # SIGKILL: no handler runs; what is on disk is what the blocks wrote. It must read back as a
    # prefix of the same run completed (the same times and values, bit for bit)
    long, short = _long_fig3(tmp_path, 50000.0), _long_fig3(tmp_path, 140.0)
    out = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-m", "dipole_fmu.cli", "run", str(long), "--out", str(out), "--format",
                             fmt, "--backend", "native", "--fmu-dir", str(fmu_dir)], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    result = out / f"results.{fmt}"
    deadline = time.time() + 120
    while time.time() < deadline:
        if fmt == "parquet" and result.is_dir() and len(list(result.glob("part-*.parquet"))) >= 2:
            break
        if fmt == "csv" and result.is_file() and result.stat().st_size > 12_000_000:
            break
        assert proc.poll() is None, proc.stderr.read()
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=60)
    killed = read_results(result)
    n = len(killed.time)
    assert n > 50_000
    if fmt == "parquet":  # whole parts only (each at least its size, and less than one more chunk)
        import pyarrow.parquet as pq
        from dipole_fmu.sim.master import FixedStepMaster
        from dipole_fmu.sim.results import _ParquetParts
        part = _ParquetParts.BLOCK_VALUES // (len(killed.columns) + 1)
        sizes = [pq.ParquetFile(p).metadata.num_rows for p in sorted(result.glob("part-*.parquet"))]
        assert sum(sizes) == n and all(part <= s <= part + FixedStepMaster.MAX_CHUNK for s in sizes), sizes
    assert killed.time[-1] < 50000.0
    assert _cli("run", short, "--out", tmp_path / "whole", "--format", fmt, "--backend", "native", "--fmu-dir",
                fmu_dir, cwd=tmp_path).returncode == 0
    whole = read_results(tmp_path / "whole" / f"results.{fmt}")
    m = min(n, len(whole.time))
    assert m > 50_000 and np.array_equal(killed.time[:m], whole.time[:m])
    for name in whole.columns:
        assert np.array_equal(killed.columns[name][:m], whole.columns[name][:m]), name


@pytest.mark.slow  # (over 5 s)
def test_the_summary_statistics_agree_with_the_recorded_trajectory(fmu_dir, tmp_path):
    # path length and control effort, computed as the run goes (in blocks, compiled loop), against
    # the same sums from the file (every step recorded)
    for backend, master in (("native", "gauss-seidel"), ("native", "jacobi"), ("python", "gauss-seidel")):
        out = tmp_path / f"{backend}-{master}"
        r = _cli("run", "two_robots", "--backend", backend, "--master", master, "--out", out, "--fmu-dir", fmu_dir,
                 "--stop-time", 4.0, cwd=tmp_path)
        assert r.returncode == 0, r.stderr
        summary = json.loads((out / "summary.json").read_text())
        t, data, _ = read_results(out / "results.csv")
        dt = np.diff(t)
        for plant in ("robot_a", "robot_b"):
            expected = np.sum(np.hypot(np.diff(data[f"{plant}.x"]), np.diff(data[f"{plant}.y"])))
            assert summary["path_length"][plant] == pytest.approx(expected, rel=1e-12)
            assert expected > 0.5
        for column, value in summary["control_effort"].items():
            assert value == pytest.approx(np.sum(data[column][:-1] ** 2 * dt), rel=1e-12, abs=1e-15), column
        assert summary["input_extremes"]["controller_a.u2"]["max"] == np.max(data["controller_a.u2"])
