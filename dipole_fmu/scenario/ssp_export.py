"""SSP 1.0: a scenario exported as an archive (:func:`export_ssp`): ``SystemStructure.ssd`` (components,
connectors with types and units, connections, parameter bindings: the parameter values and the
connected inputs' consistent start values, DefaultExperiment, the OMSimulator and dipole-fmu
annotations; :mod:`.ssp` describes them) and the FMUs under ``resources/``."""
from __future__ import annotations

import os
import zipfile
import xml.etree.ElementTree as ET
from pathlib import Path

from ..errors import SspError
from .ssp import ANNOTATION_TYPE, OMS_ANNOTATION_TYPE, SSD, STOP_TOLERANCES, qualified


def _number(value):
    return repr(float(value)) if isinstance(value, float) else str(value)


def _base_unit(unit):
    """The SSP ``ssc:BaseUnit`` attributes of an FMU's unit definition (fmpy's ``Unit``)."""
    base = unit.baseUnit
    if base is None:
        return {}
    attrib = {k: str(getattr(base, k)) for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad") if getattr(base, k)}
    if base.factor != 1.0:
        attrib["factor"] = _number(float(base.factor))
    if base.offset != 0.0:
        attrib["offset"] = _number(float(base.offset))
    return attrib


def _run_annotations(annotations, scenario):
    """Append OMSimulator's annotation (first) and ours to a system's ``ssd:Annotations``."""
    oms = ET.SubElement(ET.SubElement(annotations, qualified("ssc:Annotation"), {"type": OMS_ANNOTATION_TYPE}),
                        qualified("oms:Annotations"))
    information = ET.SubElement(oms, qualified("oms:SimulationInformation"))
    if scenario.master == "continuous":  # a strongly coupled system: the FMUs' Model Exchange under CVODE
        ET.SubElement(information, qualified("oms:VariableStepSolver"),
                      {"description": "cvode", "relativeTolerance": "1e-10", "minimumStepSize": "1e-12",
                       "maximumStepSize": _number(float(scenario.step)), "initialStepSize": "1e-6"})
    else:
        ET.SubElement(information, qualified("oms:FixedStepMaster"),
                      {"description": "oms-ma", "stepSize": _number(float(scenario.step)), "relativeTolerance": "0.0001"})
    attrib = {"master": scenario.master, "step": _number(float(scenario.step)), "description": scenario.description}
    if scenario.record_every > 1:
        attrib["outputInterval"] = _number(float(scenario.record_every * scenario.step))
    if scenario.output_format != "csv":
        attrib["outputFormat"] = scenario.output_format
    run = ET.SubElement(ET.SubElement(annotations, qualified("ssc:Annotation"), {"type": ANNOTATION_TYPE}), qualified("dfmu:Run"),
                        attrib)
    for comp, var in scenario.record:
        ET.SubElement(run, qualified("dfmu:Output"), {"variable": f"{comp}.{var}"})
    for comp in scenario.components:  # the FMI version of each component's FMU (checked when read)
        ET.SubElement(run, qualified("dfmu:Component"), {"name": comp.name,
                                                  "fmiVersion": scenario.descriptions[comp.name].fmiVersion})
    stop = scenario.stop
    if stop is not None:
        attrib = {k: _number(float(getattr(stop, k))) for k in STOP_TOLERANCES if getattr(stop, k) is not None}
        attrib["accept_opposite_heading"] = "true" if stop.accept_opposite_heading else "false"
        el = ET.SubElement(run, qualified("dfmu:Stop"), attrib)
        for variable, goal in zip(stop.state, stop.goal):
            ET.SubElement(el, qualified("dfmu:State"), {"variable": variable, "goal": _number(float(goal))})


def _initial_inputs(scenario):
    """The start values of the connected inputs, by component: their values at the end of our
    masters' initialization (:meth:`~dipole_fmu.sim.master.FixedStepMaster.initial_inputs`), which
    the connections give them anyway. OMSimulator (acb56d9d) never reads an FMI 3.0 model structure's
    ``InitialUnknown`` elements (``Values.cpp:1855`` looks for FMI 2.0's ``InitialUnknowns``), so it
    makes every initial unknown depend on every input (``ComponentFMU3CS.cpp:507-523``): a loop of
    a controller and a plant at initialization that is none. Its KINSOL starts at the outputs'
    values; with these start values they are the solution, and KINSOL returns at once (it could
    not iterate: it asks for directional derivatives that it also reads as absent, fmi4c reading
    FMI 3.0's ``providesDirectionalDerivatives`` by FMI 2.0's singular name)."""
    from ..sim.master import GaussSeidelMaster
    found = GaussSeidelMaster(scenario.components, scenario.connections, scenario.step, scenario.stop_time,
                              scenario.start_time).initial_inputs()
    initial = {comp.name: {} for comp in scenario.components}
    for (comp, var), value in found.items():
        initial[comp][var] = value
    return initial


def export_ssp(scenario, target):
    """Write ``scenario`` as an SSP 1.0 archive.

    Parameters
    ----------
    scenario : Scenario
        A validated scenario (its FMUs built).
    target : path-like
        The ``.ssp`` file to write.

    Returns
    -------
    pathlib.Path
    """
    scenario = scenario.resolved()  # its built-in FMUs made where missing or stale
    target = Path(target)
    if target.is_dir():
        raise IsADirectoryError(21, "is a directory, not an .ssp file to write", str(target))
    root = ET.Element(qualified("ssd:SystemStructureDescription"), {"version": "1.0", "name": scenario.name})
    system = ET.SubElement(root, qualified("ssd:System"), {"name": scenario.name, "description": scenario.description})
    elements = ET.SubElement(system, qualified("ssd:Elements"))
    for comp in scenario.components:
        if target.exists() and Path(comp.fmu).exists() and os.path.samefile(target, comp.fmu):
            raise SspError(f"{target}: is the FMU of component {comp.name}; write the SSP somewhere else")
    units, sources, by_digest = {}, {}, {}
    initial = _initial_inputs(scenario)
    for comp in scenario.components:
        md = scenario.descriptions[comp.name]
        base_units = {u.name: _base_unit(u) for u in md.unitDefinitions}
        source = _archive_name(comp.fmu, sources, by_digest)
        el = ET.SubElement(elements, qualified("ssd:Component"),
                           {"name": comp.name, "source": source, "type": "application/x-fmu-sharedlibrary"})
        connectors = ET.SubElement(el, qualified("ssd:Connectors"))
        types = {}
        for v in md.modelVariables:
            if v.causality not in ("input", "output", "parameter"):
                continue
            ssp_type = ssp_type_of(v.type)
            types[v.name] = ssp_type
            c = ET.SubElement(connectors, qualified("ssd:Connector"), {"name": v.name, "kind": v.causality})
            attrib = {}
            if ssp_type == "Real" and v.unit:
                attrib["unit"] = v.unit
                units[v.unit] = base_units.get(v.unit, {})
            if ssp_type == "Enumeration":
                attrib["name"] = v.declaredType.name if v.declaredType is not None else v.name
            ET.SubElement(c, qualified(f"ssc:{ssp_type}"), attrib)
        start_values = {**comp.start_values, **initial[comp.name]}
        if start_values:
            bindings = ET.SubElement(el, qualified("ssd:ParameterBindings"))
            binding = ET.SubElement(bindings, qualified("ssd:ParameterBinding"))
            values = ET.SubElement(binding, qualified("ssd:ParameterValues"))
            pset = ET.SubElement(values, qualified("ssv:ParameterSet"), {"version": "1.0", "name": comp.name})
            params = ET.SubElement(pset, qualified("ssv:Parameters"))
            for name, value in start_values.items():
                p = ET.SubElement(params, qualified("ssv:Parameter"), {"name": name})
                kind, text = ssv_value(types[name], value)
                ET.SubElement(p, qualified(f"ssv:{kind}"), {"value": text})
    connections = ET.SubElement(system, qualified("ssd:Connections"))
    for c in scenario.connections:
        ET.SubElement(connections, qualified("ssd:Connection"), {"startElement": c.src, "startConnector": c.src_var,
                                                         "endElement": c.dst, "endConnector": c.dst_var})
    _run_annotations(ET.SubElement(system, qualified("ssd:Annotations")), scenario)
    if units:
        unit_defs = ET.SubElement(root, qualified("ssd:Units"))
        for name in sorted(units):
            u = ET.SubElement(unit_defs, qualified("ssc:Unit"), {"name": name})
            ET.SubElement(u, qualified("ssc:BaseUnit"), units[name])
    experiment = ET.SubElement(root, qualified("ssd:DefaultExperiment"), {"startTime": _number(float(scenario.start_time)),
                                                                   "stopTime": _number(float(scenario.stop_time))})
    # OMSimulator warns ("wrong/deprecated content") about a DefaultExperiment without its annotation
    oms = ET.SubElement(ET.SubElement(ET.SubElement(experiment, qualified("ssd:Annotations")), qualified("ssc:Annotation"),
                                      {"type": OMS_ANNOTATION_TYPE}), qualified("oms:Annotations"))
    ET.SubElement(oms, qualified("oms:SimulationInformation"),
                  {"resultFile": f"{scenario.name}_res.mat", "loggingInterval": "0", "bufferSize": "1"})
    ET.indent(root)
    xml = ET.tostring(root, "UTF-8", xml_declaration=True)
    target.parent.mkdir(parents=True, exist_ok=True)
    # written beside the target and renamed over it: a failure never leaves half an archive
    from ..files import replaced_atomically
    try:
        with replaced_atomically(target) as f, zipfile.ZipFile(f, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr(SSD, xml)
            for arcname, fmu in sources.items():
                z.write(fmu, arcname)
    except OSError as exc:
        if exc.filename is not None:  # (an FMU that cannot be read, the folder: the error names it)
            raise
        raise OSError(exc.errno, exc.strerror or str(exc), str(target)) from None  # (a full disk: name the file)
    return target


def ssp_type_of(fmi_type):
    """The SSP 1.0 type of a variable type of FMI 2.0 or 3.0 (SSP 1.0 knows FMI 2.0's: an FMI 3.0
    Float64 is a Real, an Int32 an Integer, ...)."""
    from ..sim.fmi_types import lookup
    if fmi_type in ("Real", "Integer", "Boolean", "String", "Enumeration"):
        return fmi_type
    kind = lookup(fmi_type)
    if kind is None:
        raise SspError(f"an FMI {fmi_type} variable has no SSP 1.0 type")
    return {"real": "Real", "integer": "Integer", "boolean": "Boolean", "string": "String"}[kind.kind]


def ssv_value(fmi_type, value):
    """(ssv element, value text) of a parameter value of an FMI type.  An Enumeration's value is
    written as its FMI value, an ``ssv:Integer`` (our reader and the FMU take the number)."""
    if fmi_type == "Boolean":
        return "Boolean", "true" if value else "false"
    if fmi_type == "String":
        return "String", str(value)
    if fmi_type in ("Integer", "Enumeration"):
        return "Integer", str(int(value))
    return "Real", _number(float(value))


def _archive_name(fmu, sources, by_digest):
    """The archive member of an FMU: ``resources/<file name>``, shared by components that use the
    same file content, and made unique (``<stem>_<digest>``) for different FMUs with one name."""
    from ..sim.loaded import file_digest
    digest = file_digest(fmu)
    if digest in by_digest:
        return by_digest[digest]
    name = f"resources/{Path(fmu).name}"
    if name in sources:
        name = f"resources/{Path(fmu).stem}_{digest[:12]}{Path(fmu).suffix}"
    sources[name], by_digest[digest] = fmu, name
    return name
