"""Benchmark: a fig3 sweep against its peers, the same points on the same number of workers, in
one run.

    python benchmarks/bench_sweep.py [--workers 2] [--every 10] [--out out/bench_sweep.json]
                                     [--grid COMPONENT.NAME=START:STOP:COUNT ...] [--stop-time 60]

The points: fig3_unicycle over x0 = -2..2 (15 values), y0 = -2..2 (15), theta0 a full turn (4
values), stop time 60 s, h = 1e-3: 900 points (the sweep of issue 29's measurements); ``--grid``
(x0, y0 and theta0 only: the plain C program takes a start pose) for others, such as the docs'
26,896-point sweep (``--grid plant.x0=-2:2:41 --grid plant.y0=-2:2:41 --grid
plant.theta0=-3.14159:3.14159:16 --every 100``).

Peers, each a whole run as its user starts it (start-up and writing included), on ``--workers``
processes:

* ``ours``: ``dipole-fmu sweep`` on the native FMUs (a subprocess: the command a user types, its
  figures and tables included); its points/s is the points over the command's wall time.
* ``plain-c``: ``benchmarks/plain_sweep.c``, compiled from the native controller FMU's own sources,
  the same work without FMI (the law's formulas, hysteresis and sign rule, the plant's step, the
  goal and stall tests, the row's statistics), one process a worker over an equal share of the
  points: the floor. Its rows must equal ours **bit for bit** (status, steps, time to goal,
  heading error, path length, max |u1|, max |u2|, effort of u2, branch switches; the distance to
  one unit in the last place: C's ``hypot`` is not Python's ``math.hypot``).
* ``fmpy-pattern``: fmpy's parameter-variation example (``fmpy/examples/parameter_variation.py``):
  a ``dask.bag`` of the points in partitions on the multiprocessing scheduler, one ``FMU2Slave``
  pair a partition, ``reset()`` between points, the Gauss-Seidel loop in Python with the same goal
  and stall tests, on every ``--every``-th point (a uniform subset: it runs ~20 us a step); its
  time to goal must equal ours bit for bit too.

Reported: points/s and steps/s of each, and ours against each (what issue 29 asks: ours >= 0.25
of plain-c, >= 20x fmpy-pattern, in points/s).
"""
from __future__ import annotations

import argparse
import json
import math
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
GRID = ["plant.x0=-2:2:15", "plant.y0=-2:2:15", "plant.theta0=-3.14159:3.14159:4"]
STOP_TIME = 60.0
H = 1e-3
#: the row's columns the peers compute (the plain C program prints them in this order after the status)
COLUMNS = ("steps", "time_to_goal", "distance", "heading_error", "path_length", "max_abs_u1", "max_abs_u2",
           "effort_u2", "branch_switches")
#: what issue 29 asks of one run: (peer, ours at least this times its points/s)
CRITERIA = {"plain-c": 0.25, "fmpy-pattern": 20.0}


def _scenario(fmu_dir):
    from dipole_fmu.scenario import find_scenario, load_scenario
    return load_scenario(find_scenario("fig3_unicycle"), fmu_dir, backend="native").with_overrides(
        stop_time=STOP_TIME).resolved()


def sweep_grid(scenario):
    """The points, in the sweep's order (id = index), each with its whole start pose."""
    from dipole_fmu.sweep.execute import scenario_axes
    from dipole_fmu.sweep.points import sweep_points
    plant = scenario.component("plant").start_values
    pose = {f"plant.{n}": plant[n] for n in ("x0", "y0", "theta0")}
    return [{**pose, **p} for p in sweep_points(scenario_axes(scenario, GRID))]


def ours(fmu_dir, work, workers):
    """``dipole-fmu sweep`` as a user runs it: (wall seconds of the command, rows by id, its summary)."""
    import pyarrow.parquet as pq
    out = Path(work) / "ours"
    cmd = [sys.executable, "-m", "dipole_fmu.cli", "sweep", "fig3_unicycle", *[a for g in GRID for a in ("--grid", g)],
           "--stop-time", repr(STOP_TIME), "--backend", "native", "--workers", str(workers), "--out", str(out),
           "--fmu-dir", str(fmu_dir)]
    started = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=work)
    wall = time.perf_counter() - started
    if r.returncode != 0:
        raise RuntimeError(f"dipole-fmu sweep failed: {r.stderr.strip()[-500:]}")
    rows = {row["id"]: row for row in pq.read_table(out / "points.parquet").to_pylist()}
    return wall, rows, json.loads((out / "summary.json").read_text())


