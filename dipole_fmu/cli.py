"""Command line: ``dipole-fmu build``, ``run``, ``sweep``, ``cross-check``, ``compare``, ``export-ssp`` and
``native-env``.

Every failure the user can cause ends in one line on stderr and a non-zero exit status.
"""
from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path
from .errors import DipoleError, UsageError

DEFAULT_FMU_DIR = Path("out") / "fmus"


def _build(args):
    from .packaging.backends import build_all

    from .packaging.platforms import PLATFORMS_BY_FMI

    if args.platforms and args.backend != "native":
        raise UsageError("--platforms: only the native backend builds for other platforms (add --backend native)")
    known = PLATFORMS_BY_FMI[args.fmi]
    for name in args.platforms or ():
        if name not in known:
            raise UsageError(f"--platforms: {name} is no FMI {args.fmi}.0 platform; choose from {', '.join(known)}")
    build_all(args.out, args.fmu or None, args.backend, args.platforms, report=print, fmi=args.fmi)
    return 0


def _print_summary(summary, out):
    print(f"{summary['scenario']}: {summary['status']} at t = {summary['end_time']:.6g} s "
          f"({summary['steps']} steps of {summary['step']:g} s, {summary['master']}, "
          f"{summary['wall_time_s']:.2f} s wall)")
    goal = summary.get("goal")
    if goal:
        heading = ""
        if goal["heading_error"] is not None:
            heading = f", heading error {goal['heading_error']:.3g} rad ({goal['heading_reached']} heading)"
        reached = "reached" if goal["reached"] else "NOT reached"
        when = f" at t = {goal['time_to_tolerance']:.6g} s" if goal["time_to_tolerance"] is not None else ""
        print(f"  goal {reached}{when}: distance {goal['distance']:.3g}{heading}")
    effort = summary.get("control_effort", {})
    for name, ext in summary["input_extremes"].items():
        print(f"  {name}: min {ext['min']:.4g}, max {ext['max']:.4g}, integral of {name.split('.')[-1]}^2 dt "
              f"{effort.get(name, float('nan')):.4g}")
    for name, length in summary.get("path_length", {}).items():
        print(f"  {name}: path length {length:.4g}")
    for name, n in summary["branch_switches"].items():
        print(f"  {name}: {n} switch{'' if n == 1 else 'es'}")
    reference = summary.get("reference", {})
    if "error" in reference:
        print(f"  no continuous reference: {reference['error']}")
    for ctrl, entry in reference.items():
        if ctrl != "error":
            worst = ", ".join(f"{c} {d:.3g}" for c, d in entry["max_deviation"].items())
            print(f"  max deviation from the continuous reference ({ctrl}): {worst}")
    print(f"  results in {out}")


def _run(args):
    from .sim.system import SystemDefinitionError
    from .packaging.backends import BuiltinFmus
    from .runner import run_scenario
    from .scenario import DEFAULT_SCENARIO, find_scenario, load_scenario

    path = find_scenario(args.scenario or DEFAULT_SCENARIO)
    scenario = load_scenario(path, BuiltinFmus(args.fmu_dir), check_parameters=False,  # checked with the overrides
                             allow_external_fmus=args.allow_external_fmus,
                             simulation_defaults={"step": args.step, "stop_time": args.stop_time},
                             backend=args.backend, fmi=args.fmi)
    scenario = scenario.with_overrides(args.master, args.step, args.stop_time, args.set or (), args.output_interval,
                                       args.format)
    out = args.out or Path("out") / scenario.name
    def figures(result):  # written while the output folder is still locked
        try:
            from .analysis.plots import plot_run
            plot_run(out, scenario, result.loops, result.t, result.data, result.references)
        except Exception as exc:  # results and summary are already on disk; say why figures are missing
            print(f"dipole-fmu: warning: figures not written: {type(exc).__name__}: {exc}", file=sys.stderr)
    try:
        result = run_scenario(scenario, out, reference=args.reference, after=figures)
    except SystemDefinitionError as exc:  # an algebraic loop, found when the FMUs are instantiated
        raise UsageError(f"{path}: {exc}") from None
    summary = result.summary
    _print_summary(summary, out)
    goal = summary.get("goal")
    if summary["status"] == "interrupted":
        from .signals import exit_status
        print(f"dipole-fmu: {summary['message']}; results up to then are in {out}", file=sys.stderr)
        return exit_status(summary.get("interrupted_by", "SIGINT"))
    if goal is not None and not goal["reached"]:
        print(f"dipole-fmu: goal not reached within {scenario.stop_time:g} s", file=sys.stderr)
        return 3
    return 0


