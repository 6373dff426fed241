"""Scenario files (TOML): components, connections, master, step, stop time, outputs, stop condition.

The format is documented in the README.  :func:`load_scenario` validates everything before a
run and raises :class:`ScenarioError` with one line naming the file and the key.
"""
from __future__ import annotations

import difflib
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path


from ..sim.fmi_types import BOOLEAN, INTEGER, STRING, fmi_version, lookup
from ..sim.master import MASTERS
from ..sim.time_grid import MAX_STEPS, time_grid_problems
from ..sim.system import Component, Connection
from ..sim.loaded import FmuLoadError, load_fmu
from .ssp import ANNOTATION_TYPE

from importlib import resources as _resources
from ..errors import ScenarioError

#: The shipped scenarios (``scenarios/``, installed as ``dipole_fmu.scenarios``).
SCENARIO_DIR = Path(str(_resources.files("dipole_fmu.scenarios")))
DEFAULT_SCENARIO = "fig3_unicycle.toml"

TOP_KEYS = {"name", "description", "simulation", "components", "connections", "output", "stop"}
SIMULATION_KEYS = {"master", "step", "start_time", "stop_time", "backend", "fmi"}
COMPONENT_KEYS = {"fmu", "parameters", "backend", "fmi"}
STOP_KEYS = {"state", "goal", "position_tolerance", "heading_tolerance", "accept_opposite_heading", "tolerance"}


#: Component names: plain identifiers (they start CSV column names and ``--set COMPONENT.NAME``).
COMPONENT_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,63}")


@dataclass
class StopCondition:
    """Goal test on recorded state variables.

    With ``heading_tolerance`` the first two variables are a position and the third a heading
    (wrapped; ``accept_opposite_heading`` also accepts goal + pi); otherwise the Euclidean
    norm of ``state - goal`` is compared with ``tolerance``.
    """

    state: list
    goal: list
    position_tolerance: float = None
    heading_tolerance: float = None
    accept_opposite_heading: bool = False
    tolerance: float = None

    def error(self, values):
        """(position error, heading error or None, reached heading label or None)."""
        if self.heading_tolerance is None:
            return math.sqrt(sum((v - g) ** 2 for v, g in zip(values, self.goal))), None, None
        pos = math.hypot(values[0] - self.goal[0], values[1] - self.goal[1])
        dh = (values[2] - self.goal[2] + math.pi) % (2 * math.pi) - math.pi
        if self.accept_opposite_heading and abs(dh) > math.pi / 2:
            return pos, math.pi - abs(dh), "opposite"
        return pos, abs(dh), "goal"

    def reached(self, values):
        pos, head, _ = self.error(values)
        if self.heading_tolerance is None:
            return pos <= self.tolerance
        return pos <= self.position_tolerance and head <= self.heading_tolerance


