"""Reference results of every FMU we ship, in the FMI Cross-Check layout, and the check against them.

The FMI Cross-Check rules (v4.1) know FMI 1.0/2.0 and the platforms c-code, darwin64, linux32/64
and win32/64. :func:`write_tree` writes, for each built FMU,

    <DIR>/fmus/2.0/cs/<platform>/<tool>/<version>/<Model>/
        <Model>.fmu  <Model>_in.csv  <Model>_ref.csv  <Model>_ref.opt  ReadMe.md

with ``<tool>`` ``dipole-fmu-native`` or ``dipole-fmu-pythonfmu`` (the two backends are two
exporting tools) and the platforms each FMU has a binary for; FMI 3.0 FMUs and the aarch64 Linux
FMU, which the rules have no folder for, get the same file set in a parallel tree,
``<DIR>/beyond-rules/<fmi version>/cs/<platform or tuple>/...``.

The inputs (``_in.csv``) are piecewise constant: each value is held over a segment, and a change
is written as two rows with the same time (a step, as the rules ask). In the FMI 2.0 folders the
steps lie half a communication step away from the communication points, so that a host that
advances its time by repeated addition (the FMU Compliance Checker does) and interpolates linearly
reads the same value at every point as the exact grid does. FMI 3.0 hosts (fmusim) instead make a
step an input event and a communication point of its own: in the FMI 3.0 folders the steps lie on
communication points, where such a host applies the new value, as the reference does. The values
are poses and speeds well away from any branch switch. The
reference (``_ref.csv``, at most 10 variables, quoted header names, decimated to 1 MB) is what a
standalone host records: the outputs at t_k+1 after setting the inputs at t_k and stepping.
"""
from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

#: the run of every reference: StartTime, StopTime, StepSize and the RelTol the rules ask for
#: (a co-simulation FMU here has no solver: RelTol is the tolerance our check applies)
START, STOP, STEP = 0.0, 4.0, 1e-3
MAX_REF_BYTES = 1_000_000
MAX_REF_VARIABLES = 10
TOOLS = {"native": "dipole-fmu-native", "python": "dipole-fmu-pythonfmu"}

#: the held input values of each model, one tuple per segment of SEGMENT seconds
SEGMENT = 1.0
POSES = ((1.0, 0.5, 0.0), (-0.6, 1.2, 2.0), (0.3, -0.8, -2.5), (-1.5, -0.4, 0.7))
SPEEDS = ((0.5, 0.2), (-0.3, 1.0), (0.8, -0.6), (0.2, 0.0))
INPUTS = {
    "DipoleUnicycleController": (("x", "y", "theta"), POSES),
    "PolarUnicycleController": (("x", "y", "theta"), POSES),
    "DipoleBrockettController": (("x1", "x2", "x3"), ((1.0, 1.0, 1.0), (-0.5, 0.8, -0.3), (0.4, -1.2, 0.9),
                                                      (1.5, 0.2, -1.1))),
    "UnicyclePlant": (("u1", "u2"), SPEEDS),
    "BrockettPlant": (("u1", "u2"), SPEEDS),
}

#: the tolerance of the check against ``_ref.csv``, by backend and platform: the references are
#: computed on x86_64 Linux; another libm (wine's) differed by up to 3.7e-15 in the closed-loop runs
TOLERANCE = {"rtol": 1e-12, "atol": 1e-12}


def step_offset(fmi):
    """Where the inputs' steps lie after the communication points: half a step (FMI 2.0), on them (3.0)."""
    return STEP / 2 if fmi == 2 else 0.0


def input_rows(model_name, fmi=2):
    """(names, rows of the ``_in.csv``): each segment's values from its start, a step between
    segments :func:`step_offset` after a communication point."""
    names, values = INPUTS[model_name]
    rows, offset = [], step_offset(fmi)
    for i, value in enumerate(values):
        start = START if i == 0 else i * SEGMENT + offset
        rows.append((start, *value))
        end = STOP if i == len(values) - 1 else (i + 1) * SEGMENT + offset
        rows.append((end, *value))
    return names, rows


def inputs_at(model_name, t, fmi=2):
    """The held inputs at time ``t`` (right-continuous at each step)."""
    names, values = INPUTS[model_name]
    offset = step_offset(fmi)
    i = sum(t >= j * SEGMENT + offset - 1e-9 * STEP for j in range(1, len(values)))  # the steps at or before t
    return dict(zip(names, values[i]))


def reference_variables(model_description):
    """The recorded variables: the FMU's outputs (at most MAX_REF_VARIABLES)."""
    outputs = [v.name for v in model_description.modelVariables if v.causality == "output"]
    return outputs[:MAX_REF_VARIABLES]