def plain_c(fmu_dir, work, points, workers):
    """``plain_sweep.c`` on ``workers`` processes at once, each over every ``workers``-th point:
    (wall seconds of the whole, rows by id)."""
    import zipfile
    from dipole_fmu.packaging.platforms import COMMON_FLAGS
    gcc = shutil.which("gcc") or shutil.which("cc")
    controller = _scenario(fmu_dir).component("controller").fmu
    with zipfile.ZipFile(controller) as z:
        z.extractall(work, [n for n in z.namelist() if n.startswith("sources/")])
    sources = Path(work) / "sources"
    model = [str(sources / n) for n in ("unicycle_controller.c", "controller.c", "formulas.c", "branch_logic.c",
                                        "model_variables.c")]
    exe = Path(work) / "plain_sweep"
    subprocess.run([gcc, *COMMON_FLAGS, "-I", str(sources), str(ROOT / "benchmarks" / "plain_sweep.c"),
                    str(ROOT / "benchmarks" / "plain_model.c"), *model, "-lm",
                    "-o", str(exe)], check=True)
    steps = round(STOP_TIME / H)
    shares = [list(range(w, len(points), workers)) for w in range(workers)]
    started = time.perf_counter()
    procs = [subprocess.Popen([str(exe), str(steps), repr(H), repr(STOP_TIME)], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for _ in shares]
    outputs = [p.communicate("".join(f"{points[i]['plant.x0']!r} {points[i]['plant.y0']!r} "
                                     f"{points[i]['plant.theta0']!r}\n" for i in share))
               for p, share in zip(procs, shares)]
    wall = time.perf_counter() - started
    rows = {}
    for share, (stdout, _) in zip(shares, outputs):
        for pid, line in zip(share, stdout.splitlines()):
            status, *values = line.split(",")
            row = dict(zip(COLUMNS, values), status=status)
            for name in COLUMNS:
                row[name] = int(row[name]) if name in ("steps", "branch_switches") else float(row[name])
            row["time_to_goal"] = None if math.isnan(row["time_to_goal"]) else row["time_to_goal"]
            rows[pid] = row
    return wall, rows


def _fmpy_partition(ids, points, controller, plant, goal, stop_time):
    """One partition as fmpy's parameter-variation example runs one: an FMU2Slave pair
    instantiated once, ``reset()`` before each point, the loop in Python. (point id, status, steps,
    time to goal) a point."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    from dipole_fmu.sim.stop import GoalTest

    def slave(path, name):
        md = read_model_description(path)
        s = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName=name)
        s.instantiate()
        return s, {v.name: v for v in md.modelVariables}

    (c, cv), (p, pv) = slave(controller["fmu"], "controller"), slave(plant["fmu"], "plant")
    state, inputs = [pv[n].valueReference for n in ("x", "y", "theta")], [cv[n].valueReference for n in ("x", "y", "theta")]
    u_out, u_in = [cv["u1"].valueReference, cv["u2"].valueReference], [pv["u1"].valueReference, pv["u2"].valueReference]
    n = round(stop_time / H)
    out = []
    for pid in ids:
        starts = [(c, cv, controller["start"]), (p, pv, {**plant["start"], **{k.split(".", 1)[1]: v for k, v in
                                                                            points[pid].items()}})]
        for s, variables, values in starts:
            s.reset()
            s.setupExperiment(startTime=0.0, stopTime=stop_time)
            for name, value in values.items():
                if variables[name].type == "Integer":
                    s.setInteger([variables[name].valueReference], [int(value)])
                else:
                    s.setReal([variables[name].valueReference], [float(value)])
            s.enterInitializationMode()
        for s, _, _ in starts:
            s.exitInitializationMode()
        test = GoalTest(goal, [0, 1, 2], [3, 4])
        status, steps, reached_at = "not converged", n, None
        for k in range(n + 1):
            t = stop_time if k == n else k * H
            q = p.getReal(state)
            c.setReal(inputs, q)
            u = c.getReal(u_out)
            verdict = test(t, q + u)
            if verdict is True:
                status, steps, reached_at = "goal reached", k, t
                break
            if verdict:
                status, steps = verdict, k
                break
            if k == n:
                break
            p.setReal(u_in, u)
            p.doStep(currentCommunicationPoint=t, communicationStepSize=H)
            c.doStep(currentCommunicationPoint=t, communicationStepSize=H)
        out.append((pid, status, steps, reached_at))
    for s in (c, p):
        s.terminate()
    return out


def fmpy_pattern(fmu_dir, points, ids, workers):
    """fmpy's parameter-variation pattern over the points ``ids``: (wall seconds, rows by id)."""
    import dask.bag
    sc = _scenario(fmu_dir)
    spec = {c.name: {"fmu": str(c.fmu), "start": dict(c.start_values)} for c in sc.components}
    started = time.perf_counter()
    bag = dask.bag.from_sequence(ids, npartitions=min(len(ids), 4 * workers))
    done = bag.map_partitions(_fmpy_partition, points, spec["controller"], spec["plant"], sc.stop,
                              STOP_TIME).compute(scheduler="processes", num_workers=workers)
    wall = time.perf_counter() - started
    return wall, {pid: {"status": status, "steps": steps, "time_to_goal": at} for pid, status, steps, at in done}


def _same(mine, theirs, columns):
    """The ids whose rows differ in any of ``columns`` (NaN equal to NaN; the distance within one
    unit in the last place: Python's ``math.hypot``, which the sweep's row takes, is not C's
    ``hypot``, which rounds differently now and then), and how many were compared."""
    def equal(column, a, b):
        return a == b or (a != a and b != b) or (column == "distance" and abs(a - b) <= math.ulp(a))
    return [pid for pid, row in theirs.items() if not all(equal(c, mine[pid][c], row[c]) for c in columns)], len(theirs)


def main(argv=None):
    global GRID, STOP_TIME
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--every", type=int, default=10, help="the fmpy pattern runs every N-th point")
    ap.add_argument("--fmu-dir", type=Path, default=ROOT / "out" / "fmus")
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "bench_sweep.json")
    ap.add_argument("--grid", action="append", help="an axis of the start pose (default: the 900-point grid)")
    ap.add_argument("--stop-time", type=float, default=STOP_TIME)
    args = ap.parse_args(argv)
    GRID, STOP_TIME = args.grid or GRID, args.stop_time
    if any(g.partition("=")[0] not in ("plant.x0", "plant.y0", "plant.theta0") for g in GRID):
        ap.error("--grid: the plain C program takes a start pose: plant.x0, plant.y0 and plant.theta0 only")
    sys.path.insert(0, str(ROOT))
    points = sweep_grid(_scenario(args.fmu_dir))  # (builds the FMUs if needed)
    subset = list(range(0, len(points), args.every))
    with tempfile.TemporaryDirectory() as work:
        wall, mine, summary = ours(args.fmu_dir, work, args.workers)
        c_wall, c_rows = plain_c(args.fmu_dir, work, points, args.workers)
    f_wall, f_rows = fmpy_pattern(args.fmu_dir, points, subset, args.workers)
    steps = sum(r["steps"] for r in mine.values())
    subset_steps = sum(mine[i]["steps"] for i in subset)
    results = {
        "ours": {"points": len(points), "steps": steps, "wall_s": wall, "sweep_wall_s": summary["wall_time_s"]},
        "plain-c": {"points": len(points), "steps": steps, "wall_s": c_wall},
        "fmpy-pattern": {"points": len(subset), "steps": subset_steps, "wall_s": f_wall},
    }
    for r in results.values():
        r["points_per_s"], r["steps_per_s"] = r["points"] / r["wall_s"], r["steps"] / r["wall_s"]
    differ_c, compared_c = _same(mine, c_rows, ("status",) + COLUMNS)
    differ_f, compared_f = _same(mine, f_rows, ("status", "steps", "time_to_goal"))
    results["plain-c"]["rows_differing"], results["fmpy-pattern"]["rows_differing"] = differ_c, differ_f
    print(f"fig3 sweep: {len(points)} points ({' x '.join(g.split('=')[1].split(':')[-1] for g in GRID)}), stop "
          f"{STOP_TIME:g} s, h = {H:g}, {steps:,} steps, {args.workers} workers; fmpy pattern on every "
          f"{args.every}th point ({len(subset)})")
    print(f"{'peer':<14}{'points':>8}{'wall s':>9}{'points/s':>11}{'steps/s':>13}{'ours x':>9}  rows equal to ours")
    criteria = []
    for peer, r in results.items():
        ratio = results["ours"]["points_per_s"] / r["points_per_s"]
        r["ours_ratio"] = ratio
        same = {"plain-c": f"{compared_c - len(differ_c)} of {compared_c}",
                "fmpy-pattern": f"{compared_f - len(differ_f)} of {compared_f}"}.get(peer, "")
        print(f"{peer:<14}{r['points']:>8}{r['wall_s']:>9.2f}{r['points_per_s']:>11.1f}{r['steps_per_s']:>13.3g}"
              f"{ratio:>9.3g}  {same}")
        if peer in CRITERIA:  # ours' points/s over the peer's
            criteria.append({"peer": peer, "asked": CRITERIA[peer], "measured": ratio,
                             "holds": ratio >= CRITERIA[peer]})
    for c in criteria:
        print(f"  ours / {c['peer']} (points/s) >= {c['asked']:g}: {c['measured']:.3g} "
              f"{'(holds)' if c['holds'] else '(DOES NOT HOLD)'}")
    report = {"grid": GRID, "stop_time": STOP_TIME, "step": H, "workers": args.workers, "every": args.every,
              "results": results, "criteria": criteria}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2) + "\n")
    print(f"written {args.out}")


if __name__ == "__main__":
    main()
