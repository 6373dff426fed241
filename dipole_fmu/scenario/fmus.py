"""Where a scenario's FMUs come from: a built-in name (the provider's FMU of a backend and FMI
version, :class:`~dipole_fmu.packaging.backends.BuiltinFmus`) or a file beside the scenario. Loading
asks the provider only for the declaration's description and the FMU's place; :func:`provide` (a
run's :meth:`~dipole_fmu.scenario.model.Scenario.resolved`) has it build what is missing or stale."""
from __future__ import annotations

import dataclasses
from pathlib import Path

from ..errors import FmuLoadError, ScenarioError
from ..sim.fmi_types import fmi_version
from ..sim.loaded import load_fmu
from ..sim.system import Component
from .values import hint


def fmu_provider(fmus):
    """The loader's source of built-in FMUs: ``fmus`` itself (an object with ``names``, ``backends``,
    ``default_backend``, ``location``, ``description``, ``path(name, backend, fmi)`` and
    ``parameter_problems(model, values)``, as :class:`dipole_fmu.packaging.backends.BuiltinFmus`),
    or for a folder the built-in FMUs there."""
    if hasattr(fmus, "path"):
        return fmus
    from ..packaging.backends import BuiltinFmus
    return BuiltinFmus(fmus)


def component_fmu(where, spec, scenario_path, fmus, backend, fmi, fmi_given):
    """``(path, model description, built-in or None)`` of a component's ``fmu`` key: a built-in name
    gives the provider's place and declared description (nothing built), a file its own (read and
    loaded: an FMU without a binary for this platform is refused here); ``built-in`` is (model name,
    backend, FMI version)."""
    if spec in fmus.names:
        return fmus.location(spec, backend, fmi), fmus.description(spec, backend, fmi), (spec, backend, fmi)
    path = (Path(scenario_path).parent / spec).resolve()
    if not path.is_file():
        raise ScenarioError(f"{where}.fmu: unknown FMU {spec!r}{hint(spec, fmus.names)}"
                            " (neither a built-in FMU nor an existing file)")
    try:
        md = load_fmu(path).model_description  # extracted and loaded once per process
    except FmuLoadError as exc:
        raise ScenarioError(f"{where}.fmu: {exc}") from None
    if fmi_given and fmi_version(md) != fmi:
        raise ScenarioError(f"{where}.fmi: {fmi}, but {path} is an FMI {md.fmiVersion} FMU")
    return path, md, None


def provide(scenario):
    """The scenario with its built-in FMUs built where missing or stale, and every description read
    from its FMU file (:meth:`~dipole_fmu.scenario.model.Scenario.resolved`)."""
    components, descriptions = [], {}
    for comp in scenario.components:
        builtin = scenario.builtin.get(comp.name)
        if builtin is not None and Path(comp.fmu) == Path(scenario.fmus.location(*builtin)):
            path = scenario.fmus.path(*builtin)
        else:  # a file (or a component given another FMU since it was loaded)
            path = comp.fmu
        try:
            descriptions[comp.name] = load_fmu(path).model_description
        except FmuLoadError as exc:
            raise ScenarioError(f"{scenario.path}: components.{comp.name}.fmu: {exc}") from None
        components.append(Component(comp.name, path, comp.start_values))
    return dataclasses.replace(scenario, components=components, descriptions=descriptions, is_resolved=True)
