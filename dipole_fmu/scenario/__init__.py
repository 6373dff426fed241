"""Scenarios: the TOML files (:mod:`.loader`) and SSP archives (:mod:`.ssp`), validated into a
:class:`~.model.Scenario`."""
from .loader import DEFAULT_SCENARIO, SCENARIO_DIR, find_scenario, load_scenario, scenario_from_dict
from .model import Scenario, ScenarioError, StopCondition

__all__ = ["DEFAULT_SCENARIO", "SCENARIO_DIR", "Scenario", "ScenarioError", "StopCondition", "find_scenario",
           "load_scenario", "scenario_from_dict"]
