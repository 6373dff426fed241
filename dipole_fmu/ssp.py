"""SSP 1.0 (System Structure and Parameterization): export a scenario, and read one back.

An exported ``.ssp`` is a zip with ``SystemStructure.ssd`` and the FMUs under ``resources/``.
The SSD holds the components, their connectors (inputs, outputs, parameters with types and
units), the connections, the parameter values as inline ``ssv:ParameterSet`` bindings, and a
``DefaultExperiment``.  What SSP has no element for (master algorithm, step, recorded
variables, stop condition) goes into an annotation of type :data:`ANNOTATION_TYPE`, so that
scenario -> SSP -> run reproduces the scenario's run; other tools ignore it.
"""
from __future__ import annotations

import atexit
import json
import shutil
import tempfile
import zipfile
import xml.etree.ElementTree as ET
from pathlib import Path
from xml.dom.minidom import parseString

from .fmi.interface import UNITS

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
}
ANNOTATION_TYPE = "org.dipole-fmu.run"
SSD = "SystemStructure.ssd"

for _prefix, _uri in NS.items():
    ET.register_namespace(_prefix, _uri)


def _q(tag):
    prefix, name = tag.split(":")
    return f"{{{NS[prefix]}}}{name}"


class SspError(ValueError):
    """An SSP file cannot be read; one line naming the file and the element."""


def _number(value):
    return repr(float(value)) if isinstance(value, float) else str(value)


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
    target = Path(target)
    if target.is_dir():
        raise IsADirectoryError(21, "is a directory, not an .ssp file to write", str(target))
    root = ET.Element(_q("ssd:SystemStructureDescription"), {"version": "1.0", "name": scenario.name})
    system = ET.SubElement(root, _q("ssd:System"), {"name": scenario.name, "description": scenario.description})
    elements = ET.SubElement(system, _q("ssd:Elements"))
    units, sources = set(), {}
    for comp in scenario.components:
        md = scenario.descriptions[comp.name]
        source = f"resources/{Path(comp.fmu).name}"
        sources[source] = comp.fmu
        el = ET.SubElement(elements, _q("ssd:Component"),
                           {"name": comp.name, "source": source, "type": "application/x-fmu-sharedlibrary"})
        connectors = ET.SubElement(el, _q("ssd:Connectors"))
        types = {}
        for v in md.modelVariables:
            if v.causality not in ("input", "output", "parameter"):
                continue
            types[v.name] = v.type
            c = ET.SubElement(connectors, _q("ssd:Connector"), {"name": v.name, "kind": v.causality})
            attrib = {}
            if v.type == "Real" and v.unit:
                attrib["unit"] = v.unit
                units.add(v.unit)
            ET.SubElement(c, _q(f"ssc:{v.type}"), attrib)
        if comp.start_values:
            bindings = ET.SubElement(el, _q("ssd:ParameterBindings"))
            binding = ET.SubElement(bindings, _q("ssd:ParameterBinding"))
            values = ET.SubElement(binding, _q("ssd:ParameterValues"))
            pset = ET.SubElement(values, _q("ssv:ParameterSet"), {"version": "1.0", "name": comp.name})
            params = ET.SubElement(pset, _q("ssv:Parameters"))
            for name, value in comp.start_values.items():
                p = ET.SubElement(params, _q("ssv:Parameter"), {"name": name})
                kind = "Integer" if types.get(name) == "Integer" else "Real"
                ET.SubElement(p, _q(f"ssv:{kind}"), {"value": _number(int(value) if kind == "Integer" else float(value))})
    connections = ET.SubElement(system, _q("ssd:Connections"))
    for c in scenario.connections:
        ET.SubElement(connections, _q("ssd:Connection"), {"startElement": c.src, "startConnector": c.src_var,
                                                         "endElement": c.dst, "endConnector": c.dst_var})
    if units:
        unit_defs = ET.SubElement(root, _q("ssd:Units"))
        for name in sorted(units):
            u = ET.SubElement(unit_defs, _q("ssc:Unit"), {"name": name})
            ET.SubElement(u, _q("ssc:BaseUnit"), {k: str(e) for k, e in UNITS.get(name, {}).items()})
    ET.SubElement(root, _q("ssd:DefaultExperiment"), {"startTime": _number(float(scenario.start_time)),
                                                      "stopTime": _number(float(scenario.stop_time))})
    annotations = ET.SubElement(root, _q("ssd:Annotations"))
    annotation = ET.SubElement(annotations, _q("ssc:Annotation"), {"type": ANNOTATION_TYPE})
    run = {"master": scenario.master, "step": scenario.step,
           "output": [f"{c}.{v}" for c, v in scenario.record], "description": scenario.description}
    if scenario.stop is not None:
        s = scenario.stop
        run["stop"] = {k: v for k, v in {
            "state": s.state, "goal": s.goal, "position_tolerance": s.position_tolerance,
            "heading_tolerance": s.heading_tolerance, "tolerance": s.tolerance,
            "accept_opposite_heading": s.accept_opposite_heading}.items() if v is not None}
    annotation.text = json.dumps(run)
    xml = parseString(ET.tostring(root, "UTF-8")).toprettyxml(indent="  ", encoding="UTF-8")
    target.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr(SSD, xml)
        for arcname, fmu in sources.items():
            z.write(fmu, arcname)
    return target


