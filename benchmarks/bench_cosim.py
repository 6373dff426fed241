"""Benchmark: steps per second and peak memory of the fig3 closed loop in several engines, and how
our compiled loop scales with the run's length and the system's size.

Each engine runs in its own subprocess (so that peak RSS is its own), the same number of
steps of the same FMUs; results are reported as ratios against our Gauss-Seidel master
measured in the same run (these machines are noisy: compare ratios, not absolute numbers).

    python benchmarks/bench_cosim.py [--steps 6000] [--repeat 5] [--out out/benchmark.json]
                                     [--scaling] [--readme docs/benchmark.md]

The workload is the law at work: fig3's first 6,000 steps (h = 1e-3), before it reaches its goal at
6.775 s, so that every step evaluates the law (12)/(13) and moves the robot (a longer run spends
its steps at the goal, where the law returns u = 0).

"steps/s" is the step loop alone: for our masters from the first doStep to the end of the last
step's recording (``loop_seconds``, which every run's ``summary.json`` reports too), for ecos and
libcosim one ``step(N)`` call (no Python per step; they record nothing, we record 5 variables),
for the C host its loop measured inside it, for the fmpy loop and the container the loop or call
that runs them.

Engines: ``ours-gs`` and ``ours-jacobi`` (dipole_fmu masters on fmpy, with the compiled step loop;
``ours-gs-pyloop`` with the Python loop), ``fmpy-loop`` (the peer: the Gauss-Seidel loop a user
writes with plain fmpy, ``FMU2Slave.getReal/setReal/doStep``), ``ecos`` and ``libcosim`` (engines
that hand work to threads: in-process, and ``-pinned`` under ``taskset -c 1``), ``container``
(fmu-manipulation-toolbox container FMU under fmpy), ``c-host`` (tests/c_host/fmi_host.c). An
engine name ending in ``-native`` runs the same loop on the native FMUs (the C host then with an
empty environment). ``plain-c`` is the floor: the same law and plant without FMI
(``benchmarks/plain_loop.c`` compiled from the native controller FMU's own sources; its final x
must be ours bit for bit). Engines that are not installed are reported as skipped with the reason.

``--scaling`` adds runs of our Gauss-Seidel master (compiled loop, native FMUs, results streamed
to a Parquet folder as a user's run writes them): 1e4 to 1e7 steps of one pair, and 1, 4, 16 and
64 unicycle pairs in one system; time per step (and per pair) and peak RSS of each, in its own
process. ``--readme`` rewrites the table between the benchmark markers of docs/benchmark.md from this run.
"""
from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_memory import peak_rss_mb  # noqa: E402
H = 1e-3
ENGINES = ["ours-gs", "ours-jacobi", "ours-gs-pyloop", "fmpy-loop", "ecos", "ecos-pinned", "libcosim",
           "libcosim-pinned", "container", "c-host",
           "ours-gs-native", "ours-jacobi-native", "ours-gs-pyloop-native", "fmpy-loop-native", "ecos-native",
           "ecos-pinned-native", "libcosim-native", "libcosim-pinned-native", "c-host-native", "plain-c"]
PINNED = "-pinned"
#: what the issues ask of one run: (engine, peer, at least this ratio of steps/s)
CRITERIA = [("ours-gs-native", "ecos-pinned-native", 5.0), ("ours-jacobi-native", "ecos-pinned-native", 5.0),
            ("ours-gs-native", "c-host-native", 1.0), ("ours-jacobi-native", "c-host-native", 1.0),
            ("c-host-native", "plain-c", 0.4),
            ("ours-gs", "ecos-pinned", 1.2), ("ours-jacobi", "ecos-pinned", 1.2)]
STEP_COUNTS = (10_000, 100_000, 1_000_000, 10_000_000)
PAIRS = (1, 4, 16, 64)
NATIVE = "-native"


def _backend(engine):
    """(engine without the backend and pinning suffixes, backend)."""
    engine, backend = (engine[:-len(NATIVE)], "native") if engine.endswith(NATIVE) else (engine, "python")
    return engine.removesuffix(PINNED), backend


def _pinned(engine):
    return engine.removesuffix(NATIVE).endswith(PINNED)


def _scenario(fmu_dir, backend="python"):
    from dipole_fmu.scenario import find_scenario, load_scenario
    sc = load_scenario(find_scenario("fig3_unicycle"), fmu_dir, backend=backend)
    sc.record = [("plant", "x"), ("plant", "y"), ("plant", "theta"), ("controller", "u1"), ("controller", "u2")]
    sc.step = H
    return sc


