"""A sweep batch's points in one C call: ``native_loop.c``'s ``run_batch`` on the instances and the
compiled plan a :class:`~dipole_fmu.sweep.run.PointRunner` made for the batch's first point.

For each point the C resets the instances (fmi2Reset, fmi3Reset), initializes them as the
masters' ``_initialize`` does (the scenario's start values with the point's values in their place,
the connections propagated, initialization mode left, propagated again), records the row at t0 and
steps with ``run_steps`` to the stop time, the goal or a stall, or until the point's time limit;
every row is counted (``count_rows``) and tested as :class:`~dipole_fmu.sim.stop.GoalTest` tests
it, and the point's statistics are kept. Python then makes each row from them with the same
function as the point-by-point path (:func:`~dipole_fmu.sweep.run.outcome_row`). A point the C
cannot finish exactly goes back to that path: one whose FMI call failed or was refused (its message
and row are the Python path's), and one whose distance to the goal is within 1e-12 of its tolerance
(C's ``hypot`` may round otherwise than Python's ``math.hypot``).

What it takes: the compiled loop library, a fixed-step master's compiled plan on instances it
keeps, FMI 2.0 or 3.0 co-simulation, start values of types the loop exchanges, no plant with a
peak wheel speed (its parameters are the point's), and points that set the same Real (Float64)
variables as the first; otherwise the points run one by one.
"""
from __future__ import annotations

import ctypes
from ctypes import c_double, c_int, c_long

import numpy as np

from ..errors import NotCompilable
from ..sim.compiled import address, by_version, element, function_address
from ..sim.fmi_types import REAL
from ..sim.instance import CO_SIMULATION, FATAL
from ..sim.loop_library import BATCH_STATUSES, Batch, Failure, Instance, Outcome, Setter, native_loop
from ..sim.master import RunStatus
from ..sim.statistics import RunStatistics, as_rows
from ..sim.stop import GoalTest
from .rows import OUTCOME_COLUMNS, outcome_row, timeout_message

#: the C's status of a point -> how the run ended (a RunStatus, or the sweep's "timeout")
_ENDED = {BATCH_STATUSES["completed"]: RunStatus.COMPLETED, BATCH_STATUSES["goal reached"]: RunStatus.GOAL_REACHED,
          BATCH_STATUSES["stalled"]: RunStatus.STALLED, BATCH_STATUSES["timeout"]: "timeout"}
#: the state columns the C's stall test holds at most
MAX_STATE = 16


