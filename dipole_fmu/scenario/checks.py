"""What a scenario says, checked against the FMUs' model descriptions: which variables can be set,
which inputs connections drive, the connections themselves (causality, unit, type, one source an
input), the recorded variables, the stop condition, and our models' own parameter analysis. Each
refusal is one line naming the file and the key (or the ``--set``/``--grid`` option)."""
from __future__ import annotations

from ..errors import ScenarioError
from ..sim.fmi_types import STRING, lookup
from ..sim.system import Connection
from .values import check_keys, hint, number

STOP_KEYS = {"state", "goal", "position_tolerance", "heading_tolerance", "accept_opposite_heading", "tolerance"}


def check_settable(where, var, md_vars):
    """Refuse an unknown variable, or one that is neither a parameter nor an input."""
    if var not in md_vars:
        raise ScenarioError(f"{where}: unknown variable {var!r}{hint(var, md_vars)}")
    if md_vars[var].causality not in ("parameter", "input"):
        raise ScenarioError(f"{where}: {var} is an {md_vars[var].causality}, only parameters and inputs can be set")


def check_not_driven(where, component, var, connections):
    """Refuse a value for an input that a connection drives (the master would overwrite it)."""
    for c in connections:
        if (c.dst, c.dst_var) == (component, var):
            raise ScenarioError(f"{where}: {component}.{var} is an input driven by the connection {c}; "
                                "its value comes from there (set the source's parameters instead)")


def check_connected_starts(f, scenario, starts):
    """Refuse a start value that SSP file ``f`` gives an input a connection drives, by ``(component,
    input)`` in ``starts``, unless it is the input's value at the end of the initialization (the
    consistent start an exported archive carries for OMSimulator,
    :meth:`~dipole_fmu.sim.master.FixedStepMaster.initial_inputs`): any other value would be dropped."""
    if not starts:
        return
    from ..sim.master import GaussSeidelMaster
    from .ssp import SSD
    consistent = GaussSeidelMaster(scenario.components, scenario.connections, scenario.step, scenario.stop_time,
                                   scenario.start_time).initial_inputs()
    for (component, var), value in starts.items():
        if value != consistent[(component, var)]:
            c = next(c for c in scenario.connections if (c.dst, c.dst_var) == (component, var))
            raise ScenarioError(f"{f}: {SSD}: parameter {component}.{var} = {value!r} is a start value of an input "
                                f"driven by the connection {c}, which starts it at {consistent[(component, var)]!r} "
                                "with the archive's parameters: another would be dropped (remove it, or set the "
                                "source's parameters)")


def check_model_parameters(where, fmus, md, values):
    """For our own FMUs, check the parameters with the model's own analysis before running
    (the FMU would refuse them at initialization anyway, with fmi2Error)."""
    problems = fmus.parameter_problems(md.modelName, values)
    if problems:
        raise ScenarioError(f"{where}: {md.modelName}: " + "; ".join(problems))


def variable(where, ref, descriptions):
    """``(component, variable, ModelVariable)`` of a ``'component.variable'`` reference."""
    if not isinstance(ref, str) or "." not in ref:
        raise ScenarioError(f"{where}: expected 'component.variable', got {ref!r}")
    comp, var = ref.split(".", 1)
    if comp not in descriptions:
        raise ScenarioError(f"{where}: unknown component {comp!r}{hint(comp, descriptions)}")
    md_vars = {v.name: v for v in descriptions[comp].modelVariables}
    if var not in md_vars:
        raise ScenarioError(f"{where}: {comp} has no variable {var!r}{hint(var, md_vars)}")
    return comp, var, md_vars[var]


def connections_of(f, tables, descriptions, components):
    """The ``[[connections]]`` of file ``f`` as Connections: an output to an input of the same unit
    and kind of type, each input driven once; every input connected, no start value for a driven one."""
    connections, connected = [], {}
    for i, conn in enumerate(tables):
        where = f"{f}: connections[{i}]"
        check_keys(where, conn, {"from", "to"})
        if "from" not in conn or "to" not in conn:
            raise ScenarioError(f"{where}: needs 'from' and 'to'")
        src, src_var, src_decl = variable(f"{where}.from", conn["from"], descriptions)
        dst, dst_var, dst_decl = variable(f"{where}.to", conn["to"], descriptions)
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
            check_not_driven(f"{f}: components.{comp.name}.parameters.{var}", comp.name, var, connections)
    return connections


def record_of(f, output, descriptions):
    """The recorded ``(component, variable)`` pairs of ``[output]``: its ``variables``, or every
    output of every component that is a number."""
    refs = output.get("variables")
    if refs is None:  # default: every output of every component
        refs = [f"{n}.{v.name}" for n, md in descriptions.items() for v in md.modelVariables if v.causality == "output"]
    record = []
    for i, ref in enumerate(refs):
        comp, var, decl = variable(f"{f}: output.variables[{i}]", ref, descriptions)
        kind = lookup(decl.type)
        if kind is None or kind.kind == STRING:
            if "variables" in output:
                raise ScenarioError(f"{f}: output.variables[{i}]: {ref} is a {decl.type}: only numbers are recorded")
            continue  # the default records every output that is a number
        record.append((comp, var))
    return record


def stop_of(f, st, descriptions, record, stop_condition):
    """The ``[stop]`` table as a ``stop_condition`` (the class), its state variables added to
    ``record`` where they are not recorded."""
    where = f"{f}: [stop]"
    check_keys(where, st, STOP_KEYS)
    state = st.get("state")
    goal = st.get("goal")
    if not isinstance(state, list) or not isinstance(goal, list) or len(state) != len(goal) or not state:
        raise ScenarioError(f"{where}: 'state' and 'goal' must be lists of the same length")
    state_refs = [variable(f"{where}.state[{i}]", r, descriptions)[:2] for i, r in enumerate(state)]
    goal = [number(f"{where}.goal[{i}]", g) for i, g in enumerate(goal)]
    kw = {}
    for key in ("position_tolerance", "heading_tolerance", "tolerance"):
        if key in st:
            kw[key] = number(f"{where}.{key}", st[key])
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
    return stop_condition([f"{c}.{v}" for c, v in state_refs], goal, accept_opposite_heading=opposite, **kw)
