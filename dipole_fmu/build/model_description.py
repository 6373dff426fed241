"""Completion of pythonfmu's modelDescription.xml from a model's variable declaration.

pythonfmu writes no units, no InitialUnknowns and outputs without ``dependencies`` (which
FMI reads as "depends on every input": false algebraic loops for other masters); fmpy's
validator rejects such FMUs.  :func:`complete_model_description` keeps pythonfmu's header
(GUID, CoSimulation flags, log categories) and its value references, and rewrites
ModelVariables and ModelStructure from :attr:`FmuModel.interface`.
"""
from __future__ import annotations

import xml.etree.ElementTree as ET

from ..fmu.interface import INPUT, LOCAL, OUTPUT, PARAMETER, UNITS

#: Capability flags set on the CoSimulation element (the models implement their own state hooks).
COSIMULATION_FLAGS = {
    "canHandleVariableCommunicationStepSize": "true",
    "canGetAndSetFMUstate": "true",
    "canSerializeFMUstate": "true",
    "canBeInstantiatedOnlyOncePerProcess": "false",
}


class ModelDescriptionError(RuntimeError):
    """pythonfmu's XML does not match the model's declaration."""


def _number(value):
    return repr(float(value)) if isinstance(value, float) else str(int(value))


def _scalar_variable(var, vr):
    attrib = {"name": var.name, "valueReference": str(vr), "description": var.description,
              "causality": var.causality, "variability": var.variability}
    if var.causality == OUTPUT:
        attrib["initial"] = "calculated"
    elif var.causality in (PARAMETER, LOCAL):
        attrib["initial"] = "exact"
    sv = ET.Element("ScalarVariable", attrib)
    type_attrib = {}
    if var.start is not None:
        type_attrib["start"] = _number(var.start)
    if var.unit is not None:
        type_attrib["unit"] = var.unit
    if var.min is not None:
        type_attrib["min"] = _number(var.min)
    if var.max is not None:
        type_attrib["max"] = _number(var.max)
    ET.SubElement(sv, var.type, type_attrib)
    return sv


def _unit_definitions(interface):
    units = ET.Element("UnitDefinitions")
    for name in sorted({v.unit for v in interface if v.unit is not None}):
        unit = ET.SubElement(units, "Unit", {"name": name})
        ET.SubElement(unit, "BaseUnit", {k: str(e) for k, e in UNITS[name].items()})
    return units


def _model_structure(interface):
    index = {v.name: i + 1 for i, v in enumerate(interface)}
    structure = ET.Element("ModelStructure")
    outputs = ET.SubElement(structure, "Outputs")
    initial = ET.SubElement(structure, "InitialUnknowns")
    for var in interface:
        if var.causality != OUTPUT:
            continue
        for name in var.depends + var.initial_depends:
            expected = INPUT if name in var.depends else PARAMETER
            if name not in index or interface[index[name] - 1].causality != expected:
                raise ModelDescriptionError(f"output {var.name} depends on {name}, which is not an {expected}")
        deps = sorted(index[n] for n in var.depends)
        ET.SubElement(outputs, "Unknown", {"index": str(index[var.name]),
                                           "dependencies": " ".join(map(str, deps))})
        init_deps = sorted({index[n] for n in var.depends + var.initial_depends})
        ET.SubElement(initial, "Unknown", {"index": str(index[var.name]),
                                           "dependencies": " ".join(map(str, init_deps))})
    return structure


def complete_model_description(xml_bytes, model_class, default_experiment=None, description=None):
    """Rewrite pythonfmu's modelDescription for ``model_class``.

    Parameters
    ----------
    xml_bytes : bytes
        modelDescription.xml as written by pythonfmu.
    model_class : type
        The :class:`~dipole_fmu.fmu.models.FmuModel` subclass behind the FMU.
    default_experiment : dict or None
        Attributes of a DefaultExperiment element (startTime, stopTime, stepSize).
    description : str or None
        The FMU's description, if not the model's.

    Returns
    -------
    bytes
        The completed modelDescription.xml (UTF-8).
    """
    root = ET.fromstring(xml_bytes)
    interface = model_class.interface
    old = root.find("ModelVariables")
    names = [(sv.get("name"), int(sv.get("valueReference"))) for sv in old]
    expected = [(v.name, i) for i, v in enumerate(interface)]
    if names != expected:
        raise ModelDescriptionError(
            f"{model_class.model_name}: pythonfmu registered {names}, the declaration is {expected}")
    root.set("description", description or model_class.description)
    cosim = root.find("CoSimulation")
    for key, value in COSIMULATION_FLAGS.items():
        cosim.set(key, value)
    for tag in ("UnitDefinitions", "DefaultExperiment", "ModelVariables", "ModelStructure"):
        for el in root.findall(tag):
            root.remove(el)
    # FMI 2.0 element order: CoSimulation, UnitDefinitions, TypeDefinitions, LogCategories,
    # DefaultExperiment, VendorAnnotations, ModelVariables, ModelStructure.
    position = list(root).index(cosim) + 1
    root.insert(position, _unit_definitions(interface))
    if default_experiment:
        log_categories = root.find("LogCategories")
        after = list(root).index(log_categories) + 1 if log_categories is not None else position + 1
        root.insert(after, ET.Element("DefaultExperiment",
                                      {k: _number(v) for k, v in default_experiment.items()}))
    variables = ET.SubElement(root, "ModelVariables")
    for vr, var in enumerate(interface):
        variables.append(_scalar_variable(var, vr))
    root.append(_model_structure(interface))
    ET.indent(root, "  ")
    return ET.tostring(root, "UTF-8", xml_declaration=True) + b"\n"