class CompiledBatch:
    """Points of a :class:`~dipole_fmu.sweep.run.PointRunner`'s scenario in C calls on its kept
    master (:meth:`of`: None where the C cannot run them; then point by point)."""

    def __init__(self, lib, master, point, timeout):
        sc, columns, loops, statistics, stop, names = point
        plan = master._plan[1]
        self.lib, self.master, self.plan, self.sc, self.loops, self.timeout = lib, master, plan, sc, loops, timeout
        order = master.order
        index = {name: i for i, name in enumerate(order)}
        instances = []
        for name in order:
            inst = master.instances[name]
            if inst.interface != CO_SIMULATION or inst.fmi_version not in (2, 3):
                raise NotCompilable(f"{name}: not an FMI 2.0 or 3.0 co-simulation instance")
            p = inst.prefix
            instances.append(Instance(inst.fmu.component, inst.fmi_version == 3, function_address(inst, f"{p}Reset"),
                                      function_address(inst, "fmi2SetupExperiment") if p == "fmi2" else None,
                                      function_address(inst, f"{p}EnterInitializationMode"),
                                      function_address(inst, f"{p}ExitInitializationMode")))
        self.instances = (Instance * len(instances))(*instances)
        setters, base, starts, self.position = [], [], [0], {}
        for comp in sc.components:  # (the order _initialize sets them in)
            inst = master.instances[comp.name]
            for var, value in comp.start_values.items():
                kind = inst.fmi_type(var)
                setters.append(Setter(index[comp.name], *by_version(inst, kind.set), inst.vr(var), element(kind)))
                base.append(float(kind.to_c(value)))
                if kind.kind == REAL:
                    self.position[f"{comp.name}.{var}"] = len(base) - 1
            starts.append(len(setters))
        # the points set the names the first set (the scenario's start values with those in their
        # place, in the order the first point's set them: every point's own order then)
        self.names = frozenset(names)
        if not self.names <= set(self.position):
            raise NotCompilable("the points set values that are not Real")
        self.base = np.array(base, dtype=float)
        self.setters = (Setter * max(len(setters), 1))(*setters)
        self.order = (c_int * len(order))(*[index[c.name] for c in sc.components])
        self.starts = (c_int * len(starts))(*starts)
        self.integer_columns = plan.integer_columns
        self.work = RunStatistics(columns, **statistics)  # (the accumulators the C counts a point into)
        self.view = RunStatistics(columns, **statistics)  # (a point's, for the row)
        tally = self.work.tally()
        if tally is None:
            raise NotCompilable("no compiled statistics")
        if stop is None:
            goal, state, goal_values, inputs, tolerance, heading, opposite = 0, [], [], [], 0.0, 0.0, False
        else:
            condition = stop.stop
            state, inputs = stop.columns, stop.inputs
            pose = condition.heading_tolerance is not None
            goal = 1 if pose else 2
            goal_values = list(condition.goal)
            tolerance = condition.position_tolerance if pose else condition.tolerance
            heading, opposite = (condition.heading_tolerance, bool(condition.accept_opposite_heading)) if pose else (0.0, False)
            if len(state) > MAX_STATE or (pose and len(state) != 3):
                raise NotCompilable("the goal's state is not one the C tests")
        self.stop = stop
        self.state, self.goal_values = (c_int * max(len(state), 1))(*state), (c_double * max(len(goal_values), 1))(*goal_values)
        self.inputs = (c_int * max(len(inputs), 1))(*inputs)
        self.batch = Batch(ctypes.addressof(plan.plan), address(plan.previous), address(plan.rows),
                           address(plan.times), plan.chunk, len(order), address(self.instances), address(self.order),
                           address(self.starts), len(setters), address(self.setters), len(master.all_exchanges),
                           sc.start_time, sc.stop_time, goal, len(state), address(self.state),
                           address(self.goal_values), tolerance, heading, opposite, len(inputs), address(self.inputs),
                           GoalTest.STALL_STEPS, ctypes.addressof(tally), timeout)
        self._tally = tally
        self.failure = Failure()

    @classmethod
    def of(cls, runner, point):
        """The batch of ``runner``'s kept master after it ran ``point`` (the point's scenario,
        columns, loops, statistics, stop test and the names it set), or None where the C cannot run
        the next points exactly."""
        lib = native_loop()
        master = runner.master
        sc, _, _, statistics, stop, _ = point
        if (lib is None or master is None or master.loop != "compiled" or master._plan is None or statistics["peaks"]
                or not (stop is None or isinstance(stop, GoalTest))):
            return None
        try:
            return cls(lib, master, point, runner.timeout)
        except NotCompilable:
            return None

    def takes(self, values):
        """Whether a point with ``values`` can run here (it sets the names the first point set)."""
        return self.names == values.keys()

    def run(self, points):
        """Rows of ``points`` (dicts of values), as many as the C did: up to and including a point
        whose FMI call failed (its instances are then to be reset or made anew before the rest);
        None for a point the Python path is to make (a failure, a distance it cannot decide)."""
        n = len(points)
        values = np.tile(self.base, (n, 1))
        for i, point in enumerate(points):
            for name, value in point.items():
                values[i, self.position[name]] = value
        t = self._tally
        nc = len(self.work.columns)
        outcomes = (Outcome * n)()
        last = np.zeros((n, nc))  # (a point handed back leaves its row unwritten)
        effort, minimum, maximum = np.empty((n, t.n_inputs)), np.empty((n, t.n_extreme)), np.empty((n, t.n_extreme))
        nan = np.empty((n, t.n_extreme), dtype=np.dtype(c_int))
        switches = np.empty((n, t.n_switch), dtype=np.dtype(c_long))
        length = np.empty((n, t.n_paths))
        doubles, ints, longs = (ctypes.POINTER(c) for c in (c_double, c_int, c_long))

        def ptr(array, kind=doubles):
            return array.ctypes.data_as(kind)
        values = np.ascontiguousarray(values)
        done = self.lib.run_batch(ctypes.byref(self.batch), ptr(values), n, outcomes, ptr(last), ptr(effort),
                                  ptr(minimum), ptr(maximum), ptr(nan, ints), ptr(switches, longs), ptr(length),
                                  ctypes.byref(self.failure))
        if done and outcomes[done - 1].status == BATCH_STATUSES["failed"] and self.failure.status >= FATAL:
            # the Python path must not reset an instance after fmi2Fatal (or fmi3Fatal): it frees them
            failing = self.failure.component
            for i, inst in enumerate(self.master.instances[name] for name in self.master.order):
                if failing < 0 or i == failing:
                    inst.failed_status = max(inst.failed_status or 0, self.failure.status)
        rows, view, rows_of_last = [], self.view, as_rows(last[:done], self.integer_columns)
        for i in range(done):
            o = outcomes[i]
            ended = _ENDED.get(o.status)
            if ended is None:  # (failed, or undecided)
                rows.append(None)
                continue
            view.rows, view.first_time, view.last_time, view.last = o.rows, self.sc.start_time, o.last_time, rows_of_last[i]
            view.effort[:], view.minimum[:], view.maximum[:] = effort[i], minimum[i], maximum[i]
            view.nan[:], view.switches[:], view.length[:] = nan[i], switches[i], length[i]
            message = ""
            if ended == RunStatus.STALLED:
                message = self.stop.stall_message(o.last_time)
            elif ended == "timeout":
                message = timeout_message(self.timeout, o.last_time)
            rows.append(outcome_row(dict.fromkeys(OUTCOME_COLUMNS), self.sc, self.loops, [], view, ended, message,
                                    o.wall, o.loop))
        return rows

