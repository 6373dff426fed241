"""Memory: growth per run over many runs in one process (a sweep), and peak RSS against run length.

    python benchmarks/bench_memory.py [--runs 10000] [--steps 1000000] [--sweep-points 10000]

1. ``--runs`` short fig3 runs (10 steps each) through :func:`dipole_fmu.runner.run_scenario`:
   RSS after a tenth of them and at the end, and the growth per run between the two.
2. Peak RSS of one fig3 run of ``--steps`` steps and of one of a tenth of that (each in its own
   process): with results streamed to disk the two must be close.
3. A sweep worker: ``--sweep-points`` fig3 points through the worker's batch function in one
   process: RSS after a tenth of them and at the end, and the growth per point.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def rss_kb(field="VmRSS"):
    """Resident set size of this process (kB): current (``VmRSS``) or peak (``VmHWM``)."""
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith(field))


def peak_rss_mb():
    """Peak RSS of this process's own image (MB). Not ``ru_maxrss``: Linux carries the parent's
    peak at the fork over exec into it, so a child of a large parent reported the parent's."""
    return rss_kb("VmHWM") / 1024


def _scenario(fmu_dir, stop_time, step=1e-3):
    from dipole_fmu.scenario import find_scenario, load_scenario
    sc = load_scenario(find_scenario("fig3_unicycle"), fmu_dir)
    # no stop condition: the run goes to the stop time
    return dataclasses.replace(sc, stop_time=stop_time, step=step, stop=None)


def growth_per_run(runs, fmu_dir, out):
    """(bytes per run, seconds per run, RSS kB at the first mark, at the end)."""
    from dipole_fmu.runner import run_scenario
    sc = _scenario(fmu_dir, 0.01)
    first = max(runs // 10, 1)
    for i in range(runs):
        run_scenario(sc, out)
        if i == first - 1:
            r0, t_first = rss_kb(), time.perf_counter()
    r1 = rss_kb()
    return (r1 - r0) * 1024 / max(runs - first, 1), (time.perf_counter() - t_first) / max(runs - first, 1), r0, r1


def peak_of_run(steps, fmu_dir, out):
    """Peak RSS (MB) of one run of ``steps`` steps, measured in this (child) process."""
    from dipole_fmu.runner import run_scenario
    run_scenario(_scenario(fmu_dir, steps * 1e-3), out)
    return peak_rss_mb()


def growth_per_sweep_point(points, fmu_dir, backend="native"):
    """A sweep worker's memory: ``points`` fig3 points (varied initial poses, 60 s at most, stop at
    the goal) through :func:`dipole_fmu.sweep.run.run_batch` in this process, as a Dask worker runs
    them; (bytes per point, seconds per point, RSS kB after a tenth, at the end)."""
    from dipole_fmu.packaging.backends import BuiltinFmus
    from dipole_fmu.scenario import find_scenario, load_scenario
    from dipole_fmu.sweep.points import Axis, sweep_points
    from dipole_fmu.sweep.run import SweepSpec, run_batch
    sc = load_scenario(find_scenario("fig3_unicycle"), BuiltinFmus(fmu_dir), backend=backend).with_overrides(
        stop_time=60.0)
    spec = SweepSpec.of(sc)
    grid = sweep_points([Axis("plant.x0", -2.0, 2.0, 41), Axis("plant.y0", -2.0, 2.0, 41),
                         Axis("plant.theta0", -3.14159, 3.14159, 16, periodic=True)])
    chosen = [(i, grid[i * 7919 % len(grid)]) for i in range(points)]  # spread over the grid
    first = max(points // 10, 1)
    run_batch(spec, chosen[:first])
    r0, t0 = rss_kb(), time.perf_counter()
    for start in range(first, points, 64):
        run_batch(spec, chosen[start:start + 64])
    r1 = rss_kb()
    rest = max(points - first, 1)
    return (r1 - r0) * 1024 / rest, (time.perf_counter() - t0) / rest, r0, r1


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=10000)
    ap.add_argument("--steps", type=int, default=1_000_000)
    ap.add_argument("--fmu-dir", type=Path, default=ROOT / "out" / "fmus")
    ap.add_argument("--sweep-points", type=int, default=10000, help="points of the sweep worker measurement")
    ap.add_argument("--child-steps", type=int, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    if args.sweep_points:
        per_point, seconds, r0, r1 = growth_per_sweep_point(args.sweep_points, args.fmu_dir)
        print(f"a sweep worker, {args.sweep_points} fig3 points (native): RSS {r0 / 1024:.1f} MB after "
              f"{args.sweep_points // 10}, {r1 / 1024:.1f} MB at the end: {per_point:.0f} B a point "
              f"({seconds * 1e3:.2f} ms a point)")
    with tempfile.TemporaryDirectory() as out:
        if args.child_steps:
            print(json.dumps({"peak_rss_mb": peak_of_run(args.child_steps, args.fmu_dir, out)}))
            sys.stdout.flush()
            os._exit(0)
        per_run, seconds, r0, r1 = growth_per_run(args.runs, args.fmu_dir, out)
        print(f"{args.runs} runs of 10 steps in one process: RSS {r0 / 1024:.1f} MB after {args.runs // 10}, "
              f"{r1 / 1024:.1f} MB at the end: {per_run:.0f} B a run ({seconds * 1e3:.2f} ms a run)")
    for steps in (args.steps // 10, args.steps):
        r = subprocess.run([sys.executable, __file__, "--child-steps", str(steps), "--fmu-dir", str(args.fmu_dir)],
                           capture_output=True, text=True, check=True)
        peak = json.loads(r.stdout.strip().splitlines()[-1])["peak_rss_mb"]
        print(f"one run of {steps:,} steps: peak RSS {peak:.0f} MB")
    sys.stdout.flush()
    os._exit(0)


if __name__ == "__main__":
    main()
