"""The main job's run (dipole_fmu.runner): what it leaves behind whatever ends the run."""
import json

import pytest

from dipole_fmu.packaging.backends import BuiltinFmus
from dipole_fmu.runner import run_scenario
from dipole_fmu.scenario import SCENARIO_DIR, load_scenario


def test_a_run_that_ends_in_a_defect_leaves_a_final_summary(fmu_dir, tmp_path, monkeypatch):
    # before, an exception no master raises on purpose (a defect: the continuous master's crash of
    # issue 38) left summary.json saying "running" for ever
    from dipole_fmu.sim.master import MASTERS

    def broken(self, writer):
        writer.row(0.0, [0.0] * len(self.record))
        raise AttributeError("'list' object has no attribute 'T'")
    monkeypatch.setattr(MASTERS["gauss-seidel"], "run", broken)
    scenario = load_scenario(SCENARIO_DIR / "fig3_unicycle.toml", BuiltinFmus(fmu_dir), backend="native")
    with pytest.raises(AttributeError):
        run_scenario(scenario, tmp_path)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "failed" and summary["message"].startswith("internal error: AttributeError")
    assert summary["steps"] == 0 and (tmp_path / "results.csv").read_text().count("\n") == 2  # (its row kept)