def _sweep(args):
    from .packaging.backends import BuiltinFmus
    from .compiler import find_c_compiler
    from .scenario import DEFAULT_SCENARIO, find_scenario, load_scenario
    from .sweep.execute import run_sweep, scenario_axes
    from .sweep.points import sweep_points

    # the fastest backend that can be built here (the native FMUs need a C compiler)
    backend = args.backend or ("native" if find_c_compiler() else "python")
    path = find_scenario(args.scenario or DEFAULT_SCENARIO)
    fmus = BuiltinFmus(args.fmu_dir)
    if args.versus:
        from .sweep.versus import versus_scenarios
        if args.fmi is not None:
            raise UsageError("--versus compares the FMI 2.0 FMUs (leave out --fmi)")
        runs = versus_scenarios(path, fmus, backend, args.step, args.stop_time, args.set or (),
                                [g.partition("=")[0] for g in args.grid or []])
    else:
        scenario = load_scenario(path, fmus, check_parameters=False, allow_external_fmus=args.allow_external_fmus,
                                 simulation_defaults={"step": args.step, "stop_time": args.stop_time}, backend=backend,
                                 fmi=args.fmi)
        runs = {None: (None, scenario.with_overrides(None, args.step, args.stop_time, args.set or ()))}
    first = next(iter(runs.values()))[1]
    out = args.out or Path("out") / f"sweep_{first.name if not args.versus else path.stem + '_versus_polar'}"
    tables, extended = {}, {}
    for rule, (folder, scenario) in runs.items():
        axes = scenario_axes(scenario, args.grid or [])
        points = sweep_points(axes, args.samples, args.seed)
        where = out / folder if folder else out
        if rule is None or rule == next(iter(runs)):
            for axis in axes:
                if axis.periodic:
                    print(f"{axis.name}: a full turn, {axis.count} values without repeating its end")
        label = f" ({rule})" if rule else ""
        host = f"scheduler {args.scheduler}" if args.scheduler else f"{args.workers or os.cpu_count()} local workers"
        print(f"sweep of {scenario.name}{label}: {len(points)} points on {host}, backend {backend}, into {where}")

        def figures(table, summary, scenario=scenario, axes=axes, where=where):
            try:
                from .analysis.sweep_plots import plot_sweep
                plot_sweep(where, scenario, axes, table)
            except Exception as exc:  # the table and summary are on disk; say why figures are missing
                print(f"dipole-fmu: warning: figures not written: {type(exc).__name__}: {exc}", file=sys.stderr)
            tables[rule] = table
        summary = run_sweep(scenario, axes, points, where, workers=args.workers, scheduler=args.scheduler,
                            batch_size=args.batch_size, retries=args.retries, timeout=args.timeout,
                            samples=args.samples, seed=args.seed, csv=args.csv, after=figures)
        if args.versus and args.extend > 1 and rule in tables and not summary.get("interrupted_by"):
            from .sweep.versus import not_converged
            ids = not_converged(tables[rule])
            extended[rule] = None  # (none to run again)
            longer = scenario.with_overrides(None, None, scenario.stop_time * args.extend, ())
            if ids:
                print(f"  {len(ids)} points not converged by {scenario.stop_time:g} s: run again to "
                      f"{longer.stop_time:g} s (--extend {args.extend:g}) into {where / 'extended'}")

            def keep(table, summary, rule=rule):
                extended[rule] = table
            if ids:
                summary = run_sweep(longer, axes, [points[i] for i in ids], where / "extended", workers=args.workers,
                                    scheduler=args.scheduler, batch_size=args.batch_size, retries=args.retries,
                                    timeout=args.timeout * args.extend, csv=args.csv, after=keep, subset=ids)
        fraction = summary["fraction_converged"]
        if summary.get("resumed"):
            print(f"{summary['resumed']} of {summary['points']} points were done already (resumed from {where})")
        print(f"{summary['done']} of {summary['points']} points in {summary['wall_time_s']:.1f} s: "
              + ", ".join(f"{n} {s}" for s, n in summary["statuses"].items())
              + (f"; {fraction:.1%} converged" if fraction is not None else ""))
        print(f"  results in {where}")
        if summary.get("interrupted_by"):
            from .signals import exit_status
            print(f"dipole-fmu: interrupted by {summary['interrupted_by']}; the points done are in {out} "
                  "(run the same command again to resume)", file=sys.stderr)
            return exit_status(summary["interrupted_by"])
    if args.versus:
        from .sweep.versus import compare, plot_comparison, write_comparison
        rows = compare(tables, extended if args.extend > 1 else None)
        write_comparison(out, rows)
        heading = next((a.name for a in axes if a.name.endswith(".theta0")), None)
        plot_comparison(out, tables, heading)
        print((out / "versus.md").read_text(), end="")
        print(f"  comparison in {out / 'versus.md'}, {out / 'versus.csv'}, {out / 'versus.png'}")
    return 0


