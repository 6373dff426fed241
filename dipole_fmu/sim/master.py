"""Fixed-step master algorithms on fmpy's FMU2Slave and FMU3Slave: Gauss-Seidel and Jacobi.

Both use communication points ``t_k = t0 + k h`` (no accumulated drift; the last step is
shortened to land on the stop time) and the standard's initialization (FMI 2.0's setupExperiment
and enter initialization mode, or FMI 3.0's enter initialization mode with the start and stop
time; parameters and start values, propagation of the initial outputs in dependency order, exit
initialization mode). A system may mix FMI 2.0 and 3.0 components: a connection joins variables of
one kind (:mod:`.fmi_types`), and the values are converted between the two C types where they
differ (an fmi2Boolean is an int, an fmi3Boolean a byte; an integer is checked against the range of
a narrower destination type).

* :class:`GaussSeidelMaster` steps the components one after another in the order of their
  declared output dependencies (:func:`~dipole_fmu.sim.system.stepping_order`); each
  component's inputs are set from its sources' newest outputs just before it steps.  For a
  plant and a direct-feedthrough controller this is the zero-order hold with no delay:
  ``u_k = law(x_k)``, ``x_{k+1} = Phi(x_k, u_k, h)``.
* :class:`JacobiMaster` reads every output at ``t_k``, then sets every input, then steps
  every component: the controller's output seen by the plant is one step old
  (``x_{k+1} = Phi(x_k, law(x_{k-1}), h)`` for k >= 1).

Everything is prepared before the step loop (value-reference arrays and buffers per pair of
connected components); the loop makes only FMI calls.  Any FMI status other than OK (Warning
included), and an FMI 3.0 doStep that did not complete its step (terminateSimulation, earlyReturn,
eventHandlingNeeded), stops the run with a :class:`MasterError` naming the component, the time, the
call and the FMU's last message; what was recorded up to then stays in the result writer.
"""
from __future__ import annotations

import math
import sys
import time
from collections import defaultdict
from ctypes import c_float, c_uint

from fmpy.fmi1 import FMICallException

from .instance import STATUS, FmuInstance
from .system import SystemDefinitionError, stepping_order


#: the largest finite Float32
FLOAT32_MAX = 3.4028234663852886e38


class MasterError(RuntimeError):
    """An FMU returned a status other than OK; the message says who, when, what and why."""

    def __init__(self, component, time, call, status, fmu_message):
        self.component, self.time, self.call, self.status = component, time, call, status
        self.fmu_message = fmu_message
        one_line = " ".join(fmu_message.split())  # pythonfmu's messages span lines
        detail = f": {one_line}" if one_line else ""
        outcome = "was not called" if status is None else f"returned {status}"  # None: the master refused it
        super().__init__(f"{component} at t={time:.9g}: {call} {outcome}{detail}")


class _Exchange:
    """Copy a group of values from one component's outputs to another's inputs, one get and one set
    (of the source's and the destination's type: the values are converted between them where the
    C types differ)."""

    __slots__ = ("src", "dst", "get", "set", "src_c", "dst_c", "src_vr", "dst_vr", "n", "buf", "dst_buf", "src_name",
                 "dst_name", "get_name", "set_name", "reuse", "get_args", "set_args", "src_kind",
                 "dst_kind", "dst_vars")

    def __init__(self, src, dst, pairs):
        src_kind, dst_kind = src.fmi_type(pairs[0][0]), dst.fmi_type(pairs[0][1])
        self.src, self.dst = src, dst
        self.src_kind, self.dst_kind = src_kind, dst_kind
        self.src_name, self.dst_name = src.instance_name, dst.instance_name
        n = len(pairs)
        self.n = n
        self.dst_vars = [b for _, b in pairs]
        self.src_vr = (c_uint * n)(*[src.vr(a) for a, _ in pairs])
        self.dst_vr = (c_uint * n)(*[dst.vr(b) for _, b in pairs])
        self.buf = (src_kind.ctype * n)()  # a String is passed on as the source's pointer, set at once
        #: the values in the destination's C type (the same buffer when the types agree)
        self.dst_buf = self.buf if dst_kind.ctype is src_kind.ctype else (dst_kind.ctype * n)()
        self.get, self.set = getattr(src.fmu, src_kind.get), getattr(dst.fmu, dst_kind.set)
        self.get_name, self.set_name = src_kind.get, dst_kind.set
        self.src_c, self.dst_c = src.fmu.component, dst.fmu.component
        self.get_args = (self.src_c, *src.value_args(self.src_vr, n, self.buf))
        self.set_args = (self.dst_c, *dst.value_args(self.dst_vr, n, self.dst_buf))
        #: columns of the recorded row that hold the values this exchange gets, when the source has
        #: not been set or stepped since they were recorded (the get is then not needed); else None
        self.reuse = None

    def convert(self):
        """The values got, into the destination's C type; why one does not fit (or None): an integer
        outside the destination type's range, or a finite number a Float32 cannot hold (it would
        arrive as an infinity)."""
        low_high = self.dst_kind.range
        single = self.dst_kind.ctype is c_float
        for j in range(self.n):
            value = self.buf[j]
            if (low_high is not None and not low_high[0] <= value <= low_high[1]) or (
                    single and math.isfinite(value) and abs(value) > FLOAT32_MAX):
                return (f"{self.src_name} gives {value!r} for {self.dst_name}.{self.dst_vars[j]}, outside "
                        f"the range of its type {self.dst_kind.name}")
            self.dst_buf[j] = value
        return None


