"""The compiled loop's C library (``native_loop.c``): its structs, defined once for C and ctypes,
the source with them in place, and its build and load (once a process, into a cache). The step loop
(``run_steps``, driven by :mod:`.compiled`), a run's row statistics (``count_rows``, for
:mod:`.statistics`), the stall test's scan (``scan_stall``, for :mod:`.stop`) and a sweep batch's
points on one set of instances (``run_batch``, for :mod:`dipole_fmu.sweep.batch`) live in it; this
module depends on none of them.

Where it is compiled: at first use, with the machine's C compiler, into
``$DIPOLE_FMU_CACHE`` (default ``~/.cache/dipole-fmu``) as ``native_loop-<hash of the source and
flags>.so``: written to a temporary file and renamed into place, so processes that build it at the
same time do not see a partial library. Without a C compiler (or with ``DIPOLE_FMU_PYTHON_LOOP=1``)
the callers run their Python or numpy code instead.
"""
from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import re
import subprocess
import tempfile
from ctypes import POINTER, Structure, c_double, c_int, c_long, c_size_t, c_uint, c_void_p
from pathlib import Path

from ..compiler import find_c_compiler
from .schedule import GET, SET, STEP

SOURCE = Path(__file__).with_name("native_loop.c")
FLAGS = ("-std=c99", "-O2", "-fPIC", "-shared", "-ffp-contract=off", "-Wall", "-Wextra", "-Werror")


