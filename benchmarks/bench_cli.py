"""Benchmark: what a user runs, whole: ``dipole-fmu run`` from the command line, against ``fmpy
simulate`` of one of the same FMUs over the same steps and output interval, in the same run
(medians of --repeat runs; these machines are noisy: compare the ratios).

    python benchmarks/bench_cli.py [--repeat 5] [--out out/benchmark_cli.json]

Rows:

* ``run fig3 --no-figures`` and ``run fig3`` (figures on; the flow-line image cached by a first
  run) wall time over ``fmpy simulate UnicyclePlant.fmu`` (6,775 steps of 1 ms, every step output);
* the CSV run's ``loop_steps_per_s`` over the Parquet run's (the loop includes writing the rows);
* the loop's time per step from a start inside the position tolerance with the wrong heading,
  (5e-4, 0, pi/2), over the fig3 run's; the wall time and status from (0, 0, pi/2) (stalled);
* peak RSS of ``run`` (figures on, native FMUs, CSV and Parquet) at 1e4 and 1e6 steps (fig3 without
  its goal), and the growth between them; what the figures add to the run's wall time at both;
* ``build`` with nothing to do (wall time, and whether it rewrote a file).

Each command runs in its own process; peak RSS is that process's (``wait4``), the benchmark
itself imports nothing heavy.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CLI = [sys.executable, "-m", "dipole_fmu.cli"]


def timed(command, cwd):
    """(wall seconds, peak RSS MB, exit status) of one command in its own process."""
    started = time.perf_counter()
    proc = subprocess.Popen(command, cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    return time.perf_counter() - started, usage.ru_maxrss / 1024, proc.returncode


def median_wall(command, cwd, repeat, allowed=(0,)):
    """The median wall time of ``repeat`` runs of a command that must end with an ``allowed`` status."""
    walls = []
    for _ in range(repeat):
        wall, _, status = timed(command, cwd)
        if status not in allowed:
            raise SystemExit(f"{' '.join(command)}: exit status {status}")
        walls.append(wall)
    return statistics.median(walls)


def summary(out):
    return json.loads((Path(out) / "summary.json").read_text())


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--out", type=Path, default=ROOT / "out" / "benchmark_cli.json")
    args = parser.parse_args(argv)
    work = Path(tempfile.mkdtemp(prefix="bench_cli_"))
    fmu_dir = work / "fmus"
    report = {}
    try:
        subprocess.run(CLI + ["build", "--out", str(fmu_dir), "--platforms", "linux64"], check=True, cwd=work,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        run = CLI + ["run", "fig3_unicycle", "--fmu-dir", str(fmu_dir)]
        subprocess.run(run + ["--out", str(work / "warm")], check=True, cwd=work, stdout=subprocess.DEVNULL)  # (caches)
        steps = summary(work / "warm")["steps"]
        fmpy = [sys.executable, "-m", "fmpy.cli", "simulate", str(fmu_dir / "native" / "UnicyclePlant.fmu"),
                "--stop-time", repr(steps * 1e-3), "--step-size", "0.001", "--output-interval", "0.001",
                "--output-file", str(work / "fmpy.csv")]
        peer = median_wall(fmpy, work, args.repeat)
        no_figures = median_wall(run + ["--no-figures", "--out", str(work / "a")], work, args.repeat)
        figures = median_wall(run + ["--out", str(work / "b")], work, args.repeat)
        report["wall"] = {"fmpy_simulate_s": peer, "run_no_figures_s": no_figures, "run_figures_s": figures,
                          "no_figures_vs_fmpy": no_figures / peer, "figures_vs_fmpy": figures / peer, "steps": steps}
        rates = {}
        for fmt in ("csv", "parquet"):
            values = []
            for i in range(args.repeat):
                out = work / f"{fmt}{i}"
                timed(run + ["--no-figures", "--format", fmt, "--out", str(out)], work)
                values.append(summary(out)["loop_steps_per_s"])
            rates[fmt] = statistics.median(values)
        report["csv"] = {"csv_loop_steps_per_s": rates["csv"], "parquet_loop_steps_per_s": rates["parquet"],
                         "csv_vs_parquet": rates["csv"] / rates["parquet"]}
        per_step = {}
        for label, start in (("fig3", []), ("near_wrong_heading", ["plant.x0=5e-4", "plant.y0=0",
                                                                   "plant.theta0=1.5707963267948966"])):
            values = []
            for i in range(args.repeat):
                out = work / f"{label}{i}"
                timed(run + ["--no-figures", "--out", str(out)] + [a for s in start for a in ("--set", s)], work)
                s = summary(out)
                values.append(s["loop_seconds"] / max(s["steps"], 1))
            per_step[label] = statistics.median(values)
        wall, _, status = timed(run + ["--no-figures", "--out", str(work / "stall"), "--set", "plant.x0=0", "--set",
                                       "plant.y0=0", "--set", "plant.theta0=1.5707963267948966"], work)
        report["near_goal"] = {"fig3_s_per_step": per_step["fig3"], "near_s_per_step": per_step["near_wrong_heading"],
                               "near_vs_fig3": per_step["near_wrong_heading"] / per_step["fig3"],
                               "stalled_wall_s": wall, "stalled_exit": status,
                               "stalled_status": summary(work / "stall")["status"]}
        text = (ROOT / "scenarios" / "fig3_unicycle.toml").read_text().split("[stop]")[0]
        rss, figure_cost = {}, {}
        for n in (10_000, 1_000_000):
            path = work / f"long{n}.toml"
            path.write_text(text.replace("stop_time = 30.0", f"stop_time = {n * 1e-3!r}"))
            for fmt in ("csv", "parquet"):
                _, peak, status = timed(CLI + ["run", str(path), "--fmu-dir", str(fmu_dir), "--format", fmt, "--out",
                                               str(work / f"rss{n}{fmt}")], work)
                rss[f"{fmt}_{n}"] = peak
            long_run = CLI + ["run", str(path), "--fmu-dir", str(fmu_dir), "--format", "parquet", "--out", str(work / "f")]
            figure_cost[f"figures_s_{n}"] = (median_wall(long_run, work, 3)
                                             - median_wall(long_run + ["--no-figures"], work, 3))
        report["figures_by_length"] = dict(figure_cost, ratio=figure_cost["figures_s_1000000"]
                                           / figure_cost["figures_s_10000"])
        report["rss_mb"] = dict(rss, csv_growth=rss["csv_1000000"] - rss["csv_10000"],
                                parquet_growth=rss["parquet_1000000"] - rss["parquet_10000"])
        before = {p: p.stat().st_mtime_ns for p in fmu_dir.rglob("*.fmu")}
        wall, _, status = timed(CLI + ["build", "--out", str(fmu_dir), "--platforms", "linux64"], work)
        report["build_up_to_date"] = {"wall_s": wall, "exit": status,
                                      "rewrote": sum(p.stat().st_mtime_ns != m for p, m in before.items())}
    finally:
        shutil.rmtree(work, ignore_errors=True)
    for group, values in report.items():
        print(group)
        for key, value in values.items():
            print(f"  {key:28s} {value:.4g}" if isinstance(value, float) else f"  {key:28s} {value}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2) + "\n")
    print(f"written {args.out}")


if __name__ == "__main__":
    main()
