"""Scenarios: the TOML files (:mod:`.loader`) and SSP archives (:mod:`.ssp`)."""
from .loader import (DEFAULT_SCENARIO, SCENARIO_DIR, Scenario, ScenarioError, StopCondition, find_scenario,
                     load_scenario, resolve_fmu, scenario_from_dict)

__all__ = ["DEFAULT_SCENARIO", "SCENARIO_DIR", "Scenario", "ScenarioError", "StopCondition", "find_scenario",
           "load_scenario", "resolve_fmu", "scenario_from_dict"]