@dataclass
class Scenario:
    """A validated scenario, ready to run."""

    path: Path
    name: str
    description: str
    components: list
    connections: list
    master: str
    step: float
    start_time: float
    stop_time: float
    record: list
    stop: StopCondition = None
    descriptions: dict = field(default_factory=dict)
    #: the backend of the built-in FMUs (``simulation.backend``, or ``run --backend``)
    backend: str = "python"
    #: where the built-in FMUs came from (:func:`fmu_provider`), for checking overrides
    fmus: object = None
    #: record every n-th communication point (``output.interval`` / ``--output-interval``) and the last
    record_every: int = 1
    #: the result file's format (``output.format`` / ``--format``): ``"csv"`` or ``"parquet"``
    output_format: str = "csv"
    #: the FMI version of the built-in FMUs (``simulation.fmi``, or ``run --fmi``): 2 or 3
    fmi: int = 2

    def component(self, name):
        return next(c for c in self.components if c.name == name)

    def with_overrides(self, master=None, step=None, stop_time=None, sets=(), output_interval=None,
                       output_format=None):
        """A copy with command-line overrides applied and validated (``--set COMP.NAME=VALUE``)."""
        import dataclasses
        comps = {c.name: dict(c.start_values) for c in self.components}
        changed = {}
        for item in sets:
            key, sep, value = item.partition("=")
            comp, dot, var = key.partition(".")
            where = f"--set {item}"
            if not sep or not dot:
                raise ScenarioError(f"{where}: expected COMPONENT.NAME=VALUE")
            if comp not in comps:
                raise ScenarioError(f"{where}: unknown component {comp!r}{_hint(comp, comps)}")
            md_vars = {v.name: v for v in self.descriptions[comp].modelVariables}
            _check_settable(where, var, md_vars)
            _check_not_driven(where, comp, var, self.connections)
            comps[comp][var] = _typed(where, md_vars[var], value, from_text=True)
            changed.setdefault(comp, []).append(item)
        # the combination is checked once every value is applied (k and k1 may come in any order,
        # and a --set may complete a file's values: load the file with check_parameters=False)
        for comp, values in comps.items():
            items = changed.get(comp)
            where = (f"--set {' --set '.join(items)}" if items
                     else f"{self.path}: components.{comp}.parameters")
            _check_model_parameters(where, self.fmus, self.descriptions[comp], values)
        out = dataclasses.replace(
            self, components=[Component(c.name, c.fmu, comps[c.name]) for c in self.components])
        if master is not None:
            if master not in MASTERS:
                raise ScenarioError(f"--master: unknown master {master!r}; choose from {', '.join(MASTERS)}")
            out.master = master
        if step is not None:
            out.step = step
            if output_interval is None and self.record_every > 1:  # the file's interval, at the new step
                output_interval = self.record_every * self.step
        if output_interval is not None:
            out.record_every = record_every_for("--output-interval", output_interval, out.step)
        if stop_time is not None:
            out.stop_time = stop_time
        if output_format is not None:
            out.output_format = output_format_for("--format", output_format)
        _check_times(str(self.path), out.step, out.start_time, out.stop_time, "--step/--stop-time")
        return out


