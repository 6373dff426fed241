"""The compiled step loop of the masters (``native_loop.c``), and the plan it runs.

The C makes every FMI call of a chunk of steps (exchanges, doStep, the recorded gets) on the
FMUs' own function pointers, in the order of the Python loop of
:meth:`~dipole_fmu.sim.master.FixedStepMaster.run`, and returns the recorded rows; Python keeps
everything around it (set-up, initialization, the rows' statistics and file, the stop test,
errors, interrupts, progress). Both loops give the same results bit for bit (tested).

Where it is compiled: at first use, with the machine's C compiler, into
``$DIPOLE_FMU_CACHE`` (default ``~/.cache/dipole-fmu``) as ``native_loop-<hash of the source and
flags>.so``: written to a temporary file and renamed into place, so processes that build it at the
same time do not see a partial library. Without a C compiler (or with ``DIPOLE_FMU_PYTHON_LOOP=1``)
the Python loop runs.
"""
from __future__ import annotations

import ctypes
import hashlib
import os
import subprocess
import tempfile
from ctypes import POINTER, Structure, c_double, c_int, c_long, c_size_t, c_void_p
from pathlib import Path

import numpy as np

from ..compiler import find_c_compiler
from .results import as_rows

SOURCE = Path(__file__).with_name("native_loop.c")
FLAGS = ("-std=c99", "-O2", "-fPIC", "-shared", "-ffp-contract=off", "-Wall", "-Wextra", "-Werror")


class Exchange(Structure):
    _fields_ = [("get", c_void_p), ("set", c_void_p), ("get3", c_void_p), ("set3", c_void_p), ("src", c_void_p),
                ("dst", c_void_p), ("src_vr", c_void_p), ("dst_vr", c_void_p), ("n", c_size_t), ("buf", c_void_p),
                ("dst_buf", c_void_p), ("src_index", c_int), ("dst_index", c_int), ("get_call", c_int),
                ("set_call", c_int), ("reuse", c_void_p), ("src_elem", c_int), ("dst_elem", c_int)]


class Sampler(Structure):
    _fields_ = [("get", c_void_p), ("get3", c_void_p), ("c", c_void_p), ("vr", c_void_p), ("n", c_size_t),
                ("buf", c_void_p), ("elem", c_int), ("columns", c_void_p), ("index", c_int), ("get_call", c_int),
                ("copy", c_void_p)]


class Stepper(Structure):
    _fields_ = [("do_step", c_void_p), ("do_step3", c_void_p), ("c", c_void_p), ("index", c_int),
                ("event", c_void_p), ("terminate", c_void_p), ("early", c_void_p), ("last", c_void_p)]


#: the C elements of the loop's buffers (native_loop.c's ELEM_*): doubles, 32-bit ints, bytes
ELEMENTS = {ctypes.c_double: 0, ctypes.c_int: 1, ctypes.c_int32: 1, ctypes.c_bool: 2}


class NotCompilable(Exception):
    """The system has a value type the compiled loop does not exchange (the Python loop runs it)."""


def element(kind):
    """The loop's element code of an :class:`~dipole_fmu.sim.fmi_types.FmiType`."""
    try:
        return ELEMENTS[kind.ctype]
    except KeyError:
        raise NotCompilable(f"the compiled loop does not exchange {kind.name} values") from None


class Plan(Structure):
    _fields_ = [("jacobi", c_int), ("n_components", c_int), ("steppers", c_void_p), ("exchanges", c_void_p),
                ("first", c_void_p), ("n_samplers", c_int), ("samplers", c_void_p), ("n_columns", c_int),
                ("start", c_double), ("step", c_double), ("stop", c_double), ("tail", c_double), ("n", c_long),
                ("previous", c_void_p), ("n_near", c_int), ("near_columns", c_void_p), ("near_goal", c_void_p),
                ("near_tolerance2", c_double)]


class Failure(Structure):
    _fields_ = [("near", c_int), ("status", c_int), ("component", c_int), ("call", c_int), ("t", c_double)]


def cache_dir():
    """Where the compiled loop is kept."""
    return Path(os.environ.get("DIPOLE_FMU_CACHE") or Path.home() / ".cache" / "dipole-fmu")


_LIBRARY = {}


def native_loop():
    """The compiled loop (a ctypes library), built on first use; None where it cannot be (no C
    compiler, or ``DIPOLE_FMU_PYTHON_LOOP=1``): the masters then run their Python loop."""
    if os.environ.get("DIPOLE_FMU_PYTHON_LOOP") == "1":
        return None
    if "lib" in _LIBRARY:
        return _LIBRARY["lib"]
    lib = None
    compiler = find_c_compiler()
    if compiler is not None:
        source = SOURCE.read_bytes()
        digest = hashlib.sha256(source + "\0".join(FLAGS).encode()).hexdigest()[:16]
        path = cache_dir() / f"native_loop-{digest}.so"
        try:
            if not path.is_file():
                path.parent.mkdir(parents=True, exist_ok=True)
                fd, tmp = tempfile.mkstemp(prefix=".native_loop-", suffix=".so", dir=path.parent)
                os.close(fd)
                try:
                    built = subprocess.run([compiler, *FLAGS, str(SOURCE), "-o", tmp], capture_output=True, text=True)
                    if built.returncode == 0:
                        os.replace(tmp, path)  # atomic: a concurrent build renames the same bytes
                finally:
                    if os.path.exists(tmp):
                        os.remove(tmp)
            lib = ctypes.CDLL(str(path)) if path.is_file() else None
        except OSError:  # no cache to write (a read-only home...): the Python loop runs
            lib = None
        if lib is not None:
            lib.run_steps.argtypes = [POINTER(Plan), c_long, c_long, POINTER(c_double), POINTER(c_double),
                                      POINTER(Failure)]
            lib.run_steps.restype = c_long
    _LIBRARY["lib"] = lib
    return lib