class _Sampler:
    """One get of a group of recorded variables of one component and type."""

    __slots__ = ("name", "get", "get_name", "component", "vr", "n", "buf", "columns", "kind", "copy", "args",
                 "fmi_type")

    def __init__(self, inst, items, kind):
        self.name, self.component, self.kind, self.fmi_type = inst.instance_name, inst.fmu.component, kind.kind, kind
        self.get, self.get_name = getattr(inst.fmu, kind.get), kind.get
        self.n = len(items)
        self.vr = (c_uint * self.n)(*[vr for _, vr in items])
        self.buf = (kind.ctype * self.n)()  # Boolean values are recorded as 0 and 1
        self.args = (self.component, *inst.value_args(self.vr, self.n, self.buf))
        self.columns = [column for column, _ in items]  # positions in the recorded row
        #: in the step loop, (exchange, index) holding each value already, got after the component's
        #: step and untouched since (the get is then not needed); else None
        self.copy = None


#: Longest run accepted (communication steps); a longer one is almost surely a unit mistake.
MAX_STEPS = 100_000_000


def time_grid_problem(step, start, stop):
    """Why ``t0 + k h`` cannot be represented up to ``stop`` to within 1e-6 h (or None): one ulp
    of the largest time must be below 1e-6 of the step (start 1e14 with h = 1e-3 gave 500 rows
    with 33 distinct times)."""
    ulp = math.ulp(max(abs(start), abs(stop)))
    if ulp > 1e-6 * step:
        return (f"step {step!r} is too small for times up to {max(abs(start), abs(stop))!r}: doubles there are "
                f"{ulp!r} apart, more than 1e-6 of the step (shift the start time towards 0)")
    return None


class TimeGrid:
    """Communication points ``t_k = t0 + k h`` (no accumulated drift), the last one at the stop
    time; each point is computed on demand, so the grid itself is not stored (the recorded rows
    are, by the result writer)."""

    def __init__(self, start, step, stop):
        self.start, self.step, self.stop = start, step, stop
        self.n = math.ceil((stop - start) / step - 1e-9)  # number of steps

    def __len__(self):
        return self.n + 1

    def __getitem__(self, k):
        if k < 0:
            k += self.n + 1
        if not 0 <= k <= self.n:
            raise IndexError(k)
        return self.stop if k == self.n else self.start + k * self.step


class RunStatus:
    """Why a run ended."""

    COMPLETED, GOAL_REACHED, FAILED, INTERRUPTED = "completed", "goal reached", "failed", "interrupted"


