"""SSP 1.0 (System Structure and Parameterization): the format's names, and reading an archive back
into a scenario's structure (:func:`read_ssp`); writing one is :mod:`.ssp_export`'s.

An exported ``.ssp`` is a zip with ``SystemStructure.ssd`` and the FMUs under ``resources/``.
The SSD holds the components, their connectors (inputs, outputs, parameters with types and
units), the connections, the parameter values as inline ``ssv:ParameterSet`` bindings (with the
start values of the connected inputs, their values at the end of the initialization: read back,
they must be those, the connections give them), and a ``DefaultExperiment``.  The system carries two annotations, as XML elements (SSP 1.0 allows no
text content in an annotation):

1. OMSimulator's own (type ``org.openmodelica``, first, since OMSimulator reads only the first
   annotation of a system): ``oms:SimulationInformation/oms:FixedStepMaster`` with the step,
   which tells it the system is a fixed-step (weakly coupled) co-simulation;
2. ours (type :data:`ANNOTATION_TYPE`): one ``dfmu:Run`` element with what SSP has no element
   for (master algorithm, step, recorded variables, stop condition), so that scenario -> SSP ->
   run reproduces the scenario's run.

Other tools ignore both.
"""
from __future__ import annotations

import atexit
import math
import os
import shutil
import tempfile
import zipfile
import xml.etree.ElementTree as ET
from pathlib import Path
from urllib.parse import urlparse
from ..errors import SspError

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    # OMSimulator matches element names with their prefix (pugixml): the prefix must be "oms"
    "oms": "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd",
    "dfmu": "urn:dipole-fmu:ssp-run:1",
}
ANNOTATION_TYPE = "org.dipole-fmu.run"
OMS_ANNOTATION_TYPE = "org.openmodelica"
#: the value of a stop condition's tolerances, in the order of :class:`~dipole_fmu.scenario.StopCondition`
STOP_TOLERANCES = ("position_tolerance", "heading_tolerance", "tolerance")
SSD = "SystemStructure.ssd"
#: the key of :func:`read_ssp`'s dictionary that holds the start values its bindings give connected
#: inputs, by ``(component, input)`` (not a scenario key: the loader takes it out and checks them)
CONNECTED_STARTS = "connected_starts"

for _prefix, _uri in NS.items():
    ET.register_namespace(_prefix, _uri)


def qualified(tag):
    prefix, name = tag.split(":")
    return f"{{{NS[prefix]}}}{name}"


def _read_run_annotation(run, where):
    """The scenario keys held by our ``dfmu:Run`` element."""
    def number(el, key):
        try:
            return float(el.get(key))
        except (TypeError, ValueError):
            raise SspError(f"{where}: {SSD}: dfmu:{el.tag.split('}')[1]}: attribute {key!r} must be a number, "
                           f"got {el.get(key)!r}") from None
    sim, raw = {"master": run.get("master", "gauss-seidel")}, {}
    if run.get("step") is not None:
        sim["step"] = number(run, "step")
    if run.get("description") is not None:
        raw["description"] = run.get("description")
    versions = {el.get("name"): el.get("fmiVersion") for el in run.iterfind(qualified("dfmu:Component"))}
    for name, version in versions.items():
        if version not in ("2.0", "3.0"):
            raise SspError(f"{where}: {SSD}: dfmu:Component {name!r}: fmiVersion must be 2.0 or 3.0, got {version!r}")
    if versions:
        raw["fmi_versions"] = versions
    outputs = [el.get("variable") for el in run.iterfind(qualified("dfmu:Output"))]
    if outputs:
        raw["output"] = {"variables": outputs}
    if run.get("outputInterval") is not None:
        raw.setdefault("output", {})["interval"] = number(run, "outputInterval")
    if run.get("outputFormat") is not None:
        raw.setdefault("output", {})["format"] = run.get("outputFormat")
    stop = run.find(qualified("dfmu:Stop"))
    if stop is not None:
        states = list(stop.iterfind(qualified("dfmu:State")))
        raw["stop"] = {"state": [el.get("variable") for el in states], "goal": [number(el, "goal") for el in states],
                       "accept_opposite_heading": stop.get("accept_opposite_heading") == "true"}
        raw["stop"].update({k: number(stop, k) for k in STOP_TOLERANCES if stop.get(k) is not None})
    return sim, raw


