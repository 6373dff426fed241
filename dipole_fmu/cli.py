"""Command line: ``dipole-fmu build``.

Every failure the user can cause ends in one line on stderr and a non-zero exit status.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

DEFAULT_FMU_DIR = Path("out") / "fmus"


class UsageError(Exception):
    """A problem with the user's input; printed as one line, exit status 2."""


def _build(args):
    from .fmi.build import build_all

    for path in build_all(args.out, args.fmu or None):
        print(f"built {path}")
    return 0


def make_parser():
    parser = argparse.ArgumentParser(
        prog="dipole-fmu",
        description="Dipole-like vector field controllers and nonholonomic plants as FMI 2.0 FMUs.")
    sub = parser.add_subparsers(dest="command", required=True)
    b = sub.add_parser("build", help="build the four FMUs (validated with fmpy)")
    b.add_argument("--out", type=Path, default=DEFAULT_FMU_DIR, help=f"output directory (default {DEFAULT_FMU_DIR})")
    b.add_argument("--fmu", action="append", metavar="NAME",
                   help="build only this FMU (repeatable): DipoleUnicycleController, UnicyclePlant, "
                        "DipoleBrockettController, BrockettPlant")
    b.set_defaults(func=_build)
    return parser


def main(argv=None):
    """Entry point of the ``dipole-fmu`` console script; returns the exit status."""
    parser = make_parser()
    args = parser.parse_args(argv)
    from .fmi.build import BuildError, FMUS_BY_NAME

    try:
        if getattr(args, "fmu", None):
            unknown = [n for n in args.fmu if n not in FMUS_BY_NAME]
            if unknown:
                raise UsageError(f"--fmu: unknown FMU {unknown[0]!r}; choose from {', '.join(FMUS_BY_NAME)}")
        return args.func(args)
    except UsageError as exc:
        print(f"dipole-fmu: error: {exc}", file=sys.stderr)
        return 2
    except BuildError as exc:
        print(f"dipole-fmu: build error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
