"""Build the native FMUs: the same models in C, generated from the same sources, no Python inside.

For each FMU the build

1. generates the C it needs: ``formulas.c``/``formulas.h`` from :mod:`dipole_fmu.packaging.codegen` (the
   sympy graph the library's Python is printed from), and ``model_config.h`` and
   ``model_variables.c`` from the model's variable declaration (:attr:`FmuModel.interface`), so
   that value references, types, causality and start values are those of the pythonfmu FMU;
2. copies the hand-written C of ``fmu_src/native/`` beside them: the FMI layer, co-simulation and
   Model Exchange (``instance.c``, the same for both FMI versions) under the thin layer of the FMI version
   (``fmi2_functions.c`` or ``fmi3_functions.c``), the branch logic (``branch_logic.c``) and the model
   (its declaration's ``c_sources``), and fmpy's headers of that version, into the FMU's ``sources/``
   (declared in ``<SourceFiles>`` for FMI 2.0, in ``sources/buildDescription.xml`` for FMI 3.0, so
   that a user on another platform can compile the FMU);
3. compiles them for each platform (:mod:`.platforms`: FMI 2.0's linux64, win64, darwin64 and, as
   an FMU of its own, aarch64-linux; FMI 3.0's five platform tuples in one FMU) with
   ``-ffp-contract=off`` and no ``-ffast-math`` (the doubles are those of the Python); each binary
   exports the FMI functions only, and the Linux ones link libc and libm only;
4. writes the modelDescription from the same declaration (:mod:`.model_description`) and
   validates the FMU with ``fmpy.validate_fmu``.

A model has the same name in both backends (modelName, modelIdentifier and file name): they are
one model, whose results agree (tested), so one reference result per model name serves both.
The backend is told by the ``generationTool`` and the folder: ``dipole-fmu build --backend
native`` writes ``out/fmus/native/<model>.fmu``, with ``--fmi 3`` ``out/fmus/fmi3/native/<model>.fmu``.
"""
from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
import uuid
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

from .. import __version__
from ..fmu.interface import FIRST_VALUE_REFERENCE, INPUT, INTEGER, LOCAL, OUTPUT, PARAMETER, value_references
from ..fmu.models import MODELS
from .common import FMUS_BY_NAME, BuildError, fmu_source_dir, place, seal
from .documentation import fmu_documentation
from .model_description import complete_model_description
from .platforms import HOST_PLATFORM, PLATFORMS_BY_FMI

