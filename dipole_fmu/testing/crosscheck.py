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
are poses and speeds. The reference (``_ref.csv``, at most 10 variables, quoted header names, decimated to 1 MB) is what a
standalone host records: the outputs at t_k+1 after setting the inputs at t_k and stepping.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from ..errors import CrossCheckError

#: the run of every reference: StartTime, StopTime, StepSize and the RelTol the rules ask for
#: (a co-simulation FMU here has no solver: RelTol is the tolerance our check applies)
START, STOP, STEP = 0.0, 4.0, 1e-3
MAX_REF_BYTES = 1_000_000
MAX_REF_VARIABLES = 10
TOOLS = {"native": "dipole-fmu-native", "python": "dipole-fmu-pythonfmu"}

#: the held input values of each model, one tuple per segment of SEGMENT seconds (each model's
#: declared ``check_inputs``; the models without are checked with their outputs alone)
SEGMENT = 1.0


def _inputs():
    from ..fmu.models import MODELS
    return {name: m.check_inputs for name, m in MODELS.items() if m.check_inputs[0]}


INPUTS = _inputs()

#: what ``--check`` reads of a model folder at most: a run's communication steps, and the bytes of
#: a CSV (the rules allow 1 MB); a folder asking for more is refused before anything is allocated
MAX_CHECK_STEPS = 1_000_000
MAX_CSV_BYTES = 64_000_000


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


def standalone_run(fmu_path, model_name, variables, start=START, stop=STOP, step=STEP, fmi=2, inputs=None):
    """What a standalone host records: (times, rows) of ``variables`` at every communication point,
    the inputs set at t_k before each doStep: ``inputs(t)`` (a dict), by default the ``_in.csv``
    values of FMI version ``fmi``'s tree."""
    from ..sim.instance import FmuInstance

    if inputs is None and model_name in INPUTS:
        inputs = lambda t: inputs_at(model_name, t, fmi)  # noqa: E731
    n = round((stop - start) / step)
    times = start + step * np.arange(n + 1)
    rows = np.empty((n + 1, len(variables)))
    with FmuInstance(fmu_path, model_name) as f:
        f.initialize(start, stop, **(inputs(start) if inputs else {}))
        rows[0] = f.get(*variables)
        for k in range(n):
            if inputs:
                f.set(**inputs(times[k]))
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


def safe_folder(root, folder):
    """Create ``folder`` under ``root``, refusing (CrossCheckError) a symbolic link on the way: the
    tree is written inside ``root`` and nowhere else."""
    root = Path(root)
    if root.is_symlink():
        raise CrossCheckError(f"{root}: is a symbolic link; give the tree's own folder")
    if root.exists() and not root.is_dir():
        raise CrossCheckError(f"{root}: exists and is not a folder")
    current = root
    for part in Path(folder).relative_to(root).parts:
        current = current / part
        if current.is_symlink():
            raise CrossCheckError(f"{current}: is a symbolic link; the tree is not written through it (remove it or "
                                  "choose another folder)")
        if current.exists() and not current.is_dir():
            raise CrossCheckError(f"{current}: exists and is not a folder")
    folder.mkdir(parents=True, exist_ok=True)


def write_file(path, data):
    """Write one file of the tree atomically, replacing only a file of that name (never through a
    symbolic link; other files in the folder stay)."""
    from ..files import replaced_atomically
    if path.is_symlink() or (path.exists() and not path.is_file()):
        raise CrossCheckError(f"{path}: is a symbolic link or not a file; the tree does not write through it")
    try:
        with replaced_atomically(path, "wb") as f:
            f.write(data.encode() if isinstance(data, str) else data)
    except OSError as exc:
        raise CrossCheckError(f"{path}: cannot write: {exc.strerror or exc}") from None


def write_tree(out_dir, fmus, backends=("native", "python"), fmi_versions=(2, 3), report=None):
    """Write the cross-check tree of the built-in FMUs under ``out_dir`` (``fmus``: a
    :class:`~dipole_fmu.packaging.backends.BuiltinFmus`, building what is missing); returns the
    :class:`TreeEntry` of every model folder written."""
    from .. import __version__
    from ..packaging.backends import FMUS, backend_dir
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
                        safe_folder(out_dir, folder)
                        entry = TreeEntry(folder, name, backend, platform, fmi, within)
                        files = {f"{name}.fmu": Path(path).read_bytes(), f"{name}_ref.csv": ref,
                                 f"{name}_ref.opt": f"StartTime,{START!r}\nStopTime,{STOP!r}\nStepSize,{STEP!r}\n"
                                                    f"RelTol,{TOLERANCE['rtol']!r}\n",
                                 "ReadMe.md": readme(entry, every, TOOLS[backend])}
                        if name in INPUTS:
                            in_names, in_rows = input_rows(name, fmi)
                            files[f"{name}_in.csv"] = csv_text(in_names, [r[0] for r in in_rows],
                                                               [r[1:] for r in in_rows])
                        for file_name, data in files.items():
                            write_file(folder / file_name, data)
                        entries.append(entry)
                        if report is not None:
                            report(f"wrote {folder}")
    return entries


