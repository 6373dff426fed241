"""What each command of the command line does (:mod:`.cli` parses the arguments): build the FMUs, run a
scenario, sweep one, cross-check, compare results, export an SSP, print the native host's environment.
Each returns the command's exit status; a failure raises one of :mod:`.errors`."""
from __future__ import annotations

import os
import sys
import time
from pathlib import Path

from .errors import UsageError

DEFAULT_FMU_DIR = Path("out") / "fmus"


def one_line(text):
    """A message on one line: a control character (a newline in a component name) as its escape."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in str(text))


def say(line):
    """A line about what the command does besides its work (a first use's build), on stderr: one
    write with its newline (stderr writes through, and ``print`` writes the newline apart: an
    interrupt between the two left the line open)."""
    sys.stderr.write(f"dipole-fmu: {line}\n")


def build_command(args):
    from .packaging.backends import backend_dir, build_all

    from .packaging.platforms import PLATFORMS_BY_FMI

    if args.platforms and args.backend != "native":
        raise UsageError("--platforms: only the native backend builds for other platforms (add --backend native)")
    known = PLATFORMS_BY_FMI[args.fmi]
    for name in args.platforms or ():
        if name not in known:
            raise UsageError(f"--platforms: {name} is no FMI {args.fmi}.0 platform; choose from {', '.join(known)}")
    started = time.perf_counter()
    lines = []

    def report(line):
        lines.append(line)
        if not line.startswith("up to date"):
            print(line)
    written = build_all(args.out, args.fmu or None, args.backend, args.platforms, report=report, fmi=args.fmi,
                        force=args.force)
    fresh = sum(line.startswith("up to date") for line in lines)
    if not written:
        print(f"up to date: {fresh} {args.backend} FMI {args.fmi}.0 FMU{'s' if fresh != 1 else ''} in "
              f"{backend_dir(args.out, args.backend, args.fmi)} (--force rebuilds them)")
    else:
        print(f"built {len(written)} FMU{'s' if len(written) != 1 else ''} in {time.perf_counter() - started:.1f} s"
              + (f"; {fresh} up to date" if fresh else ""))
    return 0


def _print_summary(summary, out):
    print(f"{summary['scenario']}: {summary['status']} at t = {summary['end_time']:.6g} s "
          f"({summary['steps']} steps of {summary['step']:g} s, {summary['master']}, "
          f"{summary['wall_time_s']:.2f} s wall)")
    goal = summary.get("goal")
    if goal:
        heading = ""
        if goal["heading_error"] is not None:
            heading = f", heading error {goal['heading_error']:.3g} rad ({goal['nearest_heading']} heading)"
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


def run_command(args):
    from .sim.system import SystemDefinitionError
    from .packaging.backends import BuiltinFmus
    from .runner import run_scenario
    from .scenario import DEFAULT_SCENARIO, find_scenario, load_scenario

    path = find_scenario(args.scenario or DEFAULT_SCENARIO)
    scenario = load_scenario(path, BuiltinFmus(args.fmu_dir, report=say), check_parameters=False,  # checked with the overrides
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
        result = run_scenario(scenario, out, reference=args.reference, after=None if args.no_figures else figures)
    except SystemDefinitionError as exc:  # an algebraic loop, found when the FMUs are instantiated
        raise UsageError(f"{path}: {exc}") from None
    summary = result.summary
    _print_summary(summary, out)
    goal = summary.get("goal")
    if summary["status"] == "interrupted":
        from .signals import exit_status
        print(f"dipole-fmu: {summary['message']}; results up to then are in {out}", file=sys.stderr)
        return exit_status(summary.get("interrupted_by", "SIGINT"))
    if summary["status"] == "stalled":
        print(f"dipole-fmu: {summary['message']}; goal not reached", file=sys.stderr)
        return 3
    if goal is not None and not goal["reached"]:
        print(f"dipole-fmu: goal not reached within {scenario.stop_time:g} s", file=sys.stderr)
        return 3
    return 0


def sweep_command(args):
    from .packaging.backends import BuiltinFmus
    from .scenario import DEFAULT_SCENARIO, find_scenario, load_scenario
    from .sweep.cluster import SweepWorkers
    from .sweep.execute import run_sweep, scenario_axes
    from .sweep.points import sweep_points

    if args.extend is not None and not args.versus:
        raise UsageError("--extend: only with --versus (it runs the points of the comparison that did not converge "
                         "again, for longer)")
    backend = args.backend  # (None: the scenario's simulation.backend, native by default)
    path = find_scenario(args.scenario or DEFAULT_SCENARIO)
    fmus = BuiltinFmus(args.fmu_dir, report=say)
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
    longer = {}  # (--versus: each rule's longer run, refused before any point where it makes no time grid)
    if args.versus:
        from .sweep.versus import EXTENDED, extended_scenario
        extend = EXTENDED if args.extend is None else args.extend
        if extend > 1:
            longer = {rule: extended_scenario(scenario, extend) for rule, (_, scenario) in runs.items()}
    first = next(iter(runs.values()))[1]
    out = args.out or Path("out") / f"sweep_{first.name if not args.versus else path.stem + '_versus_polar'}"
    tables, extended = {}, {}
    # every sweep of the command (--versus: each rule's, and its extended pass) on one cluster
    with SweepWorkers(args.workers, args.scheduler, args.retries) as on:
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
            print(f"sweep of {scenario.name}{label}: {len(points)} points on {host}, backend {scenario.backend}, "
                  f"into {where}")

            def figures(table, summary, scenario=scenario, axes=axes, where=where):
                try:
                    from .analysis.sweep_plots import plot_sweep
                    plot_sweep(where, scenario, axes, table)
                except Exception as exc:  # the table and summary are on disk; say why figures are missing
                    print(f"dipole-fmu: warning: figures not written: {type(exc).__name__}: {exc}", file=sys.stderr)
                tables[rule] = table
            summary = run_sweep(scenario, axes, points, where, batch_size=args.batch_size, timeout=args.timeout,
                                samples=args.samples, seed=args.seed, csv=args.csv, after=figures, on=on)
            if rule in longer and rule in tables and not summary.get("interrupted_by"):
                from .sweep.versus import not_converged
                ids = not_converged(tables[rule])
                extended[rule] = None  # (none to run again)
                if ids:
                    print(f"  {len(ids)} points not converged by {scenario.stop_time:g} s: run again to "
                          f"{longer[rule].stop_time:g} s (--extend {extend:g}) into {where / 'extended'}")

                def keep(table, summary, rule=rule):
                    extended[rule] = table
                if ids:
                    summary = run_sweep(longer[rule], axes, [points[i] for i in ids], where / "extended",
                                        batch_size=args.batch_size, timeout=args.timeout * extend, csv=args.csv,
                                        after=keep, subset=ids, on=on)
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
        rows = compare(tables, extended if longer else None)
        write_comparison(out, rows)
        heading = next((a.name for a in axes if a.name.endswith(".theta0")), None)
        plot_comparison(out, tables, heading, f"{path.stem}: the same {len(points)} initial states under each rule "
                        f"(stop at {scenario.stop_time:g} s)")
        print((out / "versus.md").read_text(), end="")
        print(f"  comparison in {out / 'versus.md'}, {out / 'versus.csv'}, {out / 'versus.png'}")
    return 0


def export_ssp_command(args):
    from .packaging.backends import BuiltinFmus
    from .scenario import find_scenario, load_scenario
    from .scenario.ssp_export import export_ssp

    scenario = load_scenario(find_scenario(args.scenario), BuiltinFmus(args.fmu_dir, report=say), backend=args.backend,
                             fmi=args.fmi)
    print(f"wrote {export_ssp(scenario, args.output)}")
    return 0


def compare_command(args):
    from .sim.reading import read_results, time_problem
    from .testing.assertions import ATOL, RTOL, compare_with_reference, tolerance_problems

    args.rtol = RTOL if args.rtol is None else args.rtol
    args.atol = ATOL if args.atol is None else args.atol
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
        problem = time_problem(read_back.time)
        if problem:
            raise UsageError(f"{path}: its rows cannot be aligned by time: {problem}")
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
            _, clipped = plot_comparison_variable(figure, name, result.time, result.columns[name], reference.time,
                                                  reference.columns[name], comparison.verdict, comparison.first_time,
                                                  args.rtol if args.method == "pointwise" else None, args.atol)
        except OSError as exc:
            # the verdict stands (a mismatch stays exit 1); a match whose figure could not be written is no success
            print(f"dipole-fmu: error: {figure}: the figure was not written: {exc.strerror or exc}", file=sys.stderr)
            return verdict or 2
        except Exception as exc:  # what matplotlib cannot draw: the verdict is the command's, the figure is skipped
            print(f"dipole-fmu: warning: {figure}: no figure (matplotlib cannot draw these values: "
                  f"{type(exc).__name__}: {' '.join(str(exc).split())[:200]})", file=sys.stderr)
            return verdict
        if clipped:
            from .analysis.plots import CLIP
            print(f"dipole-fmu: warning: {figure}: {clipped} value{'s' * (clipped > 1)} beyond +-{CLIP:g} drawn at "
                  f"+-{CLIP:g}", file=sys.stderr)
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


def cross_check_command(args):
    from .packaging.backends import DEFAULT_BACKEND, BuiltinFmus
    from .testing.crosscheck import check_folder, model_folders, write_tree

    if args.check:
        folders = [args.dir]
        if not (args.dir / f"{args.dir.name}_ref.csv").is_file():
            raise UsageError(f"{args.dir}: not a model folder of a cross-check tree (no {args.dir.name}_ref.csv)")
    else:
        if args.check_fmu:
            raise UsageError("--fmu: give it with --check (the FMU to check against one model folder)")
        write_tree(args.dir, BuiltinFmus(args.fmu_dir, report=say), args.backend or (DEFAULT_BACKEND,), args.fmi or (2, 3),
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


def list_command(args):
    """The shipped scenarios (name, description) and the built-in models (role, inputs, outputs); a
    scenario file that ``run`` would refuse is one line on stderr (exit status 2), the others listed."""
    from .errors import ScenarioError
    from .fmu.models import MODELS
    from .scenario import SCENARIO_DIR
    from .scenario.loader import description_of, read_scenario_file
    print("scenarios (dipole-fmu run NAME):")
    bad = 0
    for path in sorted(SCENARIO_DIR.glob("*.toml")):
        try:
            description = description_of(str(path), read_scenario_file(path))
        except ScenarioError as exc:
            bad += 1
            print(f"dipole-fmu: {one_line(exc.cli_message())}", file=sys.stderr)
            continue
        print(f"  {one_line(path.stem):24} {one_line(description)}")
    print("models (the built-in FMUs, a scenario's components.NAME.fmu):")
    for name, model in MODELS.items():
        inputs = [v.name for v in model.interface if v.causality == "input"]
        outputs = [v.name for v in model.interface if v.causality == "output"]
        built = "" if model.built_by_default else " (the tests' own: built when named)"
        print(f"  {name:26} {model.role:10} inputs {', '.join(inputs) or '-'}; outputs {', '.join(outputs)}{built}")
    return 2 if bad else 0


def native_env_command(args):
    from .interop.native_host import native_environment

    env = native_environment(base={})
    for key in ("LD_PRELOAD", "PYTHONHOME"):
        print(f"export {key}={env[key]}")
    return 0
def linearize_command(args):
    import dataclasses
    import tempfile

    from .analysis.linearization import BESIDE, FIT_HIGH, FIT_LOW, NotDifferentiable, convergence_rates, linearize
    from .packaging.backends import BuiltinFmus
    from .runner import run_scenario
    from .scenario import find_scenario, load_scenario

    path = find_scenario(args.scenario)
    scenario = load_scenario(path, BuiltinFmus(args.fmu_dir, report=say), backend="native", fmi=args.fmi).resolved()
    try:
        result = linearize(scenario, args.at, args.loop)
    except NotDifferentiable as exc:
        print(f"no Jacobian at {tuple(args.at)}: {exc}. The laws are not differentiable at the goal, as Brockett's "
              "condition demands of any feedback that stabilizes a nonholonomic system (the paper's reference [1]).")
        # the run to the stop time (its goal test off: the decay is fitted down to 1e-7)
        run = dataclasses.replace(scenario, master="continuous", stop=None)
        with tempfile.TemporaryDirectory(prefix="dipole_fmu_linearize_") as tmp:
            ran = run_scenario(run, tmp)
        print(f"instead, the decay measured along {path.stem} from its start (continuous master, to "
              f"t = {ran.summary['end_time']:.6g} s):")
        for rate in convergence_rates(ran.t, ran.data, exc.loop):
            print(f"  {rate.name} ~ exp(-{rate.rate:.4g} t)  (fitted where it is in [{FIT_LOW:g}, {FIT_HIGH:g}] "
                  f"and r <= {FIT_HIGH:g}: t = {rate.start:.4g} .. {rate.end:.4g} s)")
        return 0
    names = [c.split(".", 1)[1] for c in result.states]
    print(f"closed loop {', '.join(result.states)} at {result.state}, branch {result.branch} ({result.branch_name}):")
    width = max(len(n) for n in names)
    print(" " * (width + 9) + "".join(f"{'d/d' + n:>16}" for n in names))
    for name, row in zip(names, result.fmu):
        print(f"  d{name}/dt".ljust(width + 9) + "".join(f"{v:16.9g}" for v in row))
    if result.across:
        other = {}
        for column, branch in result.across:
            other.setdefault(branch, []).append(column)
        beside = "; ".join(f"{b} a step beside it along {', '.join(c)}" for b, c in other.items())
        print(f"the state lies on a switching surface: branch {result.branch_name} here, {beside} (a step of "
              f"{BESIDE:g}, relative); this Jacobian is the {result.branch_name} side's")
    print(f"eigenvalues: {', '.join(f'{v:.6g}' for v in result.eigenvalues)}")
    print(f"from the FMUs' directional derivatives; the library's symbolic Jacobian differs by "
          f"{result.difference:.3g} (relative, Frobenius)")
    return 0