def _export_ssp(args):
    from .packaging.backends import BuiltinFmus
    from .scenario import find_scenario, load_scenario
    from .scenario.ssp import export_ssp

    scenario = load_scenario(find_scenario(args.scenario), BuiltinFmus(args.fmu_dir), backend=args.backend,
                             fmi=args.fmi)
    print(f"wrote {export_ssp(scenario, args.output)}")
    return 0


def _compare(args):
    from .sim.reading import read_results
    from .testing.assertions import compare_with_reference, tolerance_problems

    problems = [f"--{p}" for p in tolerance_problems(args.rtol, args.atol)]
    if problems:
        raise UsageError("; ".join(problems))
    if args.figure is not None:
        check_figure_path(args.figure, "--figure")
    read = {}
    for path in (args.result, args.reference):
        try:
            read[path] = read_results(path)
        except FileNotFoundError:
            raise UsageError(f"{path}: no such result file") from None
        except (OSError, ValueError, StopIteration, IndexError, KeyError) as exc:
            raise UsageError(f"{path}: not a result file (a CSV with a header row, time first, or a Parquet folder): "
                             f"{type(exc).__name__}: {' '.join(str(exc).split())[:200]}") from None
    for path, read_back in read.items():
        if not len(read_back.time):
            raise UsageError(f"{path}: no rows (a result file with its header only)")
    result, reference = read[args.result], read[args.reference]
    try:
        comparison = compare_with_reference(result, reference, args.rtol, args.atol, method=args.method)
    except ValueError as exc:  # a column that holds no numbers
        raise UsageError(f"{args.result} or {args.reference}: {exc}") from None
    print(f"{'match' if comparison.ok else 'MISMATCH'}: {comparison.verdict}", flush=True)
    verdict = 0 if comparison.ok else 1
    name = comparison.variable
    if name is not None and name in result.columns and name in reference.columns:
        from .analysis.plots import plot_comparison_variable
        figure = args.figure or Path(args.result).parent / f"compare_{name.replace('.', '_')}.png"
        try:
            plot_comparison_variable(figure, name, result.time, result.columns[name], reference.time,
                                     reference.columns[name], comparison.verdict, comparison.first_time)
        except (OSError, ValueError) as exc:
            # the verdict stands (a mismatch stays exit 1); a match whose figure is lost is no success
            print(f"dipole-fmu: error: {figure}: the figure was not written: "
                  f"{getattr(exc, 'strerror', None) or exc}", file=sys.stderr)
            return verdict or 2
        print(f"  figure of {name} in {figure}")
    return verdict