#: The loop's structs, defined once: (C declaration, ctypes type) of each field in order. The C
#: typedefs are generated from these into ``native_loop.c`` (its ``@DEFINITIONS@`` line) and the ctypes
#: mirrors made from them, so the two cannot disagree.
STRUCTS = {
    "Exchange": [  # a get from one component and a set into another
        ("GetValues get", c_void_p), ("SetValues set", c_void_p),
        ("GetValues3 get3", c_void_p), ("SetValues3 set3", c_void_p),  # FMI 3.0 (get or get3 is NULL, set or set3)
        ("Component src", c_void_p), ("Component dst", c_void_p),
        ("const unsigned int *src_vr", c_void_p), ("const unsigned int *dst_vr", c_void_p), ("size_t n", c_size_t),
        ("void *buf", c_void_p),  # the values got (src_elem)
        ("void *dst_buf", c_void_p),  # the values set (dst_elem): buf itself when the elements agree
        ("int src_index", c_int), ("int dst_index", c_int),  # components, for the failure
        ("int get_call", c_int), ("int set_call", c_int),  # indices of the calls' names, for the failure
        ("const int *reuse", c_void_p),  # columns of the previous row holding the values (no get needed), or NULL
        ("int src_elem", c_int), ("int dst_elem", c_int)],
    "Sampler": [  # one get of recorded values
        ("GetValues get", c_void_p), ("GetValues3 get3", c_void_p), ("Component c", c_void_p),
        ("const unsigned int *vr", c_void_p), ("size_t n", c_size_t), ("void *buf", c_void_p), ("int elem", c_int),
        ("const int *columns", c_void_p), ("int index", c_int), ("int get_call", c_int),
        ("const void *const *copy", c_void_p)],  # where this step got each value already (no get needed), or NULL
    "Stepper": [  # one component's doStep
        ("DoStep do_step", c_void_p), ("DoStep3 do_step3", c_void_p), ("Component c", c_void_p), ("int index", c_int),
        ("bool *event", c_void_p), ("bool *terminate", c_void_p), ("bool *early", c_void_p),  # FMI 3.0's out-arguments
        ("double *last", c_void_p)],
    "Operation": [  # one operation of the master's schedule
        ("int code", c_int),  # OP_GET, OP_SET (an exchange) or OP_STEP (a stepper)
        ("int index", c_int)],
    "Plan": [
        ("int n_operations", c_int), ("const Operation *operations", c_void_p),  # one step's schedule
        ("const Stepper *steppers", c_void_p), ("const Exchange *exchanges", c_void_p),
        ("int n_samplers", c_int), ("const Sampler *samplers", c_void_p), ("int n_columns", c_int),
        ("double start", c_double), ("double step", c_double), ("double stop", c_double), ("double tail", c_double),
        ("long n", c_long),  # steps of the run
        ("const double *previous", c_void_p),  # the row recorded at t_k0 (what the first step's gets may reuse)
        ("int n_near", c_int),  # the stop pre-test: columns, goal and squared tolerance (0 columns: none)
        ("const int *near_columns", c_void_p), ("const double *near_goal", c_void_p),
        ("double near_tolerance2", c_double),
        ("int near_heading", c_int),  # the heading's column (-1: none), its goal and tolerance
        ("double near_heading_goal", c_double), ("double near_heading_tolerance", c_double),
        ("int near_opposite", c_int)],  # the opposite heading is accepted too
    "Tally": [  # RunStatistics' accumulators (statistics.py), updated in place by count_rows
        ("long rows", c_long), ("double last_time", c_double),
        ("int n_columns", c_int), ("double *last", c_void_p),  # the last row counted
        ("int n_inputs", c_int), ("const int *inputs", c_void_p), ("double *effort", c_void_p),
        ("int n_extreme", c_int), ("const int *extreme", c_void_p),
        ("double *minimum", c_void_p), ("double *maximum", c_void_p), ("int *nan", c_void_p),
        ("int n_switch", c_int), ("const int *switch_columns", c_void_p), ("long *switches", c_void_p),
        ("int n_paths", c_int), ("const int *path_start", c_void_p),  # path i: path_columns[path_start[i] ..
        ("const int *path_columns", c_void_p), ("double *length", c_void_p)],  # .. path_start[i + 1] - 1]
    "Failure": [
        ("int near", c_int),  # the last row returned may reach the goal: Python's exact test decides
        ("int status", c_int),  # 0: no failure; -1: an FMI 3.0 doStep returned fmi3OK without completing its step
        ("int component", c_int),  # index of the component
        ("int call", c_int),  # index of the call's name (Python's list); -1: the doStep
        ("double t", c_double)],
    "Instance": [  # a component's calls of a batch point's reset and initialization (FMI 2.0 or 3.0)
        ("Component c", c_void_p), ("int fmi3", c_int),
        ("void *reset", c_void_p), ("void *setup_experiment", c_void_p),  # (FMI 3.0: no setup_experiment)
        ("void *enter_initialization", c_void_p), ("void *exit_initialization", c_void_p)],
    "Setter": [  # one start value a batch point sets (a column of the points' values)
        ("int instance", c_int), ("SetValues set", c_void_p), ("SetValues3 set3", c_void_p),
        ("unsigned int vr", c_uint), ("int elem", c_int)],
    "Batch": [  # a sweep batch's points on a master's instances and plan (run_batch)
        ("const Plan *plan", c_void_p), ("double *previous", c_void_p),  # (the plan's, written)
        ("double *rows", c_void_p), ("double *times", c_void_p), ("long capacity", c_long),  # the plan's chunk buffers
        ("int n_instances", c_int), ("const Instance *instances", c_void_p),
        ("const int *initialization_order", c_void_p),  # the scenario's component order (plan indices)
        ("const int *setter_start", c_void_p),  # setters of initialization_order[i]: [setter_start[i], [i + 1])
        ("int n_setters", c_int), ("const Setter *setters", c_void_p),
        ("int n_exchanges", c_int),  # the plan's exchanges, propagated twice at initialization
        ("double start", c_double), ("double stop", c_double),
        ("int goal", c_int),  # 0: none, 1: a pose (x, y and a heading column), 2: the Euclidean distance
        ("int n_state", c_int), ("const int *state", c_void_p), ("const double *goal_values", c_void_p),
        ("double tolerance", c_double), ("double heading_tolerance", c_double), ("int opposite", c_int),
        ("int n_inputs", c_int), ("const int *inputs", c_void_p), ("long stall_steps", c_long),
        ("Tally *tally", c_void_p), ("double timeout", c_double)],  # a point's time limit (s; inf: none)
    "Outcome": [  # a batch point's end (BATCH_* status), its rows, last time and times
        ("int status", c_int), ("long rows", c_long), ("double last_time", c_double),
        ("double wall", c_double), ("double loop", c_double)],
}
#: run_batch's outcome of a point (native_loop.c's BATCH_*): the run's end, or its row to be made by
#: the Python path (an FMI call failed or refused; the goal's distance too near its tolerance to
#: decide without Python's own functions)
BATCH_STATUSES = {"completed": 0, "goal reached": 1, "stalled": 2, "timeout": 3, "failed": 4, "undecided": 5}
#: native_loop.c's OP_* codes of the schedule's operations
OPERATION_CODES = {GET: 0, SET: 1, STEP: 2}
#: the C elements of the loop's buffers (native_loop.c's ELEM_*): doubles, 32-bit ints, bytes
ELEMENTS = {ctypes.c_double: 0, ctypes.c_int: 1, ctypes.c_int32: 1, ctypes.c_bool: 2}


