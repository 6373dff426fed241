"""Command line: the parser of ``dipole-fmu build``, ``run``, ``sweep``, ``cross-check``, ``compare``,
``export-ssp``, ``linearize``, ``native-env`` and ``list`` (what each does is :mod:`.commands`'), and the entry point.

Every failure the user can cause ends in one line on stderr and a non-zero exit status
(:mod:`.errors`).
"""
from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path

from .commands import (DEFAULT_FMU_DIR, build_command, compare_command, cross_check_command, export_ssp_command,
                       linearize_command, list_command, native_env_command, one_line, run_command, say, sweep_command)
from .errors import DipoleError, UsageError


class OneLineParser(argparse.ArgumentParser):
    """argparse's parser, with a usage error in one line (and exit status 2), as every other error, and
    negative numbers as values (``--at -0.8,0.6,2.2``)."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")

    def _parse_optional(self, arg_string):
        # a negative number, or comma-separated numbers starting with one, is a value, never an option:
        # --at -0.8,0.6,2.2 (argparse's own test takes -1 and -.5 only)
        if arg_string.startswith("-") and _is_number(arg_string.split(",", 1)[0]):
            return None
        return super()._parse_optional(arg_string)


def _is_number(text):
    try:
        float(text)
    except ValueError:
        return False
    return True


def _number(kind, low, what, allow_inf=False, above=False):
    """An argparse type: ``kind`` (int or float) of at least ``low`` (``above``: more than ``low``;
    ``what`` says so in the error)."""
    def parse(text):
        try:
            value = kind(text)
        except (ValueError, OverflowError):
            raise argparse.ArgumentTypeError(f"{what}, got {text!r}") from None
        if kind is float and math.isnan(value) or value < low or (above and value == low) or (
                kind is float and math.isinf(value) and not allow_inf):
            raise argparse.ArgumentTypeError(f"{what}, got {text!r}")
        return value
    parse.__name__ = what
    return parse


#: the command line's numbers
POSITIVE_COUNT = _number(int, 1, "must be a whole number >= 1")
SEED = _number(int, 0, "must be a whole number >= 0")
RETRIES = _number(int, 0, "must be a whole number >= 0")
TIMEOUT = _number(float, 0.0, "must be a number of seconds > 0, or inf for no limit", allow_inf=True, above=True)
EXTEND = _number(float, 1.0, "must be a finite number >= 1")


def _state(text):
    """An argparse type: comma-separated finite numbers."""
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be comma-separated numbers, got {text!r}") from None
    if not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"must be finite numbers, got {text!r}")
    return values


def make_parser():
    from . import __version__

    parser = OneLineParser(
        prog="dipole-fmu",
        description="Dipole-like vector field controllers and nonholonomic plants as FMI 2.0 and 3.0 FMUs.")
    from .packaging.backends import BACKENDS, DEFAULT_BACKEND, FMUS_BY_NAME
    from .packaging.platforms import FMI3_PLATFORMS, PLATFORMS
    from .sweep.points import MAX_POINTS

    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")

    def backend_option(p, what):
        p.add_argument("--backend", choices=BACKENDS, default=None if what else DEFAULT_BACKEND,
                       help=what or "native: C, no Python inside (default; into <out>/native/); python: pythonfmu "
                                    "FMUs, embedding CPython")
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
    b.add_argument("--force", action="store_true", help="build even the FMUs that are up to date")
    b.set_defaults(func=build_command)
    r = sub.add_parser("run", help="co-simulate a scenario (default: the paper's Fig. 3 unicycle run)")
    r.add_argument("scenario", nargs="?", help="scenario TOML or SSP file, or the name of a shipped one")
    r.add_argument("--master", metavar="NAME", help="override the scenario's master: gauss-seidel, jacobi or "
                   "continuous (Model Exchange FMUs under an adaptive integrator; native FMUs only) "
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
    r.add_argument("--no-figures", action="store_true", help="write no figures (results and summary only)")
    r.add_argument("--reference", action="store_true",
                   help="integrate the continuous-time closed loop (solve_ivp), overlay it on the figures "
                        "and add the largest deviation from it to the summary")
    fmu_options(r)
    backend_option(r, "the backend of the built-in FMUs, instead of the scenario's simulation.backend "
                      "(python: pythonfmu; native: C, no Python inside)")
    fmi_option(r, None)
    r.set_defaults(func=run_command)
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
    w.add_argument("--extend", type=EXTEND, metavar="X",
                   help="with --versus only: run the points that did not converge again with X times the stop time, "
                        "to tell the slower than the stop time from those that do not converge (default 10; "
                        "1: no second run)")
    fmu_options(w)
    backend_option(w, "the backend of the built-in FMUs, instead of the scenario's simulation.backend "
                      f"(default {DEFAULT_BACKEND})")
    fmi_option(w, None)
    w.set_defaults(func=sweep_command)
    x = sub.add_parser("cross-check", help="write the FMI Cross-Check tree of the built FMUs (inputs, references, "
                                           "options) and check them; or check an FMU against one model folder")
    x.add_argument("dir", type=Path, help="the tree's folder (with --check: one model folder of a tree)")
    x.add_argument("--check", action="store_true", help="check only: DIR is a model folder, its FMU or --fmu is run "
                                                         "with its inputs and compared with its _ref.csv")
    x.add_argument("--fmu", type=Path, dest="check_fmu",
                   help="with --check: the FMU to check (default: the folder's own)")
    x.add_argument("--backend", choices=BACKENDS, action="append",
                   help=f"this backend's FMUs (repeatable: --backend native --backend python for both; default "
                        f"{DEFAULT_BACKEND})")
    x.add_argument("--fmi", type=int, choices=[2, 3], action="append",
                   help="only this FMI version's FMUs (repeatable; default both)")
    x.add_argument("--fmu-dir", type=Path, default=DEFAULT_FMU_DIR,
                   help=f"where built-in FMUs are built and cached (default {DEFAULT_FMU_DIR}); build the native ones "
                        "for every platform first (dipole-fmu build --backend native) to get their folders")
    x.set_defaults(func=cross_check_command)
    c = sub.add_parser("compare", help="compare a result with a reference result: exit 0 if it matches, 1 if "
                                       "not, with a one-line verdict and a figure of the variable that fails first")
    c.add_argument("result", type=Path, help="results.csv (or results.parquet) of a run")
    c.add_argument("reference", type=Path, help="the reference result (CSV with a time column first, e.g. an FMI Cross-Check "
                                                "<Model>_ref.csv, or a Parquet folder)")
    c.add_argument("--rtol", type=float, default=None, help="relative tolerance (default 1e-9, the testing API's)")
    c.add_argument("--atol", type=float, default=None, help="absolute tolerance (default 1e-12, the testing API's)")
    c.add_argument("--method", choices=["pointwise", "band"], default="pointwise",
                   help="pointwise: abs(result - reference) <= atol + rtol abs(reference) at every reference time (the "
                        "default); band: fmpy's validate_result band around the reference")
    c.add_argument("--figure", type=Path, help="where the figure goes (default: compare_<variable>.png beside RESULT)")
    c.set_defaults(func=compare_command)
    e = sub.add_parser("export-ssp", help="write a scenario as an SSP 1.0 archive (SystemStructure.ssd + FMUs)")
    e.add_argument("scenario", help="scenario TOML file, or the name of a shipped one")
    e.add_argument("-o", "--output", type=Path, required=True, help="the .ssp file to write")
    e.add_argument("--fmu-dir", type=Path, default=DEFAULT_FMU_DIR, help="where built-in FMUs are built")
    backend_option(e, "the backend of the FMUs put into the archive, instead of the scenario's")
    fmi_option(e, None)
    e.set_defaults(func=export_ssp_command)
    lin = sub.add_parser("linearize", help="the closed loop's Jacobian at a state, from the native FMUs' directional "
                         "derivatives beside the symbolic one (at the goal, where none exists: the convergence rates)")
    lin.add_argument("scenario", help="a shipped scenario's name or a scenario file")
    lin.add_argument("--at", type=_state, required=True, metavar="Q1,Q2,Q3",
                     help="the plant's state, comma-separated (x,y,theta or x1,x2,x3)")
    lin.add_argument("--loop", metavar="CONTROLLER", help="the loop's controller component, if the scenario has several")
    lin.add_argument("--fmu-dir", type=Path, default=DEFAULT_FMU_DIR,
                     help=f"where built-in FMUs are built and cached (default {DEFAULT_FMU_DIR})")
    fmi_option(lin, 2)
    lin.set_defaults(func=linearize_command)
    n = sub.add_parser("native-env", help="print the environment a non-Python FMI host needs for our FMUs")
    n.set_defaults(func=native_env_command)
    ls = sub.add_parser("list", help="list the shipped scenarios and the built-in models")
    ls.set_defaults(func=list_command)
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
        say(one_line(message))  # (one write with its newline)
    return code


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


class _ClosedPipeTolerant:
    """stdout that goes quiet once its reader is gone (``dipole-fmu run | head -1``): the command goes
    on and ends with its own status, what it prints after that goes nowhere."""

    def __init__(self, stream):
        self._stream, self.closed_pipe = stream, False

    def write(self, text):
        if not self.closed_pipe:
            try:
                return self._stream.write(text)
            except BrokenPipeError:
                self._close()
        return len(text)

    def flush(self):
        if not self.closed_pipe:
            try:
                self._stream.flush()
            except BrokenPipeError:
                self._close()

    def _close(self):
        self.closed_pipe = True
        try:  # no later flush of the dead pipe (Python's own at exit would say "Broken pipe")
            os.dup2(os.open(os.devnull, os.O_WRONLY), self._stream.fileno())
        except (OSError, ValueError):
            pass

    def __getattr__(self, name):
        return getattr(self._stream, name)


def _reopen_closed_streams():
    """A standard stream closed when the command starts (``dipole-fmu list >&-``) becomes /dev/null,
    as a reader gone (:class:`_ClosedPipeTolerant`): the command does its work, what it prints goes
    nowhere, and no file it opens (a result file) takes the free descriptor that C code (an FMU's
    printf) would write to."""
    for fd, name, flags in ((0, "stdin", os.O_RDONLY), (1, "stdout", os.O_WRONLY), (2, "stderr", os.O_WRONLY)):
        try:
            os.fstat(fd)
        except OSError:
            null = os.open(os.devnull, flags)  # (the lowest free descriptor: fd itself, those below are open)
            if null != fd:
                os.dup2(null, fd)
                os.close(null)
            setattr(sys, name, open(fd, "r" if fd == 0 else "w", encoding="utf-8", closefd=False))


def console_main():
    """The ``dipole-fmu`` console script: :func:`main`, then exit without finalization."""
    _reopen_closed_streams()
    sys.stdout = _ClosedPipeTolerant(sys.stdout)
    exit_without_finalization(main())


if __name__ == "__main__":
    console_main()