class FixedStepMaster:
    """Base class of the fixed-step masters.

    Parameters
    ----------
    components : list of Component
    connections : list of Connection
    step : float
        Communication step h > 0.
    stop_time : float
    start_time : float
    record : list of (str, str)
        (component, variable) pairs to record at every communication point.
    stop_condition : callable or None
        ``stop_condition(t, values) -> bool`` called after each recorded point with the
        recorded values (a list in the order of ``record``); True ends the run.
    progress : bool or None
        Show a progress bar (default: when stderr is a terminal and the run is long).
    compiled : bool or None
        Run the step loop compiled (:mod:`dipole_fmu.sim.compiled`; the same calls and results as
        the Python loop); None: when it can be built here, else the Python loop.
    """

    algorithm = ""

    def __init__(self, components, connections, step, stop_time, start_time=0.0, record=(),
                 stop_condition=None, progress=None, compiled=None):
        if not (math.isfinite(step) and step > 0):
            raise SystemDefinitionError(f"step must be a finite number > 0, got {step!r}")
        if not (math.isfinite(start_time) and math.isfinite(stop_time) and stop_time > start_time):
            raise SystemDefinitionError(f"stop time {stop_time!r} must be finite and after the start time {start_time!r}")
        if (stop_time - start_time) / step > MAX_STEPS:
            raise SystemDefinitionError(f"step {step!r} gives more than {MAX_STEPS:,} steps up to {stop_time!r}")
        problem = time_grid_problem(step, start_time, stop_time)
        if problem:
            raise SystemDefinitionError(problem)
        self.components = list(components)
        self.connections = list(connections)
        self.step, self.start_time, self.stop_time = float(step), float(start_time), float(stop_time)
        self.record = list(record)
        self.stop_condition = stop_condition
        self.progress = progress
        self.compiled = compiled
        #: which loop ran: "compiled" or "python"
        self.loop = None
        #: the row recorded at the current communication point (the step loop's exchanges reuse it)
        self._recorded = None
        self.instances = {}
        #: set (to a reason) from a signal handler or another thread: the run stops after the
        #: current step with status INTERRUPTED, everything recorded so far kept
        self.stop_requested = None
        self.status = None
        self.message = ""
        self.last_time = None
        #: communication steps completed so far
        self.steps_done = 0
        #: seconds of the step loop (from the first doStep to the end of the last step's recording)
        self.loop_seconds = 0.0
        self._set_up = False

    # -- preparation ---------------------------------------------------------------------
    def setup(self):
        """Instantiate every FMU, find the stepping order and prepare the exchanges (no FMI call
        beyond the instantiation); :meth:`run` calls it if it has not been called.  A problem here
        (an FMU that does not instantiate, an algebraic loop) raises before anything is written.
        On failure the instances made so far are freed."""
        if self._set_up:
            return
        try:
            self._instantiate()
            self._prepare()
        except BaseException:
            self.free()
            raise
        self._set_up = True

    def _instantiate(self):
        for comp in self.components:
            if comp.name in self.instances:
                raise SystemDefinitionError(f"component name {comp.name!r} is used twice")
            self.instances[comp.name] = FmuInstance(comp.fmu, comp.name)
        self.order = stepping_order([c.name for c in self.components], self.connections,
                                    {n: i.model_description for n, i in self.instances.items()})

    def _exchanges(self, dst_name):
        groups = defaultdict(list)
        dst = self.instances[dst_name]
        for c in self.connections:
            if c.dst == dst_name:
                src_kind, dst_kind = self.instances[c.src].fmi_type(c.src_var), dst.fmi_type(c.dst_var)
                if src_kind.kind != dst_kind.kind:
                    raise SystemDefinitionError(f"{c}: a {src_kind.name} cannot be connected to a {dst_kind.name}")
                groups[(c.src, src_kind.get, dst_kind.set)].append((c.src_var, c.dst_var))
        return [_Exchange(self.instances[src], dst, pairs) for (src, _, _), pairs in groups.items()]

    def _prepare(self):
        #: each component's doStep: (call name, function, instance, arguments after t and h)
        self.step_calls = {}
        for name in self.order:
            fname, f, after = self.instances[name].step_call()
            self.step_calls[name] = (fname, f, self.instances[name].fmu.component, after)
        self._checks_outcome = {name for name in self.order if self.instances[name].fmi_version == 3}
        self.exchanges_into = {name: self._exchanges(name) for name in self.order}
        self.all_exchanges = [e for name in self.order for e in self.exchanges_into[name]]
        # recording: for each component one Real and one Integer get
        self.samplers = []
        by_call = {}  # (component, get function) -> (type, [(column, value reference)])
        for i, (comp, var) in enumerate(self.record):
            inst = self.instances[comp]
            kind = inst.fmi_type(var)
            if kind.kind == "string":
                raise SystemDefinitionError(f"{comp}.{var} is a String: it cannot be recorded (not a number)")
            by_call.setdefault((comp, kind.get), (kind, []))[1].append((i, inst.vr(var)))
        for (comp, _), (kind, items) in by_call.items():
            self.samplers.append(_Sampler(self.instances[comp], items, kind))
        # no FMI call that is not needed: an exchange whose values were all recorded at t_k, from a
        # source not set or stepped since (every source under Jacobi, whose gets come first; under
        # Gauss-Seidel a source that steps after the destination), takes them from the row
        recorded = {(s.name, s.get_name, vr): column for s in self.samplers for column, vr in zip(s.columns, s.vr)}
        position = {name: i for i, name in enumerate(self.order)}
        for name in self.order:
            for e in self.exchanges_into[name]:
                columns = [recorded.get((e.src_name, e.get_name, vr)) for vr in e.src_vr]
                untouched = self.algorithm == "jacobi" or position[e.src_name] > position[name]
                if untouched and None not in columns:
                    e.reuse = columns
        # ... and a recording at t_k+1 takes the values an exchange got from a component after its
        # step to t_k+1 when nothing touched it since (Gauss-Seidel: it steps before the destination)
        if self.algorithm == "gauss-seidel":
            got = {(e.src_name, e.get_name, vr): (e, j) for name in self.order for e in self.exchanges_into[name]
                   if e.reuse is None and position[e.src_name] < position[name] for j, vr in enumerate(e.src_vr)}
            for s in self.samplers:
                sources = [got.get((s.name, s.get_name, vr)) for vr in s.vr]
                if None not in sources:
                    s.copy = sources

    # -- FMI calls with error reporting ---------------------------------------------------
    def _fail(self, comp, t, exc):
        inst = self.instances[comp]
        inst.failed(exc)
        label = STATUS[exc.status] if 0 <= exc.status < len(STATUS) else exc.status
        call = getattr(exc, "function", None) or str(exc).split(" ")[0]
        self.status = RunStatus.FAILED
        raise MasterError(comp, t, call, f"{inst.prefix}{label}", inst.last_message()) from None

    def _fail_step(self, comp, t, call, problem):
        """An FMI 3.0 doStep returned OK without completing its step."""
        self.status = RunStatus.FAILED
        raise MasterError(comp, t, call, "fmi3OK", f"{problem}; {self.instances[comp].last_message()}".strip("; "))

    def _call(self, comp, t, fname, f, *args):
        """One FMI call; any status but OK stops the run (fmpy raises above Warning only)."""
        try:
            status = f(*args)
        except FMICallException as exc:
            self._fail(comp, t, exc)
        if status:
            self._fail(comp, t, FMICallException(fname, status))

    def _read(self, e, t):
        """The exchange's get: the source's outputs into its buffer (or, in the step loop, the same
        values from the row recorded at t, see :meth:`_prepare`)."""
        if e.reuse is not None and self._recorded is not None:
            row = self._recorded
            for j, column in enumerate(e.reuse):
                e.buf[j] = row[column]
            return
        self._call(e.src_name, t, e.get_name, e.get, *e.get_args)

    def _write(self, e, t):
        """The exchange's set: its buffer (converted to the destination's type) into the destination's inputs."""
        if e.dst_buf is not e.buf:
            problem = e.convert()
            if problem:
                self.status = RunStatus.FAILED
                raise MasterError(e.dst_name, t, e.set_name, None, problem)
        self._call(e.dst_name, t, e.set_name, e.set, *e.set_args)

    def _transfer(self, e, t):
        self._read(e, t)
        self._write(e, t)

    def _propagate(self, t):
        for e in self.all_exchanges:
            self._transfer(e, t)

    def _initialize(self):
        t0 = self.start_time
        for comp in self.components:
            inst = self.instances[comp.name]
            for fname, f, args in inst.initialization_calls(t0, self.stop_time):
                self._call(comp.name, t0, fname, f, inst.fmu.component, *args)
            try:
                inst.set(**comp.start_values)
            except FMICallException as exc:
                self._fail(comp.name, t0, exc)
        self._propagate(t0)
        for name in self.order:
            inst = self.instances[name]
            fname = f"{inst.prefix}ExitInitializationMode"
            self._call(name, t0, fname, getattr(inst.fmu, fname), inst.fmu.component)
        self._propagate(t0)

    def _sample(self, t, in_loop=False):
        """The recorded row at t (in the step loop, after a step: values exchanges got may be reused)."""
        row = [0.0] * len(self.record)
        call = self._call
        for s in self.samplers:
            if in_loop and s.copy is not None:
                for (e, j), i in zip(s.copy, s.columns):
                    row[i] = e.buf[j]
                continue
            call(s.name, t, s.get_name, s.get, *s.args)
            for j, i in enumerate(s.columns):
                row[i] = s.buf[j]
        return row

    def _do_step(self, name, t, h):
        fname, f, component, after = self.step_calls[name]
        self._call(name, t, fname, f, component, t, h, *after)
        if name in self._checks_outcome:
            problem = self.instances[name].step_outcome(t, h)
            if problem:
                self._fail_step(name, t, fname, problem)

    def step_once(self, t, h):
        """Advance every component from t to t + h (the algorithm's one step)."""
        raise NotImplementedError

    # -- the run --------------------------------------------------------------------------
    def times(self):
        """Communication points t_k = t0 + k h, the last one at the stop time (a TimeGrid)."""
        return TimeGrid(self.start_time, self.step, self.stop_time)

    def run(self, writer):
        """Initialize, step to the stop time (or the stop condition), record into ``writer``.

        Parameters
        ----------
        writer : ResultWriter
            Receives ``writer.row(t, values)`` at every communication point.

        Returns
        -------
        str
            A :class:`RunStatus` value. A failure raises :class:`MasterError` after the
            rows recorded so far were handed to ``writer``.
        """
        times = self.times()
        bar = loop_start = None
        self._recorded = None  # initialization makes every get
        try:
            self.setup()
            self._initialize()
            t = times[0]
            values = self._sample(t)
            writer.row(t, values)
            self.last_time = t
            if self.stop_condition is not None and self.stop_condition(t, values):
                self.status = RunStatus.GOAL_REACHED
                return self.status
            show = self.progress if self.progress is not None else (sys.stderr.isatty() and len(times) > 20000)
            if show:
                from tqdm import tqdm
                bar = tqdm(total=len(times) - 1, unit="step", file=sys.stderr, leave=False, mininterval=0.5)
            stop = self.stop_condition
            h = self.step
            last = len(times) - 2
            tail = times[-1] - times[-2]
            if abs(tail - h) <= 1e-9 * h:
                tail = h  # the stop time is on the grid: every step is exactly h
            lib = None
            if self.compiled is not False:
                from .compiled import native_loop
                lib = native_loop()
                if lib is None and self.compiled:
                    raise SystemDefinitionError("the compiled loop cannot be built here (no C compiler)")
            plan = None if lib is None else self._compiled_plan(times, len(values))  # (set-up, not timed)
            self.loop = "python" if plan is None else "compiled"
            loop_start = time.perf_counter()
            if plan is not None:
                return self._run_compiled(lib, plan, times, writer, bar, values)
            for k in range(len(times) - 1):
                if self.stop_requested is not None:
                    self.status = RunStatus.INTERRUPTED
                    self.message = f"interrupted ({self.stop_requested}) at t={times[k]:.9g}"
                    return self.status
                t, t_next = times[k], times[k + 1]
                self._recorded = values
                self.step_once(t, h if k < last else tail)
                self.steps_done = k + 1
                values = self._sample(t_next, in_loop=True)
                writer.row(t_next, values)
                self.last_time = t_next
                if bar is not None and k % 1000 == 999:
                    bar.update(self.steps_done - bar.n)
                if stop is not None and stop(t_next, values):
                    self.status = RunStatus.GOAL_REACHED
                    return self.status
            self.status = RunStatus.COMPLETED
            return self.status
        except KeyboardInterrupt:
            self.status = RunStatus.INTERRUPTED
            self.message = f"interrupted (KeyboardInterrupt) at t={self.last_time!r}"
            return self.status
        finally:
            self._recorded = None
            if loop_start is not None:
                self.loop_seconds = time.perf_counter() - loop_start
            if bar is not None:
                bar.update(self.steps_done - bar.n)  # the steps since the last update
                bar.close()
            self.free()

    #: the compiled loop comes back to Python about this often (interrupts, progress, the rows
    #: handed over): a chunk's steps follow the measured speed, from FIRST_CHUNK steps, within
    #: MIN_CHUNK steps and CHUNK_VALUES recorded values (the row buffer; 128 kB stays in the cache,
    #: measured fastest of 2^12..2^17) or MAX_CHUNK steps
    CHUNK_SECONDS = 0.01
    FIRST_CHUNK, MIN_CHUNK, MAX_CHUNK, CHUNK_VALUES = 1024, 256, 65536, 1 << 14

    def _compiled_plan(self, times, n_columns):
        """The compiled loop's plan, or None where the system has a type it does not exchange (then the
        Python loop runs, unless the compiled one was asked for)."""
        from .compiled import CompiledPlan, NotCompilable
        largest = max(self.MIN_CHUNK, min(self.MAX_CHUNK, self.CHUNK_VALUES // max(n_columns, 1)))
        try:
            return CompiledPlan(self, times, largest)
        except NotCompilable as exc:
            if self.compiled:
                raise SystemDefinitionError(f"the compiled loop cannot run this system: {exc}") from None
            return None

    def _run_compiled(self, lib, plan, times, writer, bar, values):
        """The step loop of :meth:`run`, compiled: chunks of steps in C, rows handed to ``writer``
        (``values``: the row recorded at the start)."""
        n_columns = len(values)
        largest = plan.chunk
        chunk = min(self.FIRST_CHUNK, largest)
        plan.previous[:n_columns] = values
        blocks = hasattr(writer, "block")
        stop = self.stop_condition
        n = len(times) - 1
        k = 0
        while k < n:
            if self.stop_requested is not None:
                self.status = RunStatus.INTERRUPTED
                self.message = f"interrupted ({self.stop_requested}) at t={times[k]:.9g}"
                return self.status
            asked = min(k + chunk, n) - k
            started = time.perf_counter()
            done, chunk_times, block, failure, near = plan.run(lib, k, k + asked)
            elapsed = time.perf_counter() - started
            if done == asked and elapsed > 0:
                chunk = int(min(max(done * self.CHUNK_SECONDS / elapsed, self.MIN_CHUNK), largest))
            if done:
                plan.previous[:n_columns] = block[-1]
            if done and not plan.tests_every_row and blocks:  # the whole chunk at once
                writer.block(chunk_times, block, plan.integer_columns)
                self.steps_done, self.last_time = k + done, times[k + done]
                if near and stop(times[k + done], plan.as_rows(block[-1:])[0]):  # no earlier row of the chunk was near
                    self.status = RunStatus.GOAL_REACHED
                    return self.status
            elif done:
                for i, values in enumerate(plan.as_rows(block)):
                    t_next = times[k + i + 1]
                    self.steps_done = k + i + 1
                    writer.row(t_next, values)
                    self.last_time = t_next
                    if stop is not None and stop(t_next, values):  # (the C may have stepped beyond: not recorded)
                        self.status = RunStatus.GOAL_REACHED
                        return self.status
            if bar is not None:
                bar.update(k + done - bar.n)
            if failure is not None:
                name = plan.names[failure.component]
                call = plan.calls[failure.call] if failure.call >= 0 else self.step_calls[name][0]
                if failure.status < 0:  # an FMI 3.0 doStep returned OK without completing its step
                    self._fail_step(name, failure.t, call, self.instances[name].step_outcome(failure.t, self.step))
                if failure.call >= 0 and any(s.get_name == call and s.name == plan.names[failure.component]
                                             for s in self.samplers) and failure.t == times[k + done + 1]:
                    self.steps_done = k + done + 1  # the step was done; its values could not be read
                self._fail(plan.names[failure.component], failure.t, FMICallException(call, failure.status))
            k += done
        self.status = RunStatus.COMPLETED
        return self.status

    def free(self):
        """Terminate and free every instance (none after a fatal status); a later :meth:`run` starts
        with new instances."""
        for inst in self.instances.values():
            inst.free()
        self.instances = {}
        self._set_up = False


class GaussSeidelMaster(FixedStepMaster):
    """Sequential stepping in dependency order; no delay through direct feedthrough."""

    algorithm = "gauss-seidel"

    def step_once(self, t, h):
        transfer, do_step = self._transfer, self._do_step
        for name in self.order:
            for e in self.exchanges_into[name]:
                transfer(e, t)
            do_step(name, t, h)


class JacobiMaster(FixedStepMaster):
    """Every component steps on the previous exchange (one step of delay)."""

    algorithm = "jacobi"

    def step_once(self, t, h):
        for e in self.all_exchanges:
            self._read(e, t)
        for e in self.all_exchanges:
            self._write(e, t)
        for name in self.order:
            self._do_step(name, t, h)


MASTERS = {m.algorithm: m for m in (GaussSeidelMaster, JacobiMaster)}
