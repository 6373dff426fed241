"""Scenario files: read a TOML file (or an SSP archive, :mod:`.ssp`) into a :class:`~.model.Scenario`.

The format is documented in docs/running.md.  :func:`load_scenario` validates everything before a run
and raises :class:`ScenarioError` with one line naming the file and the key: the values
(:mod:`.values`), what they say against the FMUs' descriptions (:mod:`.checks`) and where the FMUs
come from (:mod:`.fmus`). Loading builds nothing: a built-in FMU is checked against its model's
declaration, and built when a run asks for it (:meth:`~.model.Scenario.resolved`).
"""
from __future__ import annotations

import re
import tomllib
from importlib import resources
from pathlib import Path

from ..errors import ScenarioError
from ..sim.master import MASTERS
from ..sim.system import Component
from .checks import check_connected_starts, check_model_parameters, check_settable, connections_of, record_of, stop_of
from .fmus import component_fmu, fmu_provider
from .model import Scenario, StopCondition
from .values import check_keys, check_times, fmi_for, hint, number, output_format_for, record_every_for, typed

__all__ = ["DEFAULT_SCENARIO", "SCENARIO_DIR", "Scenario", "ScenarioError", "StopCondition", "find_scenario",
           "load_scenario", "scenario_from_dict"]

#: The shipped scenarios (``scenarios/``, installed as ``dipole_fmu.scenarios``).
SCENARIO_DIR = Path(str(resources.files("dipole_fmu.scenarios")))
DEFAULT_SCENARIO = "fig3_unicycle.toml"

TOP_KEYS = {"name", "description", "simulation", "components", "connections", "output", "stop"}
SIMULATION_KEYS = {"master", "step", "start_time", "stop_time", "backend", "fmi"}
COMPONENT_KEYS = {"fmu", "parameters", "backend", "fmi"}

#: Component names: plain identifiers (they start CSV column names and ``--set COMPONENT.NAME``).
COMPONENT_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,63}")


def find_scenario(name):
    """A scenario path: as given, or by name in the shipped ``scenarios/`` folder."""
    path = Path(name)
    if path.is_file():
        return path
    for candidate in (SCENARIO_DIR / name, SCENARIO_DIR / f"{name}.toml"):
        if candidate.is_file():
            return candidate
    return path


#: The largest scenario file read (a scenario is a few kB; more is not a scenario).
MAX_SCENARIO_BYTES = 1 << 20


def _read_scenario_text(path):
    """The text of a scenario file: a regular file, at most MAX_SCENARIO_BYTES, UTF-8 (a BOM is
    allowed); a FIFO or a device is refused instead of read (it could block or never end)."""
    f = str(path)
    if path.is_dir():
        raise ScenarioError(f"{f}: is a directory, not a scenario file")
    if path.exists() and not path.is_file():
        raise ScenarioError(f"{f}: not a regular file (a device or a pipe cannot be a scenario)")
    with open(path, "rb") as stream:
        data = stream.read(MAX_SCENARIO_BYTES + 1)
    if len(data) > MAX_SCENARIO_BYTES:
        raise ScenarioError(f"{f}: larger than {MAX_SCENARIO_BYTES:,} bytes: not a scenario file")
    return data.decode("utf-8-sig")