#: What reading an SSP may cost at the most: the SSD, one FMU, and all that is extracted.
MAX_SSD_BYTES = 16 << 20
MAX_FMU_BYTES = 512 << 20
MAX_EXTRACTED_BYTES = 1 << 30

_EXTRACTIONS = []


def remove_extractions():
    """Remove the folders SSP archives were extracted to (also registered with atexit)."""
    while _EXTRACTIONS:
        shutil.rmtree(_EXTRACTIONS.pop(), ignore_errors=True)


atexit.register(remove_extractions)


def _member(archive, name, where):
    """The zip member an SSD refers to: a relative path inside the archive, or None."""
    if not name or name.startswith(("/", "\\")) or ":" in name.split("/")[0]:
        return None
    parts = [p for p in name.replace("\\", "/").split("/") if p not in ("", ".")]
    if ".." in parts:
        return None
    member = "/".join(parts)
    try:
        return archive.getinfo(member)
    except KeyError:
        raise SspError(f"{where}: {name!r} is not in the archive") from None


def _read_member(archive, info, limit, where):
    """A member's bytes, refused beyond ``limit`` (checked while reading, not only in the header)."""
    if info.file_size > limit:
        raise SspError(f"{where}: {info.filename} is {info.file_size:,} bytes, more than the {limit:,} allowed")
    with archive.open(info) as f:
        data = f.read(limit + 1)
    if len(data) > limit:
        raise SspError(f"{where}: {info.filename} is more than the {limit:,} bytes allowed")
    return data