def check_figure_path(path, option):
    """Refuse (UsageError) a figure path matplotlib cannot write: a directory, a missing folder, a
    suffix that is no image format it knows."""
    from matplotlib.figure import Figure
    formats = Figure().canvas.get_supported_filetypes()
    if path.is_dir():
        raise UsageError(f"{option} {path}: is a directory (give a file, e.g. {path / 'compare.png'})")
    suffix = path.suffix.lower().lstrip(".")
    if suffix not in formats:
        raise UsageError(f"{option} {path}: no image format {suffix!r} (one of: {', '.join(sorted(formats))})")
    if not path.parent.is_dir():
        raise UsageError(f"{option} {path}: the folder {path.parent} does not exist")


def _cross_check(args):
    from .packaging.backends import BuiltinFmus
    from .testing.crosscheck import check_folder, model_folders, write_tree

    if args.check:
        folders = [args.dir]
        if not (args.dir / f"{args.dir.name}_ref.csv").is_file():
            raise UsageError(f"{args.dir}: not a model folder of a cross-check tree (no {args.dir.name}_ref.csv)")
    else:
        if args.check_fmu:
            raise UsageError("--fmu: give it with --check (the FMU to check against one model folder)")
        write_tree(args.dir, BuiltinFmus(args.fmu_dir), args.backend or ("native", "python"), args.fmi or (2, 3),
                   report=print)
        from .packaging.platforms import HOST_PLATFORM
        here = set(HOST_PLATFORM.values())
        folders = [f for f in model_folders(args.dir) if f.parts[-4] in here]  # <platform>/<tool>/<version>/<model>
    failed = 0
    for folder in folders:
        problems, comparison = check_folder(folder, args.check_fmu)
        if problems:
            failed += 1
            print(f"FAILED {folder}: {'; '.join(problems)}")
        else:
            print(f"ok {folder}: {comparison.verdict}")
    print(f"{len(folders) - failed} of {len(folders)} model folders match their references"
          + ("" if args.check else " (this platform's; the others' binaries are not run here)"))
    return 1 if failed else 0


def _native_env(args):
    from .interop.native_host import native_environment

    env = native_environment(base={})
    for key in ("LD_PRELOAD", "PYTHONHOME"):
        print(f"export {key}={env[key]}")
    return 0