_EXTRACTIONS = []


def remove_extractions():
    """Remove the folders SSP archives were extracted to (also registered with atexit)."""
    while _EXTRACTIONS:
        shutil.rmtree(_EXTRACTIONS.pop(), ignore_errors=True)


atexit.register(remove_extractions)


def _extract(path):
    tmp = Path(tempfile.mkdtemp(prefix="dipole_fmu_ssp_"))
    _EXTRACTIONS.append(tmp)
    try:
        with zipfile.ZipFile(path) as z:
            z.extractall(tmp)
    except zipfile.BadZipFile:
        raise SspError(f"{path}: not an SSP archive (not a zip file)") from None
    return tmp


def read_ssp(path):
    """Read an SSP archive into the scenario dictionary that :func:`scenario_from_dict` takes.

    The FMUs are extracted to a temporary folder that lives until the process ends.

    Returns
    -------
    dict
    """
    path = Path(path)
    where = str(path)
    if not path.is_file():
        raise SspError(f"{where}: no such SSP file")
    base = _extract(path)
    ssd = base / SSD
    if not ssd.is_file():
        raise SspError(f"{where}: no {SSD} in the archive")
    try:
        root = ET.parse(ssd).getroot()
    except ET.ParseError as exc:
        raise SspError(f"{where}: {SSD}: invalid XML: {exc}") from None
    system = root.find(_q("ssd:System"))
    if system is None:
        raise SspError(f"{where}: {SSD}: no ssd:System")
    raw = {"name": root.get("name", path.stem), "components": {}, "connections": []}
    for comp in system.iterfind(f"{_q('ssd:Elements')}/{_q('ssd:Component')}"):
        name, source = comp.get("name"), comp.get("source")
        if not name or not source:
            raise SspError(f"{where}: {SSD}: ssd:Component needs 'name' and 'source'")
        params = {}
        for p in comp.iterfind(f".//{_q('ssv:Parameter')}"):
            value = next(iter(p), None)
            if value is None or value.get("value") is None:
                raise SspError(f"{where}: {SSD}: parameter {name}.{p.get('name')} has no value")
            kind = value.tag.split("}")[1]
            params[p.get("name")] = int(value.get("value")) if kind == "Integer" else float(value.get("value"))
        raw["components"][name] = {"fmu": str((base / source).resolve()), "parameters": params}
    for c in system.iterfind(f"{_q('ssd:Connections')}/{_q('ssd:Connection')}"):
        raw["connections"].append({"from": f"{c.get('startElement')}.{c.get('startConnector')}",
                                   "to": f"{c.get('endElement')}.{c.get('endConnector')}"})
    sim = {}
    experiment = root.find(_q("ssd:DefaultExperiment"))
    if experiment is not None:
        if experiment.get("startTime") is not None:
            sim["start_time"] = float(experiment.get("startTime"))
        if experiment.get("stopTime") is not None:
            sim["stop_time"] = float(experiment.get("stopTime"))
    for annotation in root.iterfind(f"{_q('ssd:Annotations')}/{_q('ssc:Annotation')}"):
        if annotation.get("type") == ANNOTATION_TYPE:
            try:
                run = json.loads(annotation.text or "{}")
            except ValueError:
                raise SspError(f"{where}: {SSD}: annotation {ANNOTATION_TYPE} is not valid JSON") from None
            sim["master"] = run.get("master", "gauss-seidel")
            if "step" in run:
                sim["step"] = run["step"]
            if "output" in run:
                raw["output"] = {"variables": run["output"]}
            if "stop" in run:
                raw["stop"] = run["stop"]
            if "description" in run:
                raw["description"] = run["description"]
    raw["simulation"] = sim
    return raw