def standalone_run(fmu_path, model_name, variables, start=START, stop=STOP, step=STEP, fmi=2):
    """What a standalone host records: (times, rows) of ``variables`` at every communication point,
    the inputs set at t_k before each doStep (the ``_in.csv`` values of FMI version ``fmi``'s tree)."""
    from ..sim.instance import FmuInstance

    n = round((stop - start) / step)
    times = start + step * np.arange(n + 1)
    rows = np.empty((n + 1, len(variables)))
    with FmuInstance(fmu_path, model_name) as f:
        f.initialize(start, stop, **(inputs_at(model_name, start, fmi) if model_name in INPUTS else {}))
        rows[0] = f.get(*variables)
        for k in range(n):
            if model_name in INPUTS:
                f.set(**inputs_at(model_name, times[k], fmi))
            f.doStep(times[k], step)
            rows[k + 1] = f.get(*variables)
    return times, rows


def _number(value):
    return repr(float(value)) if not float(value).is_integer() or abs(value) >= 1e16 else repr(int(value))


def csv_text(names, times, rows, quoted=True):
    """A cross-check CSV: a header of quoted names, time first, then one line per row."""
    q = (lambda s: f'"{s}"') if quoted else str
    lines = [",".join(q(n) for n in ("time", *names))]
    lines += [",".join([repr(float(t))] + [_number(v) for v in row]) for t, row in zip(times, rows)]
    return "\n".join(lines) + "\n"