#: hand-written C shared by every native FMU, and the FMI layer and fmpy's headers of each version
COMMON_SOURCES = ("instance.c", "branch_logic.c")
COMMON_HEADERS = ("model.h", "instance.h", "branch_logic.h", "controller.h")
FMI_LAYER = {2: "fmi2_functions.c", 3: "fmi3_functions.c"}
FMI_LAYER_HEADERS = {2: ("fmi2_not_provided.h",), 3: ("fmi3_not_provided.h",)}
FMI_HEADERS = {2: ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"),
               3: ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h")}
FMI_VERSIONS = tuple(FMI_LAYER)
GENERATION_TOOL = f"dipole-fmu {__version__} (native C)"

_CAUSALITY = {INPUT: "CAUSALITY_INPUT", OUTPUT: "CAUSALITY_OUTPUT", PARAMETER: "CAUSALITY_PARAMETER",
              LOCAL: "CAUSALITY_LOCAL"}


def native_source_dir():
    """``fmu_src/native`` (installed as ``dipole_fmu/fmu_src/native``)."""
    return fmu_source_dir() / "native"


def fmi_headers_dir():
    """fmpy's copy of the FMI 2.0 and 3.0 headers."""
    import fmpy
    return Path(fmpy.__file__).parent / "c-code"


def _generator_files():
    """The Python the generated C, its start values and its compilation come from (part of the
    source digest): the build's modules, the models' declarations (``fmu/``) and the laws and plants
    they take their starts and formulas from (``core/``)."""
    package = Path(__file__).resolve().parents[1]
    return [package / rel for rel in ("packaging/codegen.py", "packaging/native.py", "packaging/model_description.py",
                                      "packaging/documentation.py", "packaging/platforms.py")] + sorted(
        p for folder in ("core", "fmu") for p in (package / folder).glob("*.py"))


def native_source_digest(model_name, fmi=2):
    """Content hash of everything that goes into one native FMU of FMI version ``fmi``."""
    h = hashlib.sha256(model_name.encode() + b"\0" + GENERATION_TOOL.encode() + b"\0" + str(fmi).encode() + b"\0")
    files = sorted(native_source_dir().glob("*.[ch]")) + _generator_files()
    files += [fmi_headers_dir() / n for n in FMI_HEADERS[fmi]]
    for path in files:
        h.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()


def guid(digest):
    """The GUID of a native FMU: derived from its source digest (a rebuild from the same sources
    gives the same FMU)."""
    return str(uuid.UUID(digest[:32]))


def _c_number(value):
    return repr(float(value if value is not None else 0.0))


def _c_value(model_class, name, state="s"):
    """The C expression of variable ``name``'s value in a ModelState ``state``."""
    var = next(v for v in model_class.interface if v.name == name)
    return f"{state}->{'integer' if var.type == INTEGER else 'real'}[VAR_{name}]"


def _vrs(names):
    return "{" + ", ".join(f"VAR_{n}" for n in names) + "}"


def plant_prototypes(model_class):
    """The C declarations of a plant's calls (model.h expands them once its types are defined): each
    takes what the Python function of the same name takes, doubles and ints, then ``out`` (the
    right-hand side: the state, the inputs and the step parameters)."""
    def c_type(name):
        var = next(v for v in model_class.interface if v.name == name)
        return "int" if var.type == INTEGER else "double"
    arguments = [f"{c_type(n)} {n}" for n in (*model_class.inputs, *model_class.step_parameters)]
    states = [f"double {n}" for n in model_class.states]
    found = [f"void {model_class.step.__name__}({', '.join(states + arguments)}, double dt, double *out);"]
    found.append(f"void {model_class.rhs.__name__}({', '.join(states + arguments)}, double *out);")
    found.append(f"void {model_class.jacobian.__name__}({', '.join(states + arguments)}, double *out);")
    if model_class.applied_jacobian is not None:
        found.append(f"void {model_class.applied_jacobian.__name__}({', '.join(arguments)}, double *out);")
    if model_class.applied is not None:
        found.append(f"void {model_class.applied.__name__}({', '.join(arguments)}, double *out);")
    if model_class.problems is not None:
        found.append(f"void {model_class.problems.__name__}(Problems *p, const ModelState *s);")
    if model_class.c_before_step is not None:
        found.append(f"void {model_class.c_before_step}(const ModelState *s, double t, double h, StepResult *result);")
    return found


def role_config(model_class):
    """The lines of ``model_config.h`` that the model's role takes from its declaration: a plant's
    state size, its variables and the C calls of its step (the function of the same name as the
    declaration's Python step), applied outputs and checks; a controller's command size, outputs,
    last branch and the output it remembers."""
    if model_class.role == "plant":
        step_arguments = [f"x[{i}]" for i in range(len(model_class.states))]
        step_arguments += [_c_value(model_class, n) for n in (*model_class.inputs, *model_class.step_parameters)]
        lines = [f"#define N_STATES {len(model_class.states)}", f"#define N_INPUTS {len(model_class.inputs)}",
                 f"#define PLANT_INITIAL {_vrs(model_class.initial_parameters)}",
                 f"#define PLANT_STATES {_vrs(model_class.states)}", f"#define PLANT_INPUTS {_vrs(model_class.inputs)}",
                 f"#define PLANT_STEP(x, s, h, next) {model_class.step.__name__}({', '.join(step_arguments)}, h, next)",
                 f"#define PLANT_RHS(x, s, dx) {model_class.rhs.__name__}({', '.join(step_arguments)}, dx)",
                 f"#define PLANT_JACOBIAN(x, s, J) {model_class.jacobian.__name__}({', '.join(step_arguments)}, J)",
                 f"#define N_CONTINUOUS_STATES {len(model_class.states)}", "#define N_EVENT_INDICATORS 0"]
        derivatives = [f"LOCAL_BASE + {i}" for i in range(len(model_class.states))]
        lines += [f"#define N_KNOWNS {len(model_class.states) + len(model_class.inputs)}",
                  f"#define KNOWNS {_vrs((*model_class.states, *model_class.inputs))}",
                  f"#define N_UNKNOWNS {2 * len(model_class.states) + len(model_class.applied_outputs)}",
                  "#define UNKNOWNS {" + ", ".join(derivatives + [f"VAR_{n}" for n in (*model_class.states,
                                                                                     *model_class.applied_outputs)]) + "}"]
        if model_class.applied is not None:
            arguments = [_c_value(model_class, n) for n in (*model_class.inputs, *model_class.step_parameters)]
            lines += [f"#define N_APPLIED {len(model_class.applied_outputs)}",
                      f"#define PLANT_APPLIED_OUTPUTS {_vrs(model_class.applied_outputs)}",
                      "#define PLANT_APPLIED_INITIAL {" + ", ".join(map(_c_number, model_class.applied_initial)) + "}",
                      f"#define PLANT_APPLIED(s, out) {model_class.applied.__name__}({', '.join(arguments)}, out)",
                      f"#define PLANT_APPLIED_JACOBIAN(s, out) {model_class.applied_jacobian.__name__}({', '.join(arguments)}, out)"]
        if model_class.problems is not None:
            lines.append(f"#define PLANT_PROBLEMS(p, s) {model_class.problems.__name__}(p, s)")
        if model_class.c_before_step is not None:
            lines.append(f"#define PLANT_BEFORE_STEP {model_class.c_before_step}")
        return lines + [f"#define PLANT_PROTOTYPES {' '.join(plant_prototypes(model_class))}"]
    if model_class.role == "controller":
        fields = model_class.command_type._fields
        reals = [f for f in fields if f != "branch"]
        memory = reals.index(model_class.remembers) if model_class.remembers else -1
        return [f"#define N_COMMAND {len(reals)}", f"#define COMMAND_OUTPUTS {_vrs(reals)}",
                f"#define LAST_BRANCH {max(model_class.branch_names())}", f"#define COMMAND_MEMORY {memory}",
                "#define N_CONTINUOUS_STATES 0", f"#define N_EVENT_INDICATORS {len(model_class.event_indicators)}",
                f"#define N_KNOWNS {len(model_class.state_inputs)}", f"#define KNOWNS {_vrs(model_class.state_inputs)}",
                f"#define N_UNKNOWNS {len(reals)}", f"#define UNKNOWNS {_vrs(reals)}"]
    raise BuildError(f"{model_class.model_name}: role {model_class.role!r} is neither controller nor plant")


def model_config(model_class, model_guid):
    """``model_config.h``: the model's name, GUID, variable indices (``VAR_<name>``, from 0), the value
    reference of index 0 (``FIRST_VALUE_REFERENCE``) and what its role takes from its declaration
    (:func:`role_config`)."""
    lines = [f"/* Generated by dipole_fmu.packaging.native from the declaration of {model_class.__name__} (do not edit). */",
             "#ifndef DIPOLE_MODEL_CONFIG_H", "#define DIPOLE_MODEL_CONFIG_H", "",
             f'#define MODEL_NAME "{model_class.model_name}"', f'#define MODEL_GUID "{model_guid}"',
             f"#define N_VARIABLES {len(model_class.interface)}", f"#define FIRST_VALUE_REFERENCE {FIRST_VALUE_REFERENCE}u"]
    lines += [f"#define VAR_{v.name} {index}" for index, v in enumerate(model_class.interface)]
    lines += role_config(model_class)
    return "\n".join(lines + ["", "#endif", ""])


def model_variables_source(model_class):
    """``model_variables.c``: the variable table by value reference."""
    rows = [f'    {{"{v.name}", {"TYPE_INTEGER" if v.type == INTEGER else "TYPE_REAL"}, {_CAUSALITY[v.causality]}, '
            f"VARIABILITY_{v.variability.upper()}, {_c_number(v.start)}}}," for v in model_class.interface]
    names = [f'"{v.name}", ' for v in model_class.model_exchange_locals()]
    return "\n".join([f"/* Generated by dipole_fmu.packaging.native from the declaration of {model_class.__name__} (do not edit). */",
                      '#include "model.h"', "", "const VariableInfo model_variables[N_VARIABLES] = {", *rows, "};", "",
                      "const char *const local_names[N_LOCALS + 1] = {" + "".join(names) + "NULL};", ""])


def build_description(model_name, c_files):
    """FMI 3.0's ``sources/buildDescription.xml``: the C files of one build configuration."""
    root = ET.Element("fmiBuildDescription", {"fmiVersion": "3.0"})
    config = ET.SubElement(root, "BuildConfiguration", {"modelIdentifier": model_name})
    files = ET.SubElement(config, "SourceFileSet", {"language": "C99"})
    for name in c_files:
        ET.SubElement(files, "SourceFile", {"name": name})
    ET.SubElement(files, "IncludeDirectory", {"name": "."})
    ET.indent(root, "  ")
    return ET.tostring(root, "UTF-8", xml_declaration=True) + b"\n"


def stage_sources(model_name, sources: Path, model_guid, fmi=2):
    """Write every source of one native FMU of FMI version ``fmi`` into ``sources``; returns the C
    files to compile."""
    from . import codegen

    sources.mkdir(parents=True, exist_ok=True)
    model_class = MODELS[model_name]
    generated = {"formulas.c": codegen.c_source(), "formulas.h": codegen.c_header(),
                 "model_config.h": model_config(model_class, model_guid),
                 "model_variables.c": model_variables_source(model_class)}
    for name, text in generated.items():
        (sources / name).write_text(text)
    for name in (FMI_LAYER[fmi], *FMI_LAYER_HEADERS[fmi], *COMMON_SOURCES, *COMMON_HEADERS, *model_class.c_sources):
        shutil.copy2(native_source_dir() / name, sources / name)
    for name in FMI_HEADERS[fmi]:
        shutil.copy2(fmi_headers_dir() / name, sources / name)
    c_files = [FMI_LAYER[fmi], *COMMON_SOURCES, *model_class.c_sources, "formulas.c", "model_variables.c"]
    if fmi == 3:
        (sources / "buildDescription.xml").write_bytes(build_description(model_name, c_files))
    return c_files


def description_header(model_name, model_guid, c_files, fmi=2, model_exchange=True):
    """The modelDescription's header: what pythonfmu (pythonfmu3) writes for its FMUs, for the native
    binary, which implements Model Exchange beside co-simulation (FMI 2.0: with its SourceFiles; FMI
    3.0: an instantiation token, the sources are listed in sources/buildDescription.xml); without
    ``model_exchange``, the co-simulation one alone (a pythonfmu FMU's, as declared)."""
    version = {"fmiVersion": f"{fmi}.0", "modelName": model_name, "generationTool": GENERATION_TOOL,
               "variableNamingConvention": "structured"}
    cosim = {"modelIdentifier": model_name, "needsExecutionTool": "false"}
    if fmi == 3:
        root = ET.Element("fmiModelDescription", {**version, "instantiationToken": model_guid})
        if model_exchange:
            ET.SubElement(root, "ModelExchange", cosim)
        ET.SubElement(root, "CoSimulation", cosim)
    else:
        root = ET.Element("fmiModelDescription", {**version, "guid": model_guid, "numberOfEventIndicators": "0"})
        elements = [ET.SubElement(root, "ModelExchange", {**cosim, "canNotUseMemoryManagementFunctions": "true"})
                    ] if model_exchange else []
        elements.append(ET.SubElement(root, "CoSimulation", {**cosim, "canInterpolateInputs": "false",
                                                             "canNotUseMemoryManagementFunctions": "true"}))
        for element in elements:
            if c_files:  # (none: a description made from the declaration alone, no FMU's)
                files = ET.SubElement(element, "SourceFiles")
                for name in c_files:
                    ET.SubElement(files, "File", {"name": name})
    categories = ET.SubElement(root, "LogCategories")
    for status in ("Warning", "Discard", "Error", "Fatal"):
        ET.SubElement(categories, "Category", {"name": f"logStatus{status}",
                                               "description": f"Log messages with fmi{fmi}{status} status."})
    ET.SubElement(categories, "Category", {"name": "logAll", "description": "Log all messages."})
    variables = ET.SubElement(root, "ModelVariables")
    vrs = value_references(MODELS[model_name].interface)
    for var in MODELS[model_name].interface:  # the names and value references the XML is completed from
        ET.SubElement(variables, "Float64" if fmi == 3 else "ScalarVariable",
                      {"name": var.name, "valueReference": str(vrs[var.name])})
    return ET.tostring(root, "UTF-8")


def choose_platforms(platforms=None, fmi=2):
    """The platforms of FMI version ``fmi`` to build and those skipped (name -> why).

    ``None``: every platform whose toolchain is here (this machine's must be); a list: exactly
    those, each of which must be buildable (:class:`BuildError` naming what to install otherwise)."""
    known = PLATFORMS_BY_FMI[fmi]
    if platforms is None:
        skipped = {name: p.missing() for name, p in known.items() if p.missing()}
        if HOST_PLATFORM[fmi] in skipped:
            raise BuildError(skipped[HOST_PLATFORM[fmi]])
        return [name for name in known if name not in skipped], skipped
    for name in platforms:
        if name not in known:
            raise BuildError(f"unknown FMI {fmi}.0 platform {name!r}; choose from {', '.join(known)}")
        reason = known[name].missing()
        if reason:
            raise BuildError(f"platform {name} cannot be built here: {reason}")
    return list(dict.fromkeys(platforms)), {}


def build_native_fmu(model_name, out_dir, platforms=None, report=None, fmi=2):
    """Build one native FMU of FMI version ``fmi`` (2 or 3) into ``out_dir`` for ``platforms``
    (:func:`choose_platforms`).

    FMI 2.0: the linux64, win64 and darwin64 binaries go into ``out_dir/<model_name>.fmu``; an
    aarch64-linux binary into its own FMU, ``out_dir/aarch64-linux/<model_name>.fmu`` (in its
    binaries/linux64). FMI 3.0: every platform tuple into ``out_dir/<model_name>.fmu``.
    Every binary is compiled in this call from the same staged sources; ``report(line)`` hears
    what was built and what was skipped and why.

    Returns
    -------
    list of pathlib.Path
        The FMUs written.
    """
    chosen, skipped = choose_platforms(platforms, fmi)
    known = PLATFORMS_BY_FMI[fmi]
    digest = native_source_digest(model_name, fmi)
    model_guid = guid(digest)
    out_dir = Path(out_dir)
    written = []
    with tempfile.TemporaryDirectory(prefix="dipole_fmu_build_native_") as tmp:
        sources = Path(tmp) / "sources"
        c_files = stage_sources(model_name, sources, model_guid, fmi)
        # the platforms' compilers run side by side (each is a process of its own)
        from concurrent.futures import ThreadPoolExecutor
        with ThreadPoolExecutor(max_workers=max(1, min(len(chosen), os.cpu_count() or 1))) as pool:
            compiled = {name: pool.submit(known[name].compile, sources, c_files,
                                          Path(tmp) / f"{name}{known[name].suffix}", f"{model_name}{known[name].suffix}")
                        for name in chosen}
            binaries = {name: future.result() for name, future in compiled.items()}
        together = [n for n in chosen if not known[n].separate]
        groups = ([(together, out_dir)] if together else []) + [
            ([n], out_dir / n) for n in chosen if known[n].separate]
        for names, folder in groups:
            written.append(_package(model_name, model_guid, digest, sources, c_files,
                                    {n: binaries[n] for n in names}, folder, Path(tmp), fmi))
    if report is not None:
        for path, names in zip(written, [names for names, _ in groups]):
            report(f"built {path} ({', '.join(names)})")
        for name, why in skipped.items():
            report(f"skipped {model_name} for {name}: {why}")
    return written


def _package(model_name, model_guid, digest, sources, c_files, binaries, folder, tmp, fmi=2):
    """One FMU: sources, the given binaries, modelDescription, build record; validated."""
    from fmpy.validation import validate_fmu

    description = MODELS[model_name].description
    if fmi == 2 and "aarch64-linux" in binaries:
        description += " (aarch64 Linux binary, in binaries/linux64)"
    stage = tmp / f"fmu_{'_'.join(binaries)}"
    shutil.copytree(sources, stage / "sources")
    for name, binary in binaries.items():
        platform = PLATFORMS_BY_FMI[fmi][name]
        target = stage / "binaries" / platform.folder / f"{model_name}{platform.suffix}"
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(binary, target)
    xml = complete_model_description(description_header(model_name, model_guid, c_files, fmi), MODELS[model_name],
                                     FMUS_BY_NAME[model_name].default_experiment, description)
    (stage / "modelDescription.xml").write_bytes(xml)
    info = {"model_name": model_name, "source_digest": digest, "backend": "native", "fmi_version": f"{fmi}.0",
            "platforms": list(binaries)}
    for name, data in fmu_documentation(MODELS[model_name], fmi, digest, "native").items():
        (stage / name).parent.mkdir(parents=True, exist_ok=True)
        (stage / name).write_bytes(data)
    target = tmp / f"{model_name}_{'_'.join(binaries)}.fmu"
    with zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as z:
        for path in sorted(stage.rglob("*")):
            if path.is_file():
                z.write(path, path.relative_to(stage).as_posix())
    seal(target, info)
    problems = validate_fmu(str(target))
    if problems:
        raise BuildError(f"{model_name}: the built native FMU does not validate: " + "; ".join(problems))
    return place(target, folder / f"{model_name}.fmu")