def read_opt(path):
    """StartTime, StopTime and StepSize of a ``_ref.opt``, checked: finite, StopTime > StartTime,
    StepSize > 0 and at most :data:`MAX_CHECK_STEPS` steps (CrossCheckError naming the file)."""
    try:
        text = _read_text(path)
        opts = dict(line.split(",", 1) for line in text.splitlines() if "," in line)
        start, stop, step = (float(opts[k]) for k in ("StartTime", "StopTime", "StepSize"))
    except KeyError as exc:
        raise CrossCheckError(f"{path}: no {exc.args[0]} (a _ref.opt has StartTime, StopTime, StepSize)") from None
    except ValueError as exc:
        raise CrossCheckError(f"{path}: not a _ref.opt ({' '.join(str(exc).split())[:200]})") from None
    if not all(math.isfinite(v) for v in (start, stop, step)):
        raise CrossCheckError(f"{path}: StartTime {start!r}, StopTime {stop!r} and StepSize {step!r} must be finite")
    if step <= 0 or stop <= start:
        raise CrossCheckError(f"{path}: StepSize {step!r} must be > 0 and StopTime {stop!r} > StartTime {start!r}")
    if (stop - start) / step > MAX_CHECK_STEPS:
        raise CrossCheckError(f"{path}: {(stop - start) / step:.3g} steps of {step!r} s from {start!r} to {stop!r} s, "
                              f"more than the {MAX_CHECK_STEPS:,} a check runs")
    return start, stop, step


def _read_text(path):
    path = Path(path)
    if not path.is_file():
        raise CrossCheckError(f"{path}: no such file")
    if path.stat().st_size > MAX_CSV_BYTES:
        raise CrossCheckError(f"{path}: {path.stat().st_size:,} bytes, more than the {MAX_CSV_BYTES:,} a check reads")
    try:
        return path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise CrossCheckError(f"{path}: cannot be read: {exc}") from None


def _read_csv_file(path, what):
    """A cross-check CSV (time first, a header row, at least one row) as Results."""
    from ..sim.reading import read_results, time_problem
    _read_text(path)  # (exists, size)
    try:
        read = read_results(path)
    except (OSError, ValueError, StopIteration, IndexError) as exc:
        raise CrossCheckError(f"{path}: not a {what} (a CSV with a header row, time first): "
                              f"{type(exc).__name__}: {' '.join(str(exc).split())[:200]}") from None
    if not len(read.time):
        raise CrossCheckError(f"{path}: no rows")
    problem = time_problem(read.time)
    if problem:
        raise CrossCheckError(f"{path}: {problem}")
    return read


def held_inputs(read):
    """``inputs(t)`` of an ``_in.csv``: right-continuous at a step (two rows with one time), linear
    between rows otherwise, held after the last row (the FMI Cross-Check's reading)."""
    times = np.asarray(read.time, dtype=float)
    names = list(read.columns)
    values = np.column_stack([np.asarray(read.columns[n], dtype=float) for n in names])

    def inputs(t):
        i = int(np.searchsorted(times, t, side="right")) - 1  # the last row at or before t
        if i < 0:
            row = values[0]
        elif i == len(times) - 1 or times[i] == t or times[i + 1] == times[i]:
            row = values[i]
        else:
            w = (t - times[i]) / (times[i + 1] - times[i])
            row = values[i] + w * (values[i + 1] - values[i])
        return dict(zip(names, row.tolist()))
    return inputs


def check_folder(folder, fmu_path=None):
    """Check an FMU (default: the folder's own) against a model folder of the tree: fmpy's
    cross-check validation of the folder (for one within the rules, in its tree), then a standalone
    run of the FMU with the folder's ``_in.csv`` inputs, compared with ``_ref.csv`` at the stated
    tolerance. Returns (problems, :class:`~dipole_fmu.testing.assertions.Comparison` or None);
    a folder that cannot be checked raises CrossCheckError naming the file."""
    from ..sim.loaded import FmuLoadError, load_fmu
    from ..sim.reading import Results
    from .assertions import compare_with_reference

    folder = Path(folder)
    name = folder.name
    problems = []
    parts = folder.parts
    in_tree = len(parts) >= 7 and parts[-7] == "fmus" and parts[-5] == "cs"
    if in_tree:
        from fmpy.cross_check.validate_vendor_repo import validate_test_fmu
        problems += validate_test_fmu(str(folder))
    start, stop, step = read_opt(folder / f"{name}_ref.opt")
    fmu_path = Path(fmu_path) if fmu_path is not None else folder / f"{name}.fmu"
    try:
        md = load_fmu(fmu_path).model_description
    except FmuLoadError as exc:
        raise CrossCheckError(str(exc)) from None
    reference = _read_csv_file(folder / f"{name}_ref.csv", "reference result")
    variables = list(reference.columns)
    by_name = {v.name: v for v in md.modelVariables}
    missing = [v for v in variables if v not in by_name]
    if missing:
        return problems + [f"{fmu_path}: has no variable {missing[0]!r} of the reference"], None
    inputs = [v.name for v in md.modelVariables if v.causality == "input"]
    drive = None
    if inputs:
        given = _read_csv_file(folder / f"{name}_in.csv", "input file")
        unknown = [n for n in given.columns if n not in inputs]
        if unknown:
            raise CrossCheckError(f"{folder / (name + '_in.csv')}: {unknown[0]!r} is not an input of {md.modelName} "
                                  f"(its inputs: {', '.join(inputs)})")
        drive = held_inputs(given)
    times, rows = standalone_run(fmu_path, md.modelName, variables, start, stop, step, inputs=drive)
    result = Results(times, {v: rows[:, j] for j, v in enumerate(variables)}, 1)
    comparison = compare_with_reference(result, reference, TOLERANCE["rtol"], TOLERANCE["atol"])
    if not comparison.ok:
        problems.append(f"{fmu_path} against {folder / (name + '_ref.csv')}: {comparison.verdict}")
    return problems, comparison


def model_folders(tree):
    """Every model folder under a tree (a folder holding <name>/<name>_ref.csv)."""
    return sorted(p.parent for p in Path(tree).rglob("*_ref.csv") if p.name == f"{p.parent.name}_ref.csv")
