"""The compiled step loop of the masters (``native_loop.c``), and the plan it runs.

The C makes every FMI call of a chunk of steps on the FMUs' own function pointers: the master's
schedule (:meth:`~dipole_fmu.sim.master.FixedStepMaster.schedule`, the same list of gets, sets and
doSteps the Python loop runs) and the recorded gets, and returns the recorded rows; Python keeps
everything around it (set-up, initialization, the rows' statistics and file, the stop test,
errors, interrupts, progress). Both loops give the same results bit for bit (tested).

The library, its structs and its build are :mod:`.loop_library`'s. Without a C compiler (or with
``DIPOLE_FMU_PYTHON_LOOP=1``) the Python loop runs.
"""
from __future__ import annotations

import ctypes
from ctypes import c_double, c_int, c_void_p

import numpy as np

from ..errors import NotCompilable
from .loop_library import (ELEMENTS, OPERATION_CODES, Exchange, Failure, Operation, Plan, Sampler, Stepper,
                           cache_dir, native_loop)
from .schedule import STEP
from .stop import GoalPrefilter
from .statistics import as_rows

__all__ = ["CompiledPlan", "cache_dir", "element", "native_loop"]


def element(kind):
    """The loop's element code of an :class:`~dipole_fmu.sim.fmi_types.FmiType`."""
    try:
        return ELEMENTS[kind.ctype]
    except KeyError:
        raise NotCompilable(f"the compiled loop does not exchange {kind.name} values") from None


def function_address(instance, name):
    """The address of an FMU's FMI function: the symbol of the library the instance runs (the
    process maps it once, :mod:`.loaded`), not fmpy's checking wrapper."""
    return ctypes.cast(getattr(instance.library, name), c_void_p).value


def by_version(instance, name):
    """(FMI 2.0 pointer, FMI 3.0 pointer) of a function, the other None: the loop calls the one set."""
    address = function_address(instance, name)
    return (None, address) if name.startswith("fmi3") else (address, None)


def address(obj):
    """The address of a ctypes object (an array, a struct), as the loop's structs hold it."""
    return ctypes.cast(obj, c_void_p).value


class CompiledPlan:
    """The C plan of a prepared master (its instances, schedule, exchanges and samplers), and the
    row buffer.

    ``calls`` names the FMI calls by index, for the failure; ``integer_columns`` are the recorded
    columns whose values are ints in the Python loop's rows.
    """

    def __init__(self, master, times, chunk):
        order = master.order
        index = {name: i for i, name in enumerate(order)}
        self.names = list(order)
        self.calls = []

        def call(name):
            if name not in self.calls:
                self.calls.append(name)
            return self.calls.index(name)
        exchanges = master.all_exchanges
        position = {id(e): i for i, e in enumerate(exchanges)}
        self.reuse = [None if e.reuse is None else (c_int * e.n)(*e.reuse) for e in exchanges]
        exchange = []
        for e, reuse in zip(exchanges, self.reuse):
            (get, get3), (set_, set3) = by_version(e.src, e.get_name), by_version(e.dst, e.set_name)
            exchange.append(Exchange(get, set_, get3, set3, e.src_c, e.dst_c, address(e.src_vr), address(e.dst_vr), e.n,
                                     address(e.buf), address(e.dst_buf), index[e.src_name], index[e.dst_name],
                                     call(e.get_name), call(e.set_name), None if reuse is None else address(reuse),
                                     element(e.src_kind), element(e.dst_kind)))
        self.exchanges = (Exchange * max(len(exchanges), 1))(*exchange)
        self.operations = (Operation * len(master.operations))(*[
            Operation(OPERATION_CODES[code], index[operand] if code == STEP else position[id(operand)])
            for code, operand in master.operations])
        steppers = []
        for n in order:
            inst = master.instances[n]
            do_step, do_step3 = by_version(inst, master.step_calls[n][0])
            flags = [ctypes.addressof(f) for f in inst.step_flags] if do_step3 else [None] * 4
            steppers.append(Stepper(do_step, do_step3, inst.fmu.component, index[n], *flags))
        self.steppers = (Stepper * len(order))(*steppers)
        self.columns = [(c_int * s.n)(*s.columns) for s in master.samplers]
        self.copies = [None if s.copy is None else
                       (c_void_p * s.n)(*[address(e.buf) + j * ctypes.sizeof(e.buf._type_) for e, j in s.copy])
                       for s in master.samplers]
        self.samplers = (Sampler * max(len(master.samplers), 1))(*[
            Sampler(*by_version(master.instances[s.name], s.get_name), s.component, address(s.vr), s.n,
                    address(s.buf), element(s.fmi_type), address(cols), index[s.name], call(s.get_name),
                    None if copy is None else address(copy))
            for s, cols, copy in zip(master.samplers, self.columns, self.copies)])
        self.integer_columns = [i for s in master.samplers if s.kind != "real" for i in s.columns]
        n_columns = len(master.record)
        #: the row recorded at the first step of the next chunk (its exchanges may reuse it)
        self.previous = (c_double * max(n_columns, 1))()
        # the stop pre-test (:class:`~.master.GoalPrefilter`): rows farther than the tolerances (with
        # a margin far above rounding) are not handed to the exact test; without one every row is
        near = getattr(master.stop_condition, "prefilter", None)
        self.tests_every_row = master.stop_condition is not None and near is None
        near = near or GoalPrefilter((), (), 0.0)
        columns, goal = near.columns, near.goal
        self.near_columns, self.near_goal = (c_int * max(len(columns), 1))(*columns), (c_double * max(len(goal), 1))(*goal)
        heading = -1 if near.heading is None else near.heading
        self.plan = Plan(len(master.operations), address(self.operations), address(self.steppers),
                         address(self.exchanges), len(master.samplers), address(self.samplers),
                         n_columns, times.start, times.step, times.stop, times.last_step, times.n,
                         address(self.previous), len(columns), address(self.near_columns), address(self.near_goal),
                         (near.tolerance * (1 + 1e-6)) ** 2, heading, near.heading_goal,
                         near.heading_tolerance * (1 + 1e-6) + 1e-12, near.opposite)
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
        done = lib.run_steps(ctypes.byref(self.plan), k0, k1, self.rows, self.times, self.chunk,
                             ctypes.byref(self.failure))
        n = self.n_columns
        block = self._rows[:done * n].reshape(done, n).copy()
        return (done, self._times[:done].copy(), block, (self.failure if self.failure.status else None),
                bool(self.failure.near))

    def error(self, master, failure, times, k):
        """The :class:`~dipole_fmu.errors.FmiCallError` of a call that failed in the loop at step k
        (the master's ``steps_done`` counts the step when only its recording failed)."""
        name = self.names[failure.component]
        inst = master.instances[name]
        call = self.calls[failure.call] if failure.call >= 0 else master.step_calls[name][0]
        if failure.status < 0:  # an FMI 3.0 doStep returned OK without completing its step
            return inst.error(call, 0, failure.t, inst.step_outcome(failure.t, master.step))
        if failure.call >= 0 and failure.t == times[k + 1] and any(
                s.get_name == call and s.name == name for s in master.samplers):
            master.steps_done = k + 1  # the step was done; its values could not be read
        return inst.error(call, failure.status, failure.t)

    def as_rows(self, block):
        """A block's rows as lists in the Python loop's types (ints in the Integer columns)."""
        return as_rows(block, self.integer_columns)