def _hint(word, choices):
    close = difflib.get_close_matches(word, list(choices), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def _number(where, value, from_text=False):
    """A finite number; strings only where the value comes from the command line."""
    if isinstance(value, bool) or (isinstance(value, str) and not from_text):
        raise ScenarioError(f"{where}: expected a number, got {value!r}")
    if isinstance(value, str):
        try:
            value = float(value)
        except ValueError:
            raise ScenarioError(f"{where}: expected a number, got {value!r}") from None
    if not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ScenarioError(f"{where}: expected a finite number, got {value!r}")
    return value


_BOOLEAN_TEXT = {"true": True, "false": False, "1": True, "0": False}


def _typed(where, var, value, from_text=False):
    """A start value of the variable's FMI type: a finite number for Real (Float64, Float32), a whole
    number in the type's range for Integer, Enumeration and FMI 3.0's integer types, true/false (or
    1/0) for Boolean, text for String."""
    kind = lookup(var.type)
    if kind is None:
        raise ScenarioError(f"{where}: {var.name} is a {var.type}: not a type a scenario can set")
    if kind.kind == STRING:
        if not isinstance(value, str):
            raise ScenarioError(f"{where}: {var.name} is a String, got {value!r}")
        return value
    if kind.kind == BOOLEAN:
        if from_text and isinstance(value, str) and value.strip().lower() in _BOOLEAN_TEXT:
            return _BOOLEAN_TEXT[value.strip().lower()]
        if isinstance(value, bool) or (isinstance(value, int) and value in (0, 1)):
            return bool(value)
        raise ScenarioError(f"{where}: {var.name} is a Boolean: expected true or false, got {value!r}")
    if kind.kind == INTEGER:
        return _whole(where, var, kind, value, from_text)
    return float(_number(where, value, from_text))


def _whole(where, var, kind, value, from_text):
    """A whole number in the range of an integer type, exactly (2^53 + 1 and 2^64 - 1 are no doubles:
    an int or its text is taken as it is, a float only if it is whole)."""
    if from_text and isinstance(value, str):
        try:
            value = int(value.strip())
        except ValueError:
            value = _number(where, value, from_text)
    elif not (isinstance(value, int) and not isinstance(value, bool)):
        value = _number(where, value, from_text)
    low, high = kind.range
    if (isinstance(value, float) and not value.is_integer()) or not low <= int(value) <= high:
        bits = (high - low).bit_length()
        raise ScenarioError(f"{where}: {var.name} is an {var.type} ({'unsigned, ' if low == 0 else ''}{bits} bits), "
                            f"got {value!r}")
    return int(value)


def _check_model_parameters(where, fmus, md, values):
    """For our own FMUs, check the parameters with the model's own analysis before running
    (the FMU would refuse them at initialization anyway, with fmi2Error)."""
    problems = fmus.parameter_problems(md.modelName, values)
    if problems:
        raise ScenarioError(f"{where}: {md.modelName}: " + "; ".join(problems))


def fmu_provider(fmus):
    """The loader's source of built-in FMUs: ``fmus`` itself (an object with ``names``,
    ``backends``, ``default_backend``, ``path(name, backend)`` and ``parameter_problems(model,
    values)``, as :class:`dipole_fmu.packaging.backends.BuiltinFmus`), or for a folder the built-in FMUs
    there. The loader builds nothing itself; the provider does, when asked for an FMU."""
    if hasattr(fmus, "path"):
        return fmus
    from ..packaging.backends import BuiltinFmus
    return BuiltinFmus(fmus)


def output_format_for(where, name):
    """A result format by name (:data:`~dipole_fmu.sim.results.FORMATS`), else refused."""
    from ..sim.results import FORMATS
    if name not in FORMATS:
        raise ScenarioError(f"{where}: unknown result format {name!r}; choose from {', '.join(FORMATS)}")
    return name


def record_every_for(where, interval, step):
    """How many steps an output interval is: a whole multiple of the step (to 1e-9), else refused."""
    if not (math.isfinite(interval) and interval > 0):
        raise ScenarioError(f"{where}: the output interval {interval!r} must be a finite number > 0")
    if not interval / step <= MAX_STEPS:
        raise ScenarioError(f"{where}: the output interval {interval!r} is more than {MAX_STEPS:,} steps of {step!r}")
    n = round(interval / step)
    if n < 1 or abs(n * step - interval) > 1e-9 * interval:
        raise ScenarioError(f"{where}: the output interval {interval!r} is not a multiple of the step {step!r}")
    return n


def _check_keys(where, table, allowed):
    if not isinstance(table, dict):
        raise ScenarioError(f"{where}: expected a table")
    for key in table:
        if key not in allowed:
            raise ScenarioError(f"{where}: unknown key {key!r}{_hint(key, allowed)}")


def _check_settable(where, var, md_vars):
    if var not in md_vars:
        raise ScenarioError(f"{where}: unknown variable {var!r}{_hint(var, md_vars)}")
    if md_vars[var].causality not in ("parameter", "input"):
        raise ScenarioError(f"{where}: {var} is an {md_vars[var].causality}, only parameters and inputs can be set")


def _check_not_driven(where, component, var, connections):
    """Refuse a value for an input that a connection drives (the master would overwrite it)."""
    for c in connections:
        if (c.dst, c.dst_var) == (component, var):
            raise ScenarioError(f"{where}: {component}.{var} is an input driven by the connection {c}; "
                                "its value comes from there (set the source's parameters instead)")


def _check_times(where, step, start, stop, key):
    problems = time_grid_problems(step, start, stop)
    if problems:
        raise ScenarioError(f"{where}: {key}: {problems[0]}")


def resolve_fmu(spec, scenario_path, fmus, backend=None, fmi=2):
    """Path of a component's FMU: a built-in name (the provider's FMU of ``backend`` and FMI
    version ``fmi``, see :func:`fmu_provider`) or a path relative to the scenario file."""
    fmus = fmu_provider(fmus)
    if spec in fmus.names:
        return fmus.path(spec, backend or fmus.default_backend, fmi)
    path = (Path(scenario_path).parent / spec).resolve()
    if not path.is_file():
        return None
    return path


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
        from .ssp import SspError, read_ssp
        try:
            raw = read_ssp(path, allow_external_fmus)
        except SspError as exc:
            raise ScenarioError(str(exc)) from None
        _fill(raw, simulation_defaults)
        return scenario_from_dict(raw, path, fmus, check_parameters, backend, fmi)
    try:
        raw = tomllib.loads(_read_scenario_text(path))
    except FileNotFoundError:
        shipped = sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))
        raise ScenarioError(f"{f}: no such scenario file{_hint(path.stem, shipped)}; shipped scenarios: "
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
    _fill(raw, simulation_defaults)
    return scenario_from_dict(raw, path, fmus, check_parameters, backend, fmi)


def _fill(raw, simulation_defaults):
    """Put ``simulation_defaults`` where the scenario has no such ``[simulation]`` value."""
    sim = raw.get("simulation")
    if simulation_defaults and (sim is None or isinstance(sim, dict)):
        raw["simulation"] = {**{k: v for k, v in simulation_defaults.items() if v is not None}, **(sim or {})}


def _backend(where, value, fmus):
    if value not in fmus.backends:
        raise ScenarioError(f"{where}: unknown backend {value!r}; choose from {', '.join(fmus.backends)}")
    return value


#: FMI versions as a scenario writes them (``fmi = 3``, ``"3.0"``, ...)
FMI_NAMES = {2: 2, 3: 3, "2": 2, "3": 3, "2.0": 2, "3.0": 3}  # (2.0 == 2: a float finds its int)


def fmi_for(where, value):
    """An FMI version (2 or 3) as a scenario or the command line gives it, else refused."""
    if isinstance(value, bool) or value not in FMI_NAMES:
        raise ScenarioError(f"{where}: unknown FMI version {value!r}; choose from 2, 3")
    return FMI_NAMES[value]


def scenario_from_dict(raw, path, fmus, check_parameters=True, backend=None, fmi=None):
    """Validate a scenario given as a dictionary (the TOML structure); errors name ``path``.

    ``backend`` (``"python"`` or ``"native"``) replaces the scenario's ``simulation.backend``, and
    ``fmi`` (2 or 3) its ``simulation.fmi`` (a component's own ``backend`` and ``fmi`` keys stay)."""
    path = Path(path)
    f = str(path)
    _check_keys(f, raw, TOP_KEYS)
    sim = raw.get("simulation", {})
    _check_keys(f"{f}: [simulation]", sim, SIMULATION_KEYS)
    master = sim.get("master", "gauss-seidel")
    if master not in MASTERS:
        raise ScenarioError(f"{f}: simulation.master: unknown master {master!r}; choose from {', '.join(MASTERS)}")
    for key in ("step", "stop_time"):
        if key not in sim:
            hint = (f" (an SSP without the {ANNOTATION_TYPE} annotation of dipole-fmu: give "
                    f"--{key.replace('_', '-')})" if path.suffix == ".ssp" else "")
            raise ScenarioError(f"{f}: simulation.{key}: missing{hint}")
    step = _number(f"{f}: simulation.step", sim["step"])
    start = _number(f"{f}: simulation.start_time", sim.get("start_time", 0.0))
    stop = _number(f"{f}: simulation.stop_time", sim["stop_time"])
    _check_times(f, step, start, stop, "simulation")
    fmus = fmu_provider(fmus)
    if backend is None:
        backend = _backend(f"{f}: simulation.backend", sim.get("backend", fmus.default_backend), fmus)
    fmi = fmi_for(f"{f}: simulation.fmi", sim.get("fmi", 2)) if fmi is None else fmi_for("--fmi", fmi)

    comps_raw = raw.get("components")
    if not isinstance(comps_raw, dict) or not comps_raw:
        raise ScenarioError(f"{f}: components: expected one [components.NAME] table per FMU instance")
    components, descriptions = [], {}
    for name, table in comps_raw.items():
        where = f"{f}: components.{name}"
        if not COMPONENT_NAME.fullmatch(name):
            raise ScenarioError(f"{where}: a component name is a letter or '_' followed by at most 63 letters, "
                                f"digits and '_' (it names CSV columns and --set COMPONENT.NAME), got "
                                f"{name[:80]!r}")
        _check_keys(where, table, COMPONENT_KEYS)
        if "fmu" not in table or not isinstance(table["fmu"], str):
            raise ScenarioError(f"{where}.fmu: missing (a built-in FMU name or a path to an .fmu file)")
        own = _backend(f"{where}.backend", table["backend"], fmus) if "backend" in table else backend
        own_fmi = fmi_for(f"{where}.fmi", table["fmi"]) if "fmi" in table else fmi
        fmu = resolve_fmu(table["fmu"], path, fmus, own, own_fmi)
        if fmu is None:
            raise ScenarioError(f"{where}.fmu: unknown FMU {table['fmu']!r}{_hint(table['fmu'], fmus.names)}"
                                " (neither a built-in FMU nor an existing file)")
        try:
            md = load_fmu(fmu).model_description  # extracted and loaded once per process
        except FmuLoadError as exc:
            raise ScenarioError(f"{where}.fmu: {exc}") from None
        if "fmi" in table and fmi_version(md) != own_fmi:
            raise ScenarioError(f"{where}.fmi: {own_fmi}, but {fmu} is an FMI {md.fmiVersion} FMU")
        descriptions[name] = md
        md_vars = {v.name: v for v in md.modelVariables}
        params = table.get("parameters", {})
        if not isinstance(params, dict):
            raise ScenarioError(f"{where}.parameters: expected a table")
        values = {}
        for var, value in params.items():
            _check_settable(f"{where}.parameters.{var}", var, md_vars)
            values[var] = _typed(f"{where}.parameters.{var}", md_vars[var], value)
        if check_parameters:
            _check_model_parameters(f"{where}.parameters", fmus, md, values)
        components.append(Component(name, fmu, values))

    def variable(where, ref):
        if not isinstance(ref, str) or "." not in ref:
            raise ScenarioError(f"{where}: expected 'component.variable', got {ref!r}")
        comp, var = ref.split(".", 1)
        if comp not in descriptions:
            raise ScenarioError(f"{where}: unknown component {comp!r}{_hint(comp, descriptions)}")
        md_vars = {v.name: v for v in descriptions[comp].modelVariables}
        if var not in md_vars:
            raise ScenarioError(f"{where}: {comp} has no variable {var!r}{_hint(var, md_vars)}")
        return comp, var, md_vars[var]

    connections, connected = [], {}
    for i, conn in enumerate(raw.get("connections", [])):
        where = f"{f}: connections[{i}]"
        _check_keys(where, conn, {"from", "to"})
        if "from" not in conn or "to" not in conn:
            raise ScenarioError(f"{where}: needs 'from' and 'to'")
        src, src_var, src_decl = variable(f"{where}.from", conn["from"])
        dst, dst_var, dst_decl = variable(f"{where}.to", conn["to"])
        if src_decl.causality != "output":
            raise ScenarioError(f"{where}.from: {src}.{src_var} is an {src_decl.causality}, not an output")
        if dst_decl.causality != "input":
            raise ScenarioError(f"{where}.to: {dst}.{dst_var} is an {dst_decl.causality}, not an input")
        if (src_decl.unit or "1") != (dst_decl.unit or "1"):
            raise ScenarioError(f"{where}: unit mismatch: {src}.{src_var} is in {src_decl.unit or '1'}, "
                                f"{dst}.{dst_var} in {dst_decl.unit or '1'}")
        src_kind, dst_kind = lookup(src_decl.type), lookup(dst_decl.type)
        if src_kind is None or dst_kind is None or src_kind.kind != dst_kind.kind:
            raise ScenarioError(f"{where}: type mismatch: {src}.{src_var} is {src_decl.type}, {dst}.{dst_var} is {dst_decl.type}")
        if (dst, dst_var) in connected:
            raise ScenarioError(f"{where}.to: {dst}.{dst_var} is already connected (connections[{connected[(dst, dst_var)]}])")
        connected[(dst, dst_var)] = i
        connections.append(Connection(src, src_var, dst, dst_var))
    for name, md in descriptions.items():
        for v in md.modelVariables:
            if v.causality == "input" and (name, v.name) not in connected:
                raise ScenarioError(f"{f}: connections: input {name}.{v.name} is not connected")
    for comp in components:
        for var in comp.start_values:
            _check_not_driven(f"{f}: components.{comp.name}.parameters.{var}", comp.name, var, connections)

    output = raw.get("output", {})
    _check_keys(f"{f}: [output]", output, {"variables", "interval", "format"})
    output_format = output_format_for(f"{f}: output.format", output.get("format", "csv"))
    record_every = 1
    if "interval" in output:
        record_every = record_every_for(f"{f}: output.interval", _number(f"{f}: output.interval", output["interval"]),
                                        step)
    refs = output.get("variables")
    if refs is None:  # default: every output of every component
        refs = [f"{n}.{v.name}" for n, md in descriptions.items() for v in md.modelVariables if v.causality == "output"]
    record = []
    for i, ref in enumerate(refs):
        comp, var, decl = variable(f"{f}: output.variables[{i}]", ref)
        kind = lookup(decl.type)
        if kind is None or kind.kind == STRING:
            if "variables" in output:
                raise ScenarioError(f"{f}: output.variables[{i}]: {ref} is a {decl.type}: only numbers are recorded")
            continue  # the default records every output that is a number
        record.append((comp, var))

    stop_cond = None
    if "stop" in raw:
        st = raw["stop"]
        where = f"{f}: [stop]"
        _check_keys(where, st, STOP_KEYS)
        state = st.get("state")
        goal = st.get("goal")
        if not isinstance(state, list) or not isinstance(goal, list) or len(state) != len(goal) or not state:
            raise ScenarioError(f"{where}: 'state' and 'goal' must be lists of the same length")
        state_refs = [variable(f"{where}.state[{i}]", r)[:2] for i, r in enumerate(state)]
        goal = [_number(f"{where}.goal[{i}]", g) for i, g in enumerate(goal)]
        kw = {}
        for key in ("position_tolerance", "heading_tolerance", "tolerance"):
            if key in st:
                kw[key] = _number(f"{where}.{key}", st[key])
                if not kw[key] > 0:
                    raise ScenarioError(f"{where}.{key}: must be > 0")
        if "heading_tolerance" in kw:
            if len(state) != 3 or "position_tolerance" not in kw:
                raise ScenarioError(f"{where}: a pose goal needs state = [x, y, theta] and position_tolerance")
        elif "tolerance" not in kw:
            raise ScenarioError(f"{where}: needs 'tolerance' (or position_tolerance and heading_tolerance)")
        opposite = st.get("accept_opposite_heading", False)
        if not isinstance(opposite, bool):
            raise ScenarioError(f"{where}.accept_opposite_heading: expected true or false")
        for ref in state_refs:
            if ref not in record:
                record.append(ref)
        stop_cond = StopCondition([f"{c}.{v}" for c, v in state_refs], goal, accept_opposite_heading=opposite, **kw)

    name = raw.get("name", path.stem)
    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z0-9_.-]+", name) or name in (".", ".."):
        raise ScenarioError(f"{f}: name: expected a simple name (letters, digits, '_', '-', '.'), got {name!r}")
    description = raw.get("description", "")
    if not isinstance(description, str):
        raise ScenarioError(f"{f}: description: expected a string, got {description!r}")
    return Scenario(path, name, description, components, connections,
                    master, step, start, stop, record, stop_cond, descriptions, backend, fmus, record_every, output_format,
                    fmi)