class OneLineParser(argparse.ArgumentParser):
    """argparse's parser, with a usage error in one line (and exit status 2), as every other error."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _number(kind, low, what, allow_inf=False):
    """An argparse type: ``kind`` (int or float) of at least ``low`` (``what`` says so in the error)."""
    def parse(text):
        try:
            value = kind(text)
        except (ValueError, OverflowError):
            raise argparse.ArgumentTypeError(f"{what}, got {text!r}") from None
        if kind is float and math.isnan(value) or value < low or (kind is float and math.isinf(value)
                                                                   and not allow_inf):
            raise argparse.ArgumentTypeError(f"{what}, got {text!r}")
        return value
    parse.__name__ = what
    return parse


#: the command line's numbers
POSITIVE_COUNT = _number(int, 1, "must be a whole number >= 1")
SEED = _number(int, 0, "must be a whole number >= 0")
RETRIES = _number(int, 0, "must be a whole number >= 0")
TIMEOUT = _number(float, 1e-9, "must be a number of seconds > 0, or inf for no limit", allow_inf=True)
EXTEND = _number(float, 1.0, "must be a finite number >= 1")


def make_parser():
    from . import __version__

    parser = OneLineParser(
        prog="dipole-fmu",
        description="Dipole-like vector field controllers and nonholonomic plants as FMI 2.0 and 3.0 FMUs.")
    from .packaging.backends import BACKENDS, FMUS_BY_NAME
    from .packaging.platforms import FMI3_PLATFORMS, PLATFORMS
    from .sweep.points import MAX_POINTS

    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")

    def backend_option(p, what):
        p.add_argument("--backend", choices=BACKENDS, default=None if what else "python",
                       help=what or "python: pythonfmu FMUs, embedding CPython (default); native: C, no Python "
                                    "inside (into <out>/native/)")
    def fmi_option(p, default):
        p.add_argument("--fmi", type=int, choices=[2, 3], default=default,
                       help="the FMI version of the built-in FMUs: 2 or 3 (FMI 3.0 FMUs go into <fmu dir>/fmi3/)"
                            + ("" if default else "; default: the scenario's simulation.fmi, else 2"))

    def fmu_options(p):
        p.add_argument("--fmu-dir", type=Path, default=DEFAULT_FMU_DIR,
                       help=f"where built-in FMUs are built and cached (default {DEFAULT_FMU_DIR})")
        p.add_argument("--allow-external-fmus", action="store_true",
                       help="for an SSP: also load FMUs that it names outside the archive (their native code runs)")
    sub = parser.add_subparsers(dest="command", required=True)
    b = sub.add_parser("build", help="build the FMUs (validated with fmpy; needs a C compiler for the status shim)")
    b.add_argument("--out", type=Path, default=DEFAULT_FMU_DIR, help=f"output directory (default {DEFAULT_FMU_DIR})")
    b.add_argument("--fmu", action="append", metavar="NAME",
                   help="build only this FMU (repeatable): " + ", ".join(FMUS_BY_NAME))
    backend_option(b, None)
    fmi_option(b, 2)
    b.add_argument("--platforms", nargs="+", choices=list(dict.fromkeys([*PLATFORMS, *FMI3_PLATFORMS])),
                   metavar="PLATFORM",
                   help="native: build for these platforms only (FMI 2.0: " + ", ".join(PLATFORMS) + "; FMI 3.0: "
                        + ", ".join(FMI3_PLATFORMS) + "); default: every platform whose toolchain is here (the "
                        "build says which it skipped and why)")
    b.set_defaults(func=_build)
    r = sub.add_parser("run", help="co-simulate a scenario (default: the paper's Fig. 3 unicycle run)")
    r.add_argument("scenario", nargs="?", help="scenario TOML or SSP file, or the name of a shipped one")
    r.add_argument("--master", metavar="NAME", help="override the scenario's master: gauss-seidel or jacobi "
                   "(checked against dipole_fmu.sim.master.MASTERS)")
    r.add_argument("--step", type=float, help="override the communication step (s)")
    r.add_argument("--stop-time", type=float, help="override the stop time (s)")
    r.add_argument("--output-interval", type=float, metavar="S",
                   help="record every n-th communication point (S a multiple of the step) and the last one; "
                        "the summary still sees every step")
    r.add_argument("--format", choices=["csv", "parquet"],
                   help="the result file: results.csv (default) or results.parquet (a folder of Parquet files, "
                        "one per block of rows; read either back with dipole_fmu.read_results)")
    r.add_argument("--set", action="append", metavar="COMPONENT.NAME=VALUE",
                   help="override a parameter or start value (repeatable)")
    r.add_argument("--out", type=Path, help="output directory (default out/<scenario name>)")
    r.add_argument("--reference", action="store_true",
                   help="integrate the continuous-time closed loop (solve_ivp), overlay it on the figures "
                        "and add the largest deviation from it to the summary")
    fmu_options(r)
    backend_option(r, "the backend of the built-in FMUs, instead of the scenario's simulation.backend "
                      "(python: pythonfmu; native: C, no Python inside)")
    fmi_option(r, None)
    r.set_defaults(func=_run)
    w = sub.add_parser("sweep", help="co-simulate a scenario over a grid or a sample of parameter and start values "
                                     "(Dask; results in Parquet, resumable)")
    w.add_argument("scenario", nargs="?", help="scenario TOML or SSP file, or the name of a shipped one")
    w.add_argument("--grid", action="append", metavar="COMPONENT.NAME=START:STOP:COUNT",
                   help="an axis (repeatable): COUNT values from START to STOP inclusive; over a full turn of an "
                        "angle (unit rad, STOP - START = 2 pi to 1e-4) the end is not repeated; a sweep has at most "
                        f"{MAX_POINTS:,} points")
    w.add_argument("--samples", type=POSITIVE_COUNT, metavar="N",
                   help=f"N points (at most {MAX_POINTS:,}) drawn uniformly within the grid's ranges instead of the grid")
    w.add_argument("--seed", type=SEED, default=0, help="the seed of --samples, a whole number >= 0 (default 0)")
    w.add_argument("--workers", type=POSITIVE_COUNT, metavar="N",
                   help="local Dask worker processes, a whole number >= 1 (default: one a core)")
    w.add_argument("--scheduler", metavar="ADDRESS",
                   help="an existing Dask scheduler (tcp://host:port, or its --scheduler-file) instead of local workers")
    w.add_argument("--out", type=Path, help="output directory (default out/sweep_<scenario name>); the same "
                                            "command into the same folder resumes")
    w.add_argument("--set", action="append", metavar="COMPONENT.NAME=VALUE",
                   help="a value for every point (repeatable)")
    w.add_argument("--step", type=float, help="override the communication step (s)")
    w.add_argument("--stop-time", type=float, help="override the stop time (s): each point's longest run")
    w.add_argument("--timeout", type=TIMEOUT, default=60.0, metavar="S",
                   help="a point's wall-time limit in seconds, > 0, or inf for none (default 60)")
    w.add_argument("--batch-size", type=POSITIVE_COUNT, metavar="N",
                   help="points a Dask task, a whole number >= 1 (default: up to 64, at least 4 tasks a worker)")
    w.add_argument("--retries", type=RETRIES, default=2, help="times a task is sent again after its worker died, "
                                                              "a whole number >= 0 (default 2)")
    w.add_argument("--csv", action="store_true", help="also write points.csv")
    w.add_argument("--versus", choices=["polar"],
                   help="also run the classical polar-coordinates law (Aicardi et al. 1995) over the same points "
                        "and write a side-by-side comparison (the same exact-heading rule for both)")
    w.add_argument("--extend", type=EXTEND, default=10.0, metavar="X",
                   help="with --versus: run the points that did not converge again with X times the stop time, "
                        "to tell the slower than the stop time from those that do not converge (default 10; "
                        "1: no second run)")
    fmu_options(w)
    backend_option(w, "the backend of the built-in FMUs (default: native where a C compiler is, else python)")
    fmi_option(w, None)
    w.set_defaults(func=_sweep)
    x = sub.add_parser("cross-check", help="write the FMI Cross-Check tree of the built FMUs (inputs, references, "
                                           "options) and check them; or check an FMU against one model folder")
    x.add_argument("dir", type=Path, help="the tree's folder (with --check: one model folder of a tree)")
    x.add_argument("--check", action="store_true", help="check only: DIR is a model folder, its FMU or --fmu is run "
                                                         "with its inputs and compared with its _ref.csv")
    x.add_argument("--fmu", type=Path, dest="check_fmu",
                   help="with --check: the FMU to check (default: the folder's own)")
    x.add_argument("--backend", choices=BACKENDS, action="append",
                   help="only this backend's FMUs (repeatable; default both)")
    x.add_argument("--fmi", type=int, choices=[2, 3], action="append",
                   help="only this FMI version's FMUs (repeatable; default both)")
    x.add_argument("--fmu-dir", type=Path, default=DEFAULT_FMU_DIR,
                   help=f"where built-in FMUs are built and cached (default {DEFAULT_FMU_DIR}); build the native ones "
                        "for every platform first (dipole-fmu build --backend native) to get their folders")
    x.set_defaults(func=_cross_check)
    c = sub.add_parser("compare", help="compare a result with a reference result: exit 0 if it matches, 1 if "
                                       "not, with a one-line verdict and a figure of the variable that fails first")
    c.add_argument("result", type=Path, help="results.csv (or results.parquet) of a run")
    c.add_argument("reference", type=Path, help="the reference result (CSV with time first, e.g. an FMI Cross-Check "
                                                "<Model>_ref.csv, or a Parquet folder)")
    c.add_argument("--rtol", type=float, default=1e-9, help="relative tolerance (default 1e-9)")
    c.add_argument("--atol", type=float, default=1e-12, help="absolute tolerance (default 1e-12)")
    c.add_argument("--method", choices=["pointwise", "band"], default="pointwise",
                   help="pointwise: |result - reference| <= atol + rtol |reference| at every reference time (the "
                        "default); band: fmpy's validate_result band around the reference")
    c.add_argument("--figure", type=Path, help="where the figure goes (default: compare_<variable>.png beside RESULT)")
    c.set_defaults(func=_compare)
    e = sub.add_parser("export-ssp", help="write a scenario as an SSP 1.0 archive (SystemStructure.ssd + FMUs)")
    e.add_argument("scenario", help="scenario TOML file, or the name of a shipped one")
    e.add_argument("-o", "--output", type=Path, required=True, help="the .ssp file to write")
    e.add_argument("--fmu-dir", type=Path, default=DEFAULT_FMU_DIR, help="where built-in FMUs are built")
    backend_option(e, "the backend of the FMUs put into the archive, instead of the scenario's")
    fmi_option(e, None)
    e.set_defaults(func=_export_ssp)
    n = sub.add_parser("native-env", help="print the environment a non-Python FMI host needs for our FMUs")
    n.set_defaults(func=_native_env)
    return parser


def _failure(args):
    """Run the command; every failure the user can cause becomes one line and an exit status
    (:mod:`dipole_fmu.errors`: each error class carries its exit code)."""
    from .packaging.backends import FMUS_BY_NAME

    try:
        unknown = [n for n in getattr(args, "fmu", None) or () if n not in FMUS_BY_NAME]
        if unknown:
            raise UsageError(f"--fmu: unknown FMU {unknown[0]!r}; choose from {', '.join(FMUS_BY_NAME)}")
        return args.func(args), None
    except DipoleError as exc:
        return exc.exit_code, exc.cli_message()
    except KeyboardInterrupt:
        return 130, ""
    except OSError as exc:  # output paths: an existing file where a folder is wanted, no permission...
        where = f"{exc.filename}: " if exc.filename else ""
        return 2, f"error: {where}{exc.strerror or exc}"
    except Exception as exc:  # last resort: one line, never a bare traceback
        return 1, f"internal error: {type(exc).__name__}: {' '.join(str(exc).split())}"


def main(argv=None):
    """Entry point of the ``dipole-fmu`` console script; returns the exit status."""
    import signal
    from .signals import on_signals
    parser = make_parser()
    args = parser.parse_args(argv)
    interrupted = []

    def on_sigint(name):  # as Python's own handler, but remembered: a KeyboardInterrupt
        interrupted.append(name)  # raised inside an FMU's embedded Python comes back as an error
        raise KeyboardInterrupt

    with on_signals(on_sigint, (signal.SIGINT,)):
        code, message = _failure(args)
    if interrupted and code != 130:  # Ctrl-C outside a run (a run stops by itself, with 130)
        code, message = 130, ""
    if code == 130 and message == "":
        message = ("interrupted outside the run (an FMU being built is discarded: FMUs are built in a "
                   "temporary folder and moved into place; results written so far are complete)")
    if message:
        print(f"dipole-fmu: {one_line(message)}", file=sys.stderr)
    return code


def one_line(text):
    """A message on one line: a control character (a newline in a component name) as its escape."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in str(text))


def exit_without_finalization(code):
    """Flush and leave the process without interpreter finalization.

    Processes that loaded several pythonfmu 0.7.0 binaries now and then abort at exit
    ("corrupted double-linked list", seen in about 1 of 10 runs under test load), after all
    work is done. Every result file is closed before this is called.
    """
    for module in ("dipole_fmu.scenario.ssp", "dipole_fmu.sim.loaded"):  # atexit does not run after os._exit
        if module in sys.modules:
            sys.modules[module].remove_extractions()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def console_main():
    """The ``dipole-fmu`` console script: :func:`main`, then exit without finalization."""
    exit_without_finalization(main())


if __name__ == "__main__":
    console_main()