def run_engine(engine, steps, fmu_dir, work):
    """Run one engine in this process; returns (stepping seconds, final plant x)."""
    engine, backend = _backend(engine)
    sc = _scenario(fmu_dir, backend)
    T = steps * H
    if engine in ("ours-gs", "ours-jacobi", "ours-gs-pyloop"):
        from dipole_fmu.sim.master import GaussSeidelMaster, JacobiMaster
        from dipole_fmu.sim.results import ResultWriter
        cls = JacobiMaster if engine == "ours-jacobi" else GaussSeidelMaster
        w = ResultWriter(None, ["x"] * len(sc.record))
        m = cls(sc.components, sc.connections, H, T, record=sc.record, progress=False,
                compiled=engine != "ours-gs-pyloop")
        m.run(w)
        return m.loop_seconds, w.rows[-1][0]  # the step loop only (from the first doStep)
    if engine == "fmpy-loop":
        return _fmpy_loop(sc, steps)
    if engine == "ecos":  # one step(N) call, timed alone
        from dipole_fmu.interop.ecos import ecos_simulation
        sim, init_args = ecos_simulation(sc, H)
        with sim:
            sim.init(**init_args)
            t0 = time.perf_counter()
            sim.step(steps)
            elapsed = time.perf_counter() - t0
            x = sim.get_real("plant::x")
            sim.terminate()
        return elapsed, x
    if engine == "libcosim":  # its first step() initializes: then one step(N - 1) call, timed alone
        from dipole_fmu.interop.libcosim import libcosim_execution
        from dipole_fmu.scenario.ssp_export import export_ssp
        execution, observer, index, refs = libcosim_execution(export_ssp(sc, Path(work) / "fig3.ssp"), H)
        if not execution.step():
            raise RuntimeError("libcosim: the first step failed")
        t0 = time.perf_counter()
        if not execution.step(steps - 1):
            raise RuntimeError("libcosim: step(N) failed")
        elapsed = time.perf_counter() - t0
        return elapsed * steps / (steps - 1), observer.last_real_values(index["plant"], [refs["plant"]["x"]])[0]
    if engine == "container":
        from fmpy import simulate_fmu
        from dipole_fmu.interop.container import build_container, output_name
        fmu = build_container(sc, Path(work) / "container", H)
        t0 = time.perf_counter()
        res = simulate_fmu(str(fmu), stop_time=T, step_size=H, output_interval=H)
        return time.perf_counter() - t0, float(res[output_name("plant", "x")][-1])
    raise ValueError(engine)


def _fmpy_slave(path, name, start_values):
    """An FMU instantiated and initialized with plain fmpy, as its documentation shows."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    md = read_model_description(str(path))
    refs = {v.name: v.valueReference for v in md.modelVariables}
    types = {v.name: v.type for v in md.modelVariables}
    slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    for var, value in start_values.items():
        if types[var] == "Integer":
            slave.setInteger([refs[var]], [int(value)])
        else:
            slave.setReal([refs[var]], [float(value)])
    slave.exitInitializationMode()
    return slave, refs


def _fmpy_loop(sc, steps):
    """The peer: the Gauss-Seidel loop a user writes with fmpy's FMU2Slave (getReal/setReal/doStep)."""
    c, cv = _fmpy_slave(sc.component("controller").fmu, "controller", sc.component("controller").start_values)
    p, pv = _fmpy_slave(sc.component("plant").fmu, "plant", sc.component("plant").start_values)
    state, inputs = [pv[n] for n in ("x", "y", "theta")], [cv[n] for n in ("x", "y", "theta")]
    u_out, u_in = [cv["u1"], cv["u2"]], [pv["u1"], pv["u2"]]
    t0 = time.perf_counter()
    for k in range(steps):
        c.setReal(inputs, p.getReal(state))
        p.setReal(u_in, c.getReal(u_out))
        p.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
        c.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
    elapsed = time.perf_counter() - t0
    x = p.getReal([pv["x"]])[0]
    # a user would end with terminate() and freeInstance(); fmpy's freeInstance also unloads the
    # library, which corrupts the heap of pythonfmu binaries now and then (README): terminate only
    c.terminate(), p.terminate()
    return elapsed, x