def load_scenario(path, fmus, check_parameters=True, allow_external_fmus=False, simulation_defaults=None,
                  backend=None, fmi=None):
    """Read and validate a scenario file: TOML, or an SSP archive (``.ssp``).

    Parameters
    ----------
    path : path-like
        The TOML or SSP file.
    fmus : path-like or provider
        Where the built-in FMUs come from (:func:`fmu_provider`): a folder (they are built there
        when missing or stale) or a provider.
    check_parameters : bool
        Check the parameter values of our FMUs with their models' own analysis. Pass False when
        command-line overrides follow: :meth:`Scenario.with_overrides` checks them all, once.
    allow_external_fmus : bool
        For an SSP: load FMUs that its SSD names outside the archive (refused by default).
    simulation_defaults : dict or None
        ``[simulation]`` values to use where the file has none (``--step`` for an SSP from another
        tool, which carries no step).
    backend : str or None
        The backend of the built-in FMUs, instead of the file's ``simulation.backend``.
    fmi : int or None
        The FMI version (2 or 3) of the built-in FMUs, instead of the file's ``simulation.fmi``.

    Returns
    -------
    Scenario
    """
    path = Path(path)
    f = str(path)
    if path.suffix == ".ssp":
        from .ssp import CONNECTED_STARTS, SspError, read_ssp
        try:
            raw = read_ssp(path, allow_external_fmus)
        except SspError as exc:
            raise ScenarioError(str(exc)) from None
        _fill(raw, simulation_defaults)
        starts = raw.pop(CONNECTED_STARTS)
        scenario = scenario_from_dict(raw, path, fmus, check_parameters, backend, fmi)
        check_connected_starts(f, scenario, starts)
        return scenario
    raw = read_scenario_file(path)
    _fill(raw, simulation_defaults)
    return scenario_from_dict(raw, path, fmus, check_parameters, backend, fmi)


def read_scenario_file(path):
    """The TOML structure of a scenario file, read with every check of :func:`_read_scenario_text`
    (a regular file, its size, UTF-8 with or without a BOM); a :class:`ScenarioError` naming the file
    for one that cannot be read or is no TOML."""
    path = Path(path)
    f = str(path)
    try:
        return tomllib.loads(_read_scenario_text(path))
    except FileNotFoundError:
        shipped = sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))
        raise ScenarioError(f"{f}: no such scenario file{hint(path.stem, shipped)}; shipped scenarios: "
                            + ", ".join(shipped)) from None
    except IsADirectoryError:
        raise ScenarioError(f"{f}: is a directory, not a scenario file") from None
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{f}: not a UTF-8 text file ({exc.reason} at byte {exc.start})") from None
    except OSError as exc:
        raise ScenarioError(f"{f}: cannot read: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{f}: invalid TOML: {exc}") from None
    except RecursionError:
        raise ScenarioError(f"{f}: invalid TOML: nested too deeply") from None


def description_of(f, raw):
    """The ``description`` of a scenario's TOML structure (``""`` if none); a ScenarioError naming file
    ``f`` if it is no string."""
    description = raw.get("description", "")
    if not isinstance(description, str):
        raise ScenarioError(f"{f}: description: expected a string, got {description!r}")
    return description


def _fill(raw, simulation_defaults):
    """Put ``simulation_defaults`` where the scenario has no such ``[simulation]`` value."""
    sim = raw.get("simulation")
    if simulation_defaults and (sim is None or isinstance(sim, dict)):
        raw["simulation"] = {**{k: v for k, v in simulation_defaults.items() if v is not None}, **(sim or {})}


def _backend(where, value, fmus):
    if value not in fmus.backends:
        raise ScenarioError(f"{where}: unknown backend {value!r}; choose from {', '.join(fmus.backends)}")
    return value