def _field_name(declaration):
    return re.search(r"(\w+)$", declaration).group(1)


def c_definitions():
    """The C enums of :data:`ELEMENTS` and :data:`OPERATION_CODES` and the typedefs of :data:`STRUCTS`."""
    elements = {"ELEM_DOUBLE": ELEMENTS[ctypes.c_double], "ELEM_INT32": ELEMENTS[ctypes.c_int32],
                "ELEM_BOOL": ELEMENTS[ctypes.c_bool]}
    operations = {f"OP_{code.upper()}": value for code, value in OPERATION_CODES.items()}
    batch = {f"BATCH_{name.upper().replace(' ', '_')}": value for name, value in BATCH_STATUSES.items()}
    enums = [f"enum {{ {', '.join(f'{k} = {v}' for k, v in table.items())} }};" for table in (elements, operations, batch)]
    structs = ["typedef struct {\n" + "".join(f"    {d};\n" for d, _ in fields) + f"}} {name};"
               for name, fields in STRUCTS.items()]
    return "\n".join(enums) + "\n\n" + "\n\n".join(structs)


def _ctypes_struct(name):
    return type(name, (Structure,), {"_fields_": [(_field_name(d), t) for d, t in STRUCTS[name]]})


Exchange, Sampler, Stepper, Operation, Plan, Tally, Failure, Instance, Setter, Batch, Outcome = (
    _ctypes_struct(n) for n in STRUCTS)


def loop_source():
    """native_loop.c with its definitions (:func:`c_definitions`) in place."""
    return SOURCE.read_text().replace("@DEFINITIONS@", c_definitions())


def cache_dir():
    """Where the compiled loop is kept."""
    return Path(os.environ.get("DIPOLE_FMU_CACHE") or Path.home() / ".cache" / "dipole-fmu")


def native_loop():
    """The compiled loop (a ctypes library), built on first use; None where it cannot be (no C
    compiler, or ``DIPOLE_FMU_PYTHON_LOOP=1``): the masters then run their Python loop."""
    if os.environ.get("DIPOLE_FMU_PYTHON_LOOP") == "1":
        return None
    return _native_loop()


@functools.cache
def _native_loop():
    """:func:`native_loop`, once a process."""
    lib = None
    compiler = find_c_compiler()
    if compiler is not None:
        source = loop_source()
        digest = hashlib.sha256((source + "\0".join(FLAGS)).encode()).hexdigest()[:16]
        path = cache_dir() / f"native_loop-{digest}.so"
        try:
            if not path.is_file():
                _compile(compiler, source, path)
            lib = ctypes.CDLL(str(path)) if path.is_file() else None
        except OSError:  # no cache to write (a read-only home...): the Python loop runs
            lib = None
        if lib is not None:
            lib.run_steps.argtypes = [POINTER(Plan), c_long, c_long, POINTER(c_double), POINTER(c_double), c_long,
                                      POINTER(Failure)]
            lib.run_steps.restype = c_long
            lib.count_rows.argtypes = [POINTER(Tally), POINTER(c_double), POINTER(c_double), c_long]
            lib.count_rows.restype = None
            ints, longs, doubles = POINTER(c_int), POINTER(c_long), POINTER(c_double)
            lib.scan_stall.argtypes = [doubles, c_long, c_int, ints, c_int, ints, c_int, c_long, longs, doubles, ints]
            lib.scan_stall.restype = c_long
            lib.run_batch.argtypes = [POINTER(Batch), doubles, c_long, POINTER(Outcome), doubles, doubles, doubles,
                                      doubles, ints, longs, doubles, POINTER(Failure)]
            lib.run_batch.restype = c_long
    return lib


def _compile(compiler, source, path):
    """Compile the loop's source into ``path``: a temporary file renamed into place (atomic: a
    concurrent build renames the same bytes)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=".native_loop-", dir=path.parent) as folder:
        c_file, library = Path(folder) / "native_loop.c", Path(folder) / path.name
        c_file.write_text(source)
        built = subprocess.run([compiler, *FLAGS, str(c_file), "-o", str(library), "-lm"], capture_output=True, text=True)
        if built.returncode == 0:
            os.replace(library, path)