class _Reader:
    """One SSP archive being read: its SSD, and the members extracted so far (within the limits)."""

    def __init__(self, path, archive, folder, allow_external_fmus):
        self.path, self.where, self.archive, self.folder = path, str(path), archive, folder
        self.allow_external_fmus = allow_external_fmus
        self.extracted = 0
        self.done = {}

    def extract(self, info):
        if self.extracted + info.file_size > MAX_EXTRACTED_BYTES:
            raise SspError(f"{self.where}: the FMUs it references exceed {MAX_EXTRACTED_BYTES:,} bytes")
        data = _read_member(self.archive, info, MAX_FMU_BYTES, self.where)
        self.extracted += len(data)
        target = self.folder / info.filename
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(data)
        return target

    def fmu(self, component, source):
        """The FMU file of a component's ``source``: from the archive, or outside it only if allowed."""
        info = _member(self.archive, source, f"{self.where}: component {component}")
        if info is not None:
            if info.filename not in self.done:  # one member used by several components: once
                self.done[info.filename] = self.extract(info)
            return self.done[info.filename]
        from urllib.request import url2pathname  # (urllib.request: 20 ms of imports a run does not need)
        outside = Path(url2pathname(urlparse(source).path) if source.startswith("file:") else source)
        if not self.allow_external_fmus:
            raise SspError(f"{self.where}: component {component}: source {source!r} is outside the archive; "
                           "an SSP's FMUs come from inside it (run with --allow-external-fmus to load it anyway)")
        outside = outside if outside.is_absolute() else self.path.parent / outside
        if not outside.is_file():
            raise SspError(f"{self.where}: component {component}: no FMU at {outside}")
        return outside

    def number(self, text, what, integer=False):
        try:
            value = int(text) if integer else float(text)
        except (TypeError, ValueError):
            kind = "an Integer" if integer else "a number"
            raise SspError(f"{self.where}: {SSD}: {what}: expected {kind}, got {text!r}") from None
        if not integer and not math.isfinite(value):
            raise SspError(f"{self.where}: {SSD}: {what}: expected a finite number, got {text!r}")
        return value

    def parameters(self, component, element):
        """Parameter values of a component's bindings: inline ``ssv:ParameterSet`` or ``.ssv`` files."""
        values = {}
        for binding in element.iterfind(f"{qualified('ssd:ParameterBindings')}/{qualified('ssd:ParameterBinding')}"):
            if binding.find(qualified("ssd:ParameterMapping")) is not None:
                raise SspError(f"{self.where}: {SSD}: component {component}: parameter mappings (ssm) are not "
                               "supported; give the values directly")
            source = binding.get("source")
            if source is None:
                sets = binding.iterfind(f"{qualified('ssd:ParameterValues')}/{qualified('ssv:ParameterSet')}")
            else:  # an .ssv file in the archive
                info = _member(self.archive, source, f"{self.where}: component {component}")
                if info is None:
                    raise SspError(f"{self.where}: component {component}: parameter file {source!r} is outside "
                                   "the archive")
                try:
                    sets = [ET.fromstring(_read_member(self.archive, info, MAX_SSD_BYTES, self.where))]
                except (ET.ParseError, LookupError, ValueError) as exc:  # LookupError: unknown encoding
                    raise SspError(f"{self.where}: {source}: invalid XML: {exc}") from None
            prefix = binding.get("prefix", "")
            for pset in sets:
                for p in pset.iterfind(f"{qualified('ssv:Parameters')}/{qualified('ssv:Parameter')}"):
                    name = p.get("name", "")
                    what = f"parameter {component}.{name}"
                    value = next(iter(p), None)
                    if not name or value is None or value.get("value") is None:
                        raise SspError(f"{self.where}: {SSD}: {what} has no name or no value")
                    kind, text = value.tag.split("}")[-1], value.get("value")
                    if kind == "Boolean":
                        if text not in ("true", "false", "1", "0"):
                            raise SspError(f"{self.where}: {SSD}: {what}: expected true or false, got {text!r}")
                        parsed = text in ("true", "1")
                    elif kind == "String":
                        parsed = text
                    elif kind in ("Real", "Integer"):
                        parsed = self.number(text, what, integer=kind == "Integer")
                    else:
                        raise SspError(f"{self.where}: {SSD}: {what}: {kind} values are not supported")
                    name = name[len(prefix):] if prefix and name.startswith(prefix) else name
                    if name in values:  # (which one would count is no SSP rule: neither)
                        raise SspError(f"{self.where}: {SSD}: parameter {component}.{name} is given twice")
                    values[name] = parsed
        return values


def read_ssp(path, allow_external_fmus=False):
    """Read an SSP archive into the scenario dictionary that :func:`scenario_from_dict` takes.

    The start values its bindings give inputs that connections drive are under
    :data:`CONNECTED_STARTS`, not among the components' parameters. Only what the SSD references is extracted (the FMUs, ``.ssv`` parameter files), within
    :data:`MAX_SSD_BYTES`, :data:`MAX_FMU_BYTES` and :data:`MAX_EXTRACTED_BYTES`, into a temporary
    folder that lives until the process ends (removed at once if reading fails).  An FMU outside
    the archive is refused unless ``allow_external_fmus``.

    Returns
    -------
    dict
    """
    path = Path(path)
    if not path.is_file():
        raise SspError(f"{path}: no such SSP file")
    from ..sim.loaded import SSP_PREFIX  # (named by this process: removed by the next, should this one be killed)
    folder = Path(tempfile.mkdtemp(prefix=f"{SSP_PREFIX}{os.getpid()}_"))
    try:
        with zipfile.ZipFile(path) as archive:
            raw = _read(_Reader(path, archive, folder, allow_external_fmus))
    except zipfile.BadZipFile:
        shutil.rmtree(folder, ignore_errors=True)
        raise SspError(f"{path}: not an SSP archive (not a zip file)") from None
    except BaseException:
        shutil.rmtree(folder, ignore_errors=True)
        raise
    _EXTRACTIONS.append(folder)
    return raw


