"""Benchmark: steps per second and peak memory of the fig3 closed loop in several engines.

Each engine runs in its own subprocess (so that peak RSS is its own), the same number of
steps of the same FMUs; results are reported as ratios against our Gauss-Seidel master
measured in the same run (these machines are noisy: compare ratios, not absolute numbers).

    python benchmarks/bench_cosim.py [--steps 20000] [--repeat 3] [--out out/benchmark.json]

Engines: ``ours-gs`` and ``ours-jacobi`` (dipole_fmu masters on fmpy, with the compiled step loop;
``ours-gs-pyloop`` with the Python loop), ``fmpy-loop`` (the peer:
the Gauss-Seidel loop a user writes with plain fmpy, ``FMU2Slave.getReal/setReal/doStep``), ``ecos`` (in-process,
and ``ecos-pinned`` under ``taskset -c 1``), ``container`` (fmu-manipulation-toolbox container
FMU under fmpy), ``c-host`` (tests/c_host/fmi2_host.c). An engine name ending in ``-native`` runs
the same loop on the native FMUs (``--backend native``; the C host then with an empty
environment). Engines that are not installed are reported as skipped with the reason.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
H = 1e-3
ENGINES = ["ours-gs", "ours-jacobi", "ours-gs-pyloop", "fmpy-loop", "ecos", "ecos-pinned", "container", "c-host",
           "ours-gs-native", "ours-jacobi-native", "ours-gs-pyloop-native", "fmpy-loop-native", "ecos-pinned-native",
           "c-host-native"]
NATIVE = "-native"


def _backend(engine):
    """(engine without the backend suffix, backend)."""
    return (engine[:-len(NATIVE)], "native") if engine.endswith(NATIVE) else (engine, "python")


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
    if engine in ("ecos", "ecos-pinned"):
        from dipole_fmu.interop.ecos import run_ecos
        t0 = time.perf_counter()
        _, rows = run_ecos(H, T, sc.record, sc)
        return time.perf_counter() - t0, rows[-1][0]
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
                    str(ROOT / "tests" / "c_host" / "fmi2_host.c"), "-ldl", "-o", str(exe)], check=True)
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


def measure(engine, steps, fmu_dir):
    """Run ``engine`` in a subprocess; returns a dict (seconds, steps/s, peak RSS) or a skip reason."""
    with tempfile.TemporaryDirectory() as work:
        if _backend(engine)[0] == "c-host":
            out = _c_host(steps, fmu_dir, work, _backend(engine)[1])
        else:
            cmd = [sys.executable, __file__, "--child", engine, "--steps", str(steps), "--fmu-dir", str(fmu_dir),
                   "--work", work]
            if _backend(engine)[0] == "ecos-pinned":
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


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--repeat", type=int, default=3, help="runs per engine; the fastest is kept")
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "benchmark.json")
    ap.add_argument("--fmu-dir", type=Path, default=ROOT / "out" / "fmus")
    ap.add_argument("--engines", nargs="*", default=ENGINES)
    ap.add_argument("--child", help=argparse.SUPPRESS)
    ap.add_argument("--work", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    if args.child:
        if args.child.startswith("ecos"):
            try:
                from dipole_fmu.interop.ecos import load_ecospy
                load_ecospy()
            except (ImportError, OSError) as exc:
                print(f"ecos not usable: {exc}", file=sys.stderr)
                return 1
        seconds, x = run_engine(args.child, args.steps, args.fmu_dir, args.work)
        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        print(json.dumps({"seconds": seconds, "peak_rss_mb": rss, "final_x": x}))
        sys.stdout.flush()
        os._exit(0)
    from dipole_fmu.scenario import load_scenario, find_scenario
    for backend in ("python", "native"):  # builds the FMUs if needed
        load_scenario(find_scenario("fig3_unicycle"), args.fmu_dir, backend=backend)
    results = {}
    for engine in args.engines:
        runs = [measure(engine, args.steps, args.fmu_dir) for _ in range(args.repeat)]
        ok = [r for r in runs if "seconds" in r]
        results[engine] = min(ok, key=lambda r: r["seconds"]) if ok else runs[0]
    base = results.get("ours-gs", {}).get("steps_per_s")
    native = results.get("ours-gs-native", {}).get("steps_per_s")
    print(f"fig3 unicycle loop, {args.steps} steps of h = {H}, best of {args.repeat}, each engine in its own process")
    print(f"{'engine':<20}{'steps/s':>12}{'vs ours-gs':>12}{'vs ours-gs-native':>19}{'peak RSS MB':>13}"
          f"{'final x':>24}")
    for engine, r in results.items():
        if "steps_per_s" not in r:
            print(f"{engine:<20}  skipped: {r.get('skipped')}")
            continue
        r["ratio_vs_ours_gs"] = ratio = r["steps_per_s"] / base if base else float("nan")
        r["ratio_vs_ours_gs_native"] = ratio_native = r["steps_per_s"] / native if native else float("nan")
        rss = f"{r['peak_rss_mb']:.0f}" if r.get("peak_rss_mb") else "?"
        print(f"{engine:<20}{r['steps_per_s']:>12.0f}{ratio:>12.2f}{ratio_native:>19.2f}{rss:>13}"
              f"{r['final_x']:>24.17g}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"steps": args.steps, "step": H, "results": results}, indent=2) + "\n")
    print(f"written {args.out}")
    sys.stdout.flush()
    os._exit(0)


if __name__ == "__main__":
    main()
