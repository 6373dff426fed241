"""One co-simulation for a test: a scenario (a file, a shipped name or a dict) run into a folder,
its every recorded row read back as arrays (:class:`CosimResult`)."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass
class CosimResult:
    """A finished run: ``time`` and ``columns`` (``"component.variable"`` -> array, every recorded
    row), the run's ``summary`` (as ``summary.json``), its ``scenario`` and ``out_dir``."""

    time: np.ndarray
    columns: dict
    summary: dict
    scenario: object
    out_dir: Path

    def __getitem__(self, name):
        try:
            return self.columns[name]
        except KeyError:
            raise KeyError(f"{name!r} was not recorded; the result has: {', '.join(self.columns)}") from None

    @property
    def final(self):
        """The last recorded value of each column."""
        return {name: float(values[-1]) for name, values in self.columns.items()}


def run_cosim(scenario, fmu_dir, out_dir, backend=None, fmi=None, master=None, step=None, stop_time=None, sets=None):
    """Co-simulate ``scenario`` and return its :class:`CosimResult`.

    Parameters
    ----------
    scenario : path-like, str or dict
        A scenario file, the name of a shipped scenario, or the scenario's TOML structure as a dict.
    fmu_dir : path-like
        Where the built-in FMUs are built and cached.
    out_dir : path-like
        Where the run writes its results and summary.
    backend, fmi : str, int or None
        The built-in FMUs' backend (``"python"``, ``"native"``) and FMI version (2, 3), instead of
        the scenario's.
    master, step, stop_time : optional overrides
    sets : dict or None
        ``{"component.variable": value}``, as ``run --set``.

    A run that fails (an FMU error) raises :class:`~dipole_fmu.sim.master.MasterError`, its rows
    written to ``out_dir``.
    """
    from ..packaging.backends import BuiltinFmus
    from ..runner import run_scenario
    from ..scenario.loader import find_scenario, load_scenario, scenario_from_dict
    from ..sim.reading import read_results
    from ..sim.results import RESULT_NAMES

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    fmus = BuiltinFmus(fmu_dir)
    if isinstance(scenario, dict):  # errors name the dict as <out_dir>/scenario.toml
        loaded = scenario_from_dict(scenario, out_dir / "scenario.toml", fmus, False, backend, fmi)
    else:
        loaded = load_scenario(find_scenario(str(scenario)), fmus, check_parameters=False, backend=backend, fmi=fmi)
    pairs = [f"{name}={value!r}" for name, value in (sets or {}).items()]
    loaded = loaded.with_overrides(master, step, stop_time, pairs)
    result = run_scenario(loaded, out_dir)
    read = read_results(out_dir / RESULT_NAMES[loaded.output_format])
    return CosimResult(np.asarray(read.time), {k: np.asarray(v) for k, v in read.columns.items()}, result.summary,
                       loaded, out_dir)