def _c_host(steps, fmu_dir, work, backend):
    import fmpy
    from fmpy import extract
    from dipole_fmu.sim.system import stepping_order
    from dipole_fmu.interop.native_host import native_environment, system_description
    gcc = shutil.which("gcc") or shutil.which("cc")
    if gcc is None:
        return {"skipped": "no C compiler"}
    exe = Path(work) / "fmi2_host"
    subprocess.run([gcc, "-O2", "-I", str(Path(fmpy.__file__).parent / "c-code"),
                    str(ROOT / "tests" / "c_host" / "fmi_host.c"), "-ldl", "-o", str(exe)], check=True)
    sc = _scenario(fmu_dir, backend)
    dirs = {c.name: extract(str(c.fmu)) for c in sc.components}
    order = stepping_order([c.name for c in sc.components], sc.connections, sc.descriptions)
    # the host prints only the last point: its loop time (measured inside it) is exchange and doStep
    text = system_description(sc, order, dirs, "gauss-seidel", steps, every=steps)
    cmd = ["/usr/bin/time", "-f", "%e %M", str(exe)] if Path("/usr/bin/time").exists() else [str(exe)]
    t0 = time.perf_counter()
    env = {} if backend == "native" else native_environment()  # the native FMUs need nothing
    r = subprocess.run(cmd, input=text, capture_output=True, text=True, env=env)
    elapsed = time.perf_counter() - t0
    if r.returncode != 0:
        return {"skipped": f"c host failed: {r.stderr.strip()[-300:]}"}
    rss = None
    if cmd[0] == "/usr/bin/time":
        rss = int(r.stderr.strip().splitlines()[-1].split()[1])
    loop = [float(line.split()[1]) for line in r.stderr.splitlines() if line.startswith("loop_seconds ")]
    return {"seconds": loop[0] if loop else elapsed, "process_seconds": elapsed, "peak_rss_mb": rss / 1024 if rss else None,
            "final_x": float(r.stdout.splitlines()[-1].split(",")[1])}


def _plain_c(steps, fmu_dir, work):
    """The plain C loop (``benchmarks/plain_loop.c``) on the native controller FMU's sources, from
    fig3's start: its loop time and final x."""
    import zipfile
    from dipole_fmu.packaging.platforms import COMMON_FLAGS
    gcc = shutil.which("gcc") or shutil.which("cc")
    if gcc is None:
        return {"skipped": "no C compiler"}
    sc = _scenario(fmu_dir, "native")
    controller = next(c for c in sc.components if c.name == "controller")
    with zipfile.ZipFile(controller.fmu) as z:
        names = [n for n in z.namelist() if n.startswith("sources/")]
        z.extractall(work, names)
    sources = Path(work) / "sources"
    model = [str(sources / n) for n in ("unicycle_controller.c", "controller.c", "formulas.c", "branch_logic.c",
                                        "model_variables.c")]
    exe = Path(work) / "plain_loop"
    subprocess.run([gcc, *COMMON_FLAGS, "-I", str(sources), str(ROOT / "benchmarks" / "plain_loop.c"),
                    str(ROOT / "benchmarks" / "plain_model.c"), *model,
                    "-lm", "-o", str(exe)], check=True)
    plant = next(c for c in sc.components if c.name == "plant")
    start = [plant.start_values.get(n) for n in ("x0", "y0", "theta0")]
    r = subprocess.run([str(exe), str(steps), repr(H), *map(repr, start)], capture_output=True, text=True, check=True)
    loop = [float(line.split()[1]) for line in r.stderr.splitlines() if line.startswith("loop_seconds ")]
    return {"seconds": loop[0], "final_x": float(r.stdout.split(",")[0]), "peak_rss_mb": None}


def measure(engine, steps, fmu_dir):
    """Run ``engine`` in a subprocess; returns a dict (seconds, steps/s, peak RSS) or a skip reason."""
    with tempfile.TemporaryDirectory() as work:
        if engine == "plain-c":
            out = _plain_c(steps, fmu_dir, work)
        elif _backend(engine)[0] == "c-host":
            out = _c_host(steps, fmu_dir, work, _backend(engine)[1])
        else:
            cmd = [sys.executable, __file__, "--child", engine, "--steps", str(steps), "--fmu-dir", str(fmu_dir),
                   "--work", work]
            if _pinned(engine):
                if shutil.which("taskset") is None:
                    return {"skipped": "no taskset"}
                cmd = ["taskset", "-c", "1"] + cmd
            r = subprocess.run(cmd, capture_output=True, text=True)
            if r.returncode != 0 or not r.stdout.strip():
                return {"skipped": (r.stderr.strip().splitlines() or ["failed"])[-1][:300]}
            out = json.loads(r.stdout.strip().splitlines()[-1])
    if "seconds" in out:
        out["steps_per_s"] = steps / out["seconds"]
    return out