def function_address(fmu, name):
    """The address of an FMU's FMI function (fmpy's ctypes pointer, not its checking wrapper)."""
    return ctypes.cast(fmu._functions[name], c_void_p).value


def by_version(fmu, name):
    """(FMI 2.0 pointer, FMI 3.0 pointer) of a function, the other None: the loop calls the one set."""
    address = function_address(fmu, name)
    return (None, address) if name.startswith("fmi3") else (address, None)


def _address(obj):
    return ctypes.cast(obj, c_void_p).value


class CompiledPlan:
    """The C plan of a prepared master (its instances, exchanges and samplers), and the row buffer.

    ``calls`` names the FMI calls by index, for the failure; ``integer_columns`` are the recorded
    columns whose values are ints in the Python loop's rows.
    """

    def __init__(self, master, times, chunk):
        order = master.order
        index = {name: i for i, name in enumerate(order)}
        self.names = list(order)
        self.calls = []
        exchanges = [e for name in order for e in master.exchanges_into[name]]
        first = [0]
        for name in order:
            first.append(first[-1] + len(master.exchanges_into[name]))

        def call(name):
            if name not in self.calls:
                self.calls.append(name)
            return self.calls.index(name)
        self.reuse = [None if e.reuse is None else (c_int * e.n)(*e.reuse) for e in exchanges]
        exchange = []
        for e, reuse in zip(exchanges, self.reuse):
            (get, get3), (set_, set3) = by_version(e.src.fmu, e.get_name), by_version(e.dst.fmu, e.set_name)
            exchange.append(Exchange(get, set_, get3, set3, e.src_c, e.dst_c, _address(e.src_vr), _address(e.dst_vr), e.n,
                                     _address(e.buf), _address(e.dst_buf), index[e.src_name], index[e.dst_name],
                                     call(e.get_name), call(e.set_name), None if reuse is None else _address(reuse),
                                     element(e.src_kind), element(e.dst_kind)))
        self.exchanges = (Exchange * max(len(exchanges), 1))(*exchange)
        self.first = (c_int * len(first))(*first)
        steppers = []
        for n in order:
            inst = master.instances[n]
            do_step, do_step3 = by_version(inst.fmu, master.step_calls[n][0])
            flags = [ctypes.addressof(f) for f in inst.step_flags] if do_step3 else [None] * 4
            steppers.append(Stepper(do_step, do_step3, inst.fmu.component, index[n], *flags))
        self.steppers = (Stepper * len(order))(*steppers)
        self.columns = [(c_int * s.n)(*s.columns) for s in master.samplers]
        self.copies = [None if s.copy is None else
                       (c_void_p * s.n)(*[_address(e.buf) + j * ctypes.sizeof(e.buf._type_) for e, j in s.copy])
                       for s in master.samplers]
        self.samplers = (Sampler * max(len(master.samplers), 1))(*[
            Sampler(*by_version(master.instances[s.name].fmu, s.get_name), s.component, _address(s.vr), s.n,
                    _address(s.buf), element(s.fmi_type), _address(cols), index[s.name], call(s.get_name),
                    None if copy is None else _address(copy))
            for s, cols, copy in zip(master.samplers, self.columns, self.copies)])
        self.integer_columns = [i for s in master.samplers if s.kind != "real" for i in s.columns]
        n_columns = len(master.record)
        tail = times[-1] - times[-2]
        if abs(tail - master.step) <= 1e-9 * master.step:
            tail = master.step  # as the Python loop: the stop time is on the grid
        #: the row recorded at the first step of the next chunk (its exchanges may reuse it)
        self.previous = (c_double * max(n_columns, 1))()
        # the stop pre-test: rows farther than the tolerance (with a margin far above rounding) are
        # not handed to the exact test; without a prefilter every row is
        near = getattr(master.stop_condition, "prefilter", None)
        columns, goal, tolerance = near if near is not None else ((), (), 0.0)
        self.near_columns, self.near_goal = (c_int * max(len(columns), 1))(*columns), (c_double * max(len(goal), 1))(*goal)
        self.tests_every_row = master.stop_condition is not None and near is None
        self.plan = Plan(int(master.algorithm == "jacobi"), len(order), _address(self.steppers),
                         _address(self.exchanges), _address(self.first), len(master.samplers), _address(self.samplers),
                         n_columns, times.start, times.step, times.stop, tail, times.n, _address(self.previous),
                         len(columns), _address(self.near_columns), _address(self.near_goal),
                         (tolerance * (1 + 1e-6)) ** 2)
        self.n_columns = n_columns
        self.chunk = chunk
        self.rows = (c_double * max(chunk * n_columns, 1))()
        self.times = (c_double * max(chunk, 1))()
        self._rows = np.frombuffer(self.rows, dtype=np.float64)
        self._times = np.frombuffer(self.times, dtype=np.float64)
        self.failure = Failure()

    def run(self, lib, k0, k1):
        """Steps k0 .. k1 - 1, or up to a row near the goal: (steps done, their times and rows as
        float arrays (copies), the failure or None, whether the last row is near the goal)."""
        done = lib.run_steps(ctypes.byref(self.plan), k0, k1, self.rows, self.times, ctypes.byref(self.failure))
        n = self.n_columns
        block = self._rows[:done * n].reshape(done, n).copy()
        return (done, self._times[:done].copy(), block, (self.failure if self.failure.status else None),
                bool(self.failure.near))

    def as_rows(self, block):
        """A block's rows as lists in the Python loop's types (ints in the Integer columns)."""
        return as_rows(block, self.integer_columns)