def _read(reader):
    where = reader.where
    try:
        info = reader.archive.getinfo(SSD)
    except KeyError:
        raise SspError(f"{where}: no {SSD} in the archive") from None
    try:
        root = ET.fromstring(_read_member(reader.archive, info, MAX_SSD_BYTES, where))
    except (ET.ParseError, LookupError, ValueError) as exc:  # LookupError: an unknown encoding
        raise SspError(f"{where}: {SSD}: invalid XML: {exc}") from None
    system = root.find(qualified("ssd:System"))
    if system is None:
        raise SspError(f"{where}: {SSD}: no ssd:System")
    raw = {"name": root.get("name", reader.path.stem), "components": {}, "connections": []}
    for comp in system.iterfind(f"{qualified('ssd:Elements')}/{qualified('ssd:Component')}"):
        name, source = comp.get("name"), comp.get("source")
        if not name or not source:
            raise SspError(f"{where}: {SSD}: ssd:Component needs 'name' and 'source'")
        if name in raw["components"]:
            raise SspError(f"{where}: {SSD}: component name {name!r} is used twice")
        raw["components"][name] = {"fmu": str(reader.fmu(name, source)), "parameters": reader.parameters(name, comp)}
    for i, c in enumerate(system.iterfind(f"{qualified('ssd:Connections')}/{qualified('ssd:Connection')}")):
        missing = [k for k in ("startElement", "startConnector", "endElement", "endConnector") if not c.get(k)]
        if missing:  # a connection to the system's own connectors has no element: not supported
            raise SspError(f"{where}: {SSD}: connection {i}: no {missing[0]} (connections to the system's own "
                           "connectors are not supported)")
        raw["connections"].append({"from": f"{c.get('startElement')}.{c.get('startConnector')}",
                                   "to": f"{c.get('endElement')}.{c.get('endConnector')}"})
    # a binding's value of an input a connection drives is a start value the connection replaces at
    # initialization (an exported archive has the consistent ones, for OMSimulator: ssp_export): set
    # apart, for the loader to check that it is the consistent one (:data:`CONNECTED_STARTS`)
    driven = {(c.get("endElement"), c.get("endConnector"))
              for c in system.iterfind(f"{qualified('ssd:Connections')}/{qualified('ssd:Connection')}")}
    raw[CONNECTED_STARTS] = {}
    for name, comp in raw["components"].items():
        raw[CONNECTED_STARTS].update({(name, k): v for k, v in comp["parameters"].items() if (name, k) in driven})
        comp["parameters"] = {k: v for k, v in comp["parameters"].items() if (name, k) not in driven}
    sim = {}
    experiment = root.find(qualified("ssd:DefaultExperiment"))
    if experiment is not None:
        for attr, key in (("startTime", "start_time"), ("stopTime", "stop_time")):
            if experiment.get(attr) is not None:
                sim[key] = reader.number(experiment.get(attr), f"ssd:DefaultExperiment {attr}")
    for annotation in system.iterfind(f"{qualified('ssd:Annotations')}/{qualified('ssc:Annotation')}"):
        run = annotation.find(qualified("dfmu:Run"))
        if annotation.get("type") == ANNOTATION_TYPE and run is not None:
            run_sim, run_raw = _read_run_annotation(run, where)
            sim.update(run_sim)
            for name, version in run_raw.pop("fmi_versions", {}).items():
                if name not in raw["components"]:
                    raise SspError(f"{where}: {SSD}: dfmu:Component {name!r}: the system has no component of that "
                                   f"name (it has: {', '.join(raw['components']) or 'none'})")
                raw["components"][name]["fmi"] = version  # the loader checks the FMU is of that version
            raw.update(run_raw)
    raw["simulation"] = sim
    return raw