LABELS = {
    "ours-gs": "ours, Gauss-Seidel, compiled loop (records 5 variables every step)",
    "ours-jacobi": "ours, Jacobi, compiled loop", "ours-gs-pyloop": "ours, Gauss-Seidel, Python loop",
    "fmpy-loop": "plain fmpy `FMU2Slave` loop as a user writes it (records nothing)",
    "ecos": "ecos `step(N)`, unpinned (records nothing)", "ecos-pinned": "ecos `step(N)`, `taskset -c 1`",
    "libcosim": "libcosim `step(N)`, unpinned (Jacobi; records nothing)",
    "libcosim-pinned": "libcosim `step(N)`, `taskset -c 1`",
    "container": "fmucontainer container FMU under fmpy", "c-host": "C host (`tests/c_host/fmi_host.c`)",
    "plain-c": "plain C loop of the same law and plant, no FMI (`benchmarks/plain_loop.c`; the floor)",
}


def machine():
    """What the numbers were measured on."""
    cpu = "?"
    try:
        cpu = next(line.split(":", 1)[1].strip() for line in open("/proc/cpuinfo") if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    import fmpy
    import numpy
    try:
        from importlib.metadata import version
        pythonfmu = version("pythonfmu")
    except Exception:
        pythonfmu = "?"
    return {"date": datetime.date.today().isoformat(), "cpu": cpu, "cores": os.cpu_count(),
            "memory_gib": round(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30),
            "os": platform.platform(), "python": platform.python_version(), "fmpy": fmpy.__version__,
            "numpy": numpy.__version__, "pythonfmu": pythonfmu}


# -- scaling ------------------------------------------------------------------------------------
def pairs_system(fmu_dir, pairs):
    """``pairs`` copies of the fig3 loop (native FMUs) in one system, each from its own initial pose;
    (components, connections, record)."""
    from dipole_fmu.sim.system import Component, Connection
    sc = _scenario(fmu_dir, "native")
    ctrl, plant = sc.component("controller"), sc.component("plant")
    comps, conns, record = [], [], []
    for i in range(pairs):
        c, p = f"controller_{i}", f"plant_{i}"
        start = dict(plant.start_values, x0=plant.start_values.get("x0", 0.1) + 0.01 * i)
        comps += [Component(c, ctrl.fmu, dict(ctrl.start_values)), Component(p, plant.fmu, start)]
        conns += [Connection(x.src.replace("controller", c).replace("plant", p), x.src_var,
                             x.dst.replace("controller", c).replace("plant", p), x.dst_var) for x in sc.connections]
        record += [(p, "x"), (p, "y"), (p, "theta"), (c, "u1"), (c, "u2")]
    return comps, conns, record


def run_scaling(steps, pairs, fmu_dir, work):
    """One scaling run in this process: (step loop seconds, rows written)."""
    from dipole_fmu.sim.master import GaussSeidelMaster
    from dipole_fmu.sim.results import ResultWriter
    comps, conns, record = pairs_system(fmu_dir, pairs)
    path = Path(work) / "results.parquet"
    w = ResultWriter(path, [f"{c}.{v}" for c, v in record], format="parquet")
    m = GaussSeidelMaster(comps, conns, H, steps * H, record=record, progress=False, compiled=True)
    m.run(w)
    w.close()
    return m.loop_seconds, w.stats.rows


def measure_scaling(steps, pairs, fmu_dir):
    with tempfile.TemporaryDirectory() as work:
        cmd = [sys.executable, __file__, "--child", "scaling", "--steps", str(steps), "--pairs", str(pairs),
               "--fmu-dir", str(fmu_dir), "--work", work]
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode != 0 or not r.stdout.strip():
            return {"skipped": (r.stderr.strip().splitlines() or ["failed"])[-1][:300]}
        out = json.loads(r.stdout.strip().splitlines()[-1])
    out.update(steps=steps, pairs=pairs, us_per_step=out["seconds"] / steps * 1e6,
               ns_per_pair_step=out["seconds"] / steps / pairs * 1e9)
    return out


def scaling(fmu_dir):
    runs = [measure_scaling(n, 1, fmu_dir) for n in STEP_COUNTS]
    runs += [measure_scaling(100_000, p, fmu_dir) for p in PAIRS]
    print("scaling: ours Gauss-Seidel, compiled loop, native FMUs, every step written to Parquet")
    print(f"{'steps':>10}{'pairs':>7}{'loop s':>10}{'us/step':>10}{'ns/pair-step':>14}{'peak RSS MB':>13}")
    for r in runs:
        if "skipped" in r:
            print(f"  skipped: {r['skipped']}")
            continue
        print(f"{r['steps']:>10}{r['pairs']:>7}{r['seconds']:>10.3f}{r['us_per_step']:>10.3f}"
              f"{r['ns_per_pair_step']:>14.0f}{r['peak_rss_mb']:>13.0f}")
    return runs


# -- the README's table -------------------------------------------------------------------------
BEGIN, END = "<!-- benchmark table: begin (written by benchmarks/bench_cosim.py --readme) -->", \
    "<!-- benchmark table: end -->"


def markdown(report):
    """The README's benchmark section from one run's report."""
    m, results = report["machine"], report["results"]
    lines = [f"One run on {m['date']}: {m['cores']} cores of \"{m['cpu']}\", {m['memory_gib']} GiB, {m['os']}, "
             f"CPython {m['python']}, fmpy {m['fmpy']}, pythonfmu {m['pythonfmu']}; fig3, {report['steps']:,} steps "
             f"of h = {report['step']}, best of {report['repeat']}, each engine in its own process.", "",
             "| engine | FMUs | steps/s | vs ours-gs | vs ours-gs native | peak RSS |", "|---|---|---|---|---|---|"]
    for engine, r in results.items():
        name, backend = _backend(engine)
        label = LABELS.get(name + (PINNED if _pinned(engine) else ""), engine)
        fmus = "none (its sources)" if engine == "plain-c" else "native" if backend == "native" else "pythonfmu"
        if "steps_per_s" not in r:
            lines.append(f"| {label} | {fmus} | skipped: {r.get('skipped', '?')} | | | |")
            continue
        rss = f"{r['peak_rss_mb']:.0f} MB" if r.get("peak_rss_mb") else "?"
        lines.append(f"| {label} | {fmus} | {r['steps_per_s']:,.0f} | {r['ratio_vs_ours_gs']:.2f} | "
                     f"{r['ratio_vs_ours_gs_native']:.2f} | {rss} |")
    lines += ["", "| what the issue asks | measured | |", "|---|---|---|"]
    for c in report["criteria"]:
        lines.append(f"| {c['engine']} >= {c['at_least']} x {c['peer']} | "
                     f"{'%.2f' % c['ratio'] if c['ratio'] is not None else 'not measured'} | "
                     f"{'yes' if c['holds'] else 'NO'} |")
    if report.get("scaling"):
        lines += ["", "Scaling (ours, Gauss-Seidel, compiled loop, native FMUs, every step of every pair written "
                  "to Parquet as a run does; each run in its own process):", "",
                  "| steps | unicycle pairs | loop s | µs per step | ns per pair and step | peak RSS |",
                  "|---|---|---|---|---|---|"]
        for r in report["scaling"]:
            if "skipped" not in r:
                lines.append(f"| {r['steps']:,} | {r['pairs']} | {r['seconds']:.3f} | {r['us_per_step']:.3f} | "
                             f"{r['ns_per_pair_step']:.0f} | {r['peak_rss_mb']:.0f} MB |")
    return "\n".join(lines)


def write_readme(readme, report):
    """Replace the text between the README's benchmark markers with this run's tables."""
    text = readme.read_text()
    if BEGIN not in text or END not in text:
        raise SystemExit(f"{readme}: no benchmark markers ({BEGIN} ... {END})")
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    readme.write_text(f"{head}{BEGIN}\n{markdown(report)}\n{END}{tail}")


def criteria(results):
    out = []
    for engine, peer, least in CRITERIA:
        a, b = results.get(engine, {}).get("steps_per_s"), results.get(peer, {}).get("steps_per_s")
        ratio = a / b if a and b else None
        out.append({"engine": engine, "peer": peer, "at_least": least, "ratio": ratio,
                    "holds": ratio is not None and ratio >= least})
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=6000, help="fig3's steps (6,000: all before its goal)")
    ap.add_argument("--repeat", type=int, default=5, help="runs per engine; the fastest is kept")
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "benchmark.json")
    ap.add_argument("--fmu-dir", type=Path, default=ROOT / "out" / "fmus")
    ap.add_argument("--engines", nargs="*", default=ENGINES)
    ap.add_argument("--scaling", action="store_true", help="also the scaling runs (steps 1e4..1e7, 1..64 pairs)")
    ap.add_argument("--readme", type=Path, help="rewrite this README's benchmark table from the run")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    ap.add_argument("--work", help=argparse.SUPPRESS)
    ap.add_argument("--pairs", type=int, default=1, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    if args.child == "scaling":
        seconds, rows = run_scaling(args.steps, args.pairs, args.fmu_dir, args.work)
        print(json.dumps({"seconds": seconds, "rows": rows, "peak_rss_mb": peak_rss_mb()}))
        sys.stdout.flush()
        os._exit(0)
    if args.child:
        if args.child.startswith("ecos"):
            try:
                from dipole_fmu.interop.ecos import load_ecospy
                load_ecospy()
            except (ImportError, OSError) as exc:
                print(f"ecos not usable: {exc}", file=sys.stderr)
                return 1
        seconds, x = run_engine(args.child, args.steps, args.fmu_dir, args.work)
        print(json.dumps({"seconds": seconds, "peak_rss_mb": peak_rss_mb(), "final_x": x}))
        sys.stdout.flush()
        os._exit(0)
    from dipole_fmu.scenario import load_scenario, find_scenario
    for backend in ("python", "native"):  # builds the FMUs if needed
        load_scenario(find_scenario("fig3_unicycle"), args.fmu_dir, backend=backend).resolved()
    results = {}
    for engine in args.engines:
        runs = [measure(engine, args.steps, args.fmu_dir) for _ in range(args.repeat)]
        ok = [r for r in runs if "seconds" in r]
        results[engine] = min(ok, key=lambda r: r["seconds"]) if ok else runs[0]
    base = results.get("ours-gs", {}).get("steps_per_s")
    native = results.get("ours-gs-native", {}).get("steps_per_s")
    print(f"fig3 unicycle loop, {args.steps} steps of h = {H}, best of {args.repeat}, each engine in its own process")
    print(f"{'engine':<24}{'steps/s':>12}{'vs ours-gs':>12}{'vs ours-gs-native':>19}{'peak RSS MB':>13}"
          f"{'final x':>24}")
    for engine, r in results.items():
        if "steps_per_s" not in r:
            print(f"{engine:<24}  skipped: {r.get('skipped')}")
            continue
        r["ratio_vs_ours_gs"] = ratio = r["steps_per_s"] / base if base else float("nan")
        r["ratio_vs_ours_gs_native"] = ratio_native = r["steps_per_s"] / native if native else float("nan")
        rss = f"{r['peak_rss_mb']:.0f}" if r.get("peak_rss_mb") else "?"
        print(f"{engine:<24}{r['steps_per_s']:>12.0f}{ratio:>12.2f}{ratio_native:>19.2f}{rss:>13}"
              f"{r['final_x']:>24.17g}")
    floor, ours = results.get("plain-c", {}).get("final_x"), results.get("ours-gs-native", {}).get("final_x")
    if floor is not None and ours is not None:  # the floor does the same work: the same state, bit for bit
        print(f"plain C loop's final x {'==' if floor == ours else '!='} ours-gs-native's ({floor!r}, {ours!r})")
    report = {"machine": machine(), "steps": args.steps, "step": H, "repeat": args.repeat, "results": results,
              "criteria": criteria(results), "floor_equals_ours": floor == ours if floor is not None else None}
    for c in report["criteria"]:
        said = f"{c['ratio']:.2f}" if c["ratio"] is not None else "not measured"
        print(f"  {c['engine']} >= {c['at_least']} x {c['peer']}: {said} {'(holds)' if c['holds'] else '(DOES NOT HOLD)'}")
    if args.scaling:
        report["scaling"] = scaling(args.fmu_dir)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2) + "\n")
    print(f"written {args.out}")
    if args.readme:
        write_readme(args.readme, report)
        print(f"rewrote the benchmark table of {args.readme}")
    sys.stdout.flush()
    os._exit(0)


if __name__ == "__main__":
    main()
