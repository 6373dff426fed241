"""The reference trajectory of every shipped scenario, beside it (``scenarios/<name>_ref.csv``).

Each is the scenario's run with the native FMI 2.0 FMUs (the compiled loop), decimated to at most
:data:`MAX_BYTES` (every n-th recorded point and the last). The test suite runs every scenario again
and compares with it pointwise (:func:`~dipole_fmu.testing.assertions.compare_with_reference`), so
that a change of behaviour shows as the variable and the first time it differs. After a deliberate
change of the laws, write them anew::

    python -m dipole_fmu.testing.references
"""
from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np

MAX_BYTES = 200_000
RTOL, ATOL = 1e-12, 1e-12


def reference_path(scenario_path):
    """``<scenario>_ref.csv`` beside a scenario file."""
    scenario_path = Path(scenario_path)
    return scenario_path.with_name(f"{scenario_path.stem}_ref.csv")


def write_reference(scenario_path, fmu_dir):
    """Run a scenario (native FMI 2.0 FMUs) and write its reference beside it; returns the path."""
    from .crosscheck import decimated
    from .run import run_cosim
    with tempfile.TemporaryDirectory(prefix="dipole_fmu_ref_") as tmp:
        result = run_cosim(scenario_path, fmu_dir, Path(tmp) / "run", backend="native", fmi=2)
    names = list(result.columns)
    text, _ = decimated(names, result.time, np.column_stack([result.columns[n] for n in names]), MAX_BYTES)
    target = reference_path(scenario_path)
    target.write_text(text)
    return target


def main(argv=None):
    from ..scenario.loader import SCENARIO_DIR
    fmu_dir = Path(argv[0]) if argv else Path("out") / "fmus"
    for path in sorted(SCENARIO_DIR.glob("*.toml")):
        print(f"wrote {write_reference(path, fmu_dir)}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