def scenario_from_dict(raw, path, fmus, check_parameters=True, backend=None, fmi=None):
    """Validate a scenario given as a dictionary (the TOML structure); errors name ``path``.

    ``backend`` (``"python"`` or ``"native"``) replaces the scenario's ``simulation.backend``, and
    ``fmi`` (2 or 3) its ``simulation.fmi`` (a component's own ``backend`` and ``fmi`` keys stay)."""
    path = Path(path)
    f = str(path)
    check_keys(f, raw, TOP_KEYS)
    sim = raw.get("simulation", {})
    check_keys(f"{f}: [simulation]", sim, SIMULATION_KEYS)
    master = sim.get("master", "gauss-seidel")
    if master not in MASTERS:
        raise ScenarioError(f"{f}: simulation.master: unknown master {master!r}; choose from {', '.join(MASTERS)}")
    for key in ("step", "stop_time"):
        if key not in sim:
            from .ssp import ANNOTATION_TYPE  # (an SSP's reader: only for an SSP)
            hint_ssp = (f" (an SSP without the {ANNOTATION_TYPE} annotation of dipole-fmu: give "
                        f"--{key.replace('_', '-')})" if path.suffix == ".ssp" else "")
            raise ScenarioError(f"{f}: simulation.{key}: missing{hint_ssp}")
    step = number(f"{f}: simulation.step", sim["step"])
    start = number(f"{f}: simulation.start_time", sim.get("start_time", 0.0))
    stop = number(f"{f}: simulation.stop_time", sim["stop_time"])
    check_times(f, step, start, stop, "simulation")
    fmus = fmu_provider(fmus)
    if backend is None:
        backend = _backend(f"{f}: simulation.backend", sim.get("backend", fmus.default_backend), fmus)
    fmi = fmi_for(f"{f}: simulation.fmi", sim.get("fmi", 2)) if fmi is None else fmi_for("--fmi", fmi)

    comps_raw = raw.get("components")
    if not isinstance(comps_raw, dict) or not comps_raw:
        raise ScenarioError(f"{f}: components: expected one [components.NAME] table per FMU instance")
    components, descriptions, builtin = [], {}, {}
    for name, table in comps_raw.items():
        where = f"{f}: components.{name}"
        if not COMPONENT_NAME.fullmatch(name):
            raise ScenarioError(f"{where}: a component name is a letter or '_' followed by at most 63 letters, "
                                f"digits and '_' (it names CSV columns and --set COMPONENT.NAME), got "
                                f"{name[:80]!r}")
        check_keys(where, table, COMPONENT_KEYS)
        if "fmu" not in table or not isinstance(table["fmu"], str):
            raise ScenarioError(f"{where}.fmu: missing (a built-in FMU name or a path to an .fmu file)")
        own = _backend(f"{where}.backend", table["backend"], fmus) if "backend" in table else backend
        own_fmi = fmi_for(f"{where}.fmi", table["fmi"]) if "fmi" in table else fmi
        fmu, md, made = component_fmu(where, table["fmu"], path, fmus, own, own_fmi, "fmi" in table)
        if made is not None:
            builtin[name] = made
        descriptions[name] = md
        md_vars = {v.name: v for v in md.modelVariables}
        params = table.get("parameters", {})
        if not isinstance(params, dict):
            raise ScenarioError(f"{where}.parameters: expected a table")
        values = {}
        for var, value in params.items():
            check_settable(f"{where}.parameters.{var}", var, md_vars)
            values[var] = typed(f"{where}.parameters.{var}", md_vars[var], value)
        if check_parameters:
            check_model_parameters(f"{where}.parameters", fmus, md, values)
        components.append(Component(name, fmu, values))

    connections = connections_of(f, raw.get("connections", []), descriptions, components)
    output = raw.get("output", {})
    check_keys(f"{f}: [output]", output, {"variables", "interval", "format"})
    output_format = output_format_for(f"{f}: output.format", output.get("format", "csv"))
    record_every = 1
    if "interval" in output:
        record_every = record_every_for(f"{f}: output.interval", number(f"{f}: output.interval", output["interval"]),
                                        step)
    record = record_of(f, output, descriptions)
    stop_cond = stop_of(f, raw["stop"], descriptions, record, StopCondition) if "stop" in raw else None

    name = raw.get("name", path.stem)
    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z0-9_.-]+", name) or name in (".", ".."):
        raise ScenarioError(f"{f}: name: expected a simple name (letters, digits, '_', '-', '.'), got {name!r}")
    description = description_of(f, raw)
    return Scenario(path=path, name=name, description=description, components=components, connections=connections,
                    master=master, step=step, start_time=start, stop_time=stop, record=record, stop=stop_cond,
                    descriptions=descriptions, backend=backend, fmus=fmus, record_every=record_every,
                    output_format=output_format, fmi=fmi, builtin=builtin)