def decimated(names, times, rows, limit=MAX_REF_BYTES):
    """Every n-th row (and the last) so that the CSV stays within ``limit`` bytes: n guessed from
    the size of the whole, raised until it fits (rows differ in length)."""
    text = csv_text(names, times, rows)
    size = len(text.encode())
    if size <= limit:
        return text, 1
    every = -(-size // limit)
    while True:
        keep = np.arange(0, len(times), every)
        if keep[-1] != len(times) - 1:
            keep = np.append(keep, len(times) - 1)
        text = csv_text(names, times[keep], rows[keep])
        if len(text.encode()) <= limit:
            return text, every
        every += 1


@dataclass
class TreeEntry:
    """One model folder of the tree."""

    folder: Path
    model_name: str
    backend: str
    platform: str
    fmi: int
    within_rules: bool


def platforms_of(fmu_path, fmi):
    """The binaries/ folders an FMU has."""
    import zipfile
    with zipfile.ZipFile(fmu_path) as z:
        return sorted({n.split("/")[1] for n in z.namelist() if n.startswith("binaries/") and n.count("/") >= 2})


def readme(entry, every, tool):
    rule = ("" if entry.within_rules else "\nThis folder is beyond the FMI Cross-Check rules v4.1 (which know FMI 1.0/2.0 "
            "and the platforms c-code, darwin64, linux32/64, win32/64): the same file set, in a parallel tree.\n")
    return f"""# {entry.model_name} ({tool}, FMI {entry.fmi}.0, {entry.platform})

Exported by dipole-fmu ({'native C, no Python inside' if entry.backend == 'native' else 'pythonfmu, embedding CPython'}).
{rule}
- `{entry.model_name}_in.csv`: piecewise-constant inputs, each change a step (two rows at one time)
  {'half a communication step between communication points' if entry.fmi == 2 else 'on a communication point (an FMI 3.0 host makes it an input event there)'}.
- `{entry.model_name}_ref.csv`: what a standalone host records (the outputs at t_k+1 after setting the
  inputs at t_k and stepping), computed on x86_64 Linux{'' if every == 1 else f', every {every}th point'}; one
  reference a model and FMI version, for both backends (they give the same values).
- `{entry.model_name}_ref.opt`: StartTime {START:g}, StopTime {STOP:g}, StepSize {STEP:g}.

Tolerance of the comparison with `{entry.model_name}_ref.csv`: |result - reference| <= {TOLERANCE['atol']:g} +
{TOLERANCE['rtol']:g} |reference| at every reference point ({'measured 0 here' if entry.platform in ('linux64', 'x86_64-linux') else 'the references come from x86_64 Linux: another libm may differ in the last digits'}).
Check with: `dipole-fmu cross-check --check {entry.folder.name}`.
"""


def write_tree(out_dir, fmus, backends=("native", "python"), fmi_versions=(2, 3), report=None):
    """Write the cross-check tree of the built-in FMUs under ``out_dir`` (``fmus``: a
    :class:`~dipole_fmu.build.backends.BuiltinFmus`, building what is missing); returns the
    :class:`TreeEntry` of every model folder written."""
    from .. import __version__
    from ..build.backends import FMUS, backend_dir
    from ..sim.loaded import load_fmu

    out_dir = Path(out_dir)
    entries = []
    references = {}  # one reference a model and FMI version, from its first FMU (native unless not asked for)
    for fmi in fmi_versions:
        for backend in backends:
            for source in FMUS:
                if not source.default:
                    continue
                name = source.model_name
                paths = [fmus.path(name, backend, fmi)]
                aarch64 = backend_dir(fmus.fmu_dir, backend, fmi) / "aarch64-linux" / f"{name}.fmu"
                if fmi == 2 and backend == "native" and aarch64.is_file():
                    paths.append(aarch64)
                if (name, fmi) not in references:
                    variables = reference_variables(load_fmu(paths[0]).model_description)
                    references[name, fmi] = decimated(variables, *standalone_run(paths[0], name, variables, fmi=fmi))
                ref, every = references[name, fmi]
                for path in paths:
                    for platform in platforms_of(path, fmi):
                        if path != paths[0]:
                            platform = "aarch64-linux"  # its binary is in binaries/linux64
                        within = fmi == 2 and platform in ("linux64", "win64", "darwin64")
                        root = out_dir / ("fmus" if within else "beyond-rules")
                        folder = root / f"{fmi}.0" / "cs" / platform / TOOLS[backend] / __version__ / name
                        if folder.exists():
                            shutil.rmtree(folder)
                        folder.mkdir(parents=True)
                        shutil.copy2(path, folder / f"{name}.fmu")
                        if name in INPUTS:
                            in_names, in_rows = input_rows(name, fmi)
                            (folder / f"{name}_in.csv").write_text(
                                csv_text(in_names, [r[0] for r in in_rows], [r[1:] for r in in_rows]))
                        (folder / f"{name}_ref.csv").write_text(ref)
                        (folder / f"{name}_ref.opt").write_text(
                            f"StartTime,{START!r}\nStopTime,{STOP!r}\nStepSize,{STEP!r}\nRelTol,{TOLERANCE['rtol']!r}\n")
                        entry = TreeEntry(folder, name, backend, platform, fmi, within)
                        (folder / "ReadMe.md").write_text(readme(entry, every, TOOLS[backend]))
                        entries.append(entry)
                        if report is not None:
                            report(f"wrote {folder}")
    return entries


def check_folder(folder, fmu_path=None):
    """Check an FMU (default: the folder's own) against a model folder of the tree: fmpy's
    cross-check validation of the folder (for one within the rules), then a standalone run of the
    FMU with the folder's inputs, compared with ``_ref.csv`` at the stated tolerance. Returns
    (problems, :class:`~dipole_fmu.testing.assertions.Comparison` or None)."""
    from ..sim.loaded import load_fmu
    from ..sim.results import Results
    from .assertions import compare_with_reference

    folder = Path(folder)
    name = folder.name
    problems = []
    if "beyond-rules" not in folder.parts:
        from fmpy.cross_check.validate_vendor_repo import validate_test_fmu
        problems += validate_test_fmu(str(folder))
    opts = dict(line.split(",", 1) for line in (folder / f"{name}_ref.opt").read_text().splitlines() if "," in line)
    start, stop, step = (float(opts[k]) for k in ("StartTime", "StopTime", "StepSize"))
    fmu_path = Path(fmu_path) if fmu_path is not None else folder / f"{name}.fmu"
    md = load_fmu(fmu_path).model_description
    from ..sim.results import read_results
    reference = read_results(folder / f"{name}_ref.csv")
    variables = list(reference.columns)
    known = {v.name for v in md.modelVariables}
    missing = [v for v in variables if v not in known]
    if missing:
        return problems + [f"{fmu_path}: has no variable {missing[0]!r} of the reference"], None
    # the inputs are those of the folder's FMI version (<fmi>.0/cs/<platform>/<tool>/<version>/<model>)
    times, rows = standalone_run(fmu_path, md.modelName, variables, start, stop, step, int(folder.parts[-6][0]))
    result = Results(times, {v: rows[:, j] for j, v in enumerate(variables)}, 1)
    comparison = compare_with_reference(result, reference, TOLERANCE["rtol"], TOLERANCE["atol"])
    if not comparison.ok:
        problems.append(f"{fmu_path} against {folder / (name + '_ref.csv')}: {comparison.verdict}")
    return problems, comparison


def model_folders(tree):
    """Every model folder under a tree (a folder holding <name>/<name>_ref.csv)."""
    return sorted(p.parent for p in Path(tree).rglob("*_ref.csv") if p.name == f"{p.parent.name}_ref.csv")
