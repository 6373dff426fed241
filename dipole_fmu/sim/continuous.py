"""The continuous master: a system of Model Exchange FMUs integrated as one ODE by scipy's
integrators, the FMUs' state events located by their event indicators.

The continuous states of every component are one vector; the right-hand side sets the time and
each component's states, moves the connected values into continuous inputs in dependency order (a
component's outputs are read once the inputs they depend on are set:
:func:`~.system.stepping_order`; a discrete input is set only in initialization and event mode, as
the standard says) and gets the derivatives. The integrator (an :class:`scipy.integrate.OdeSolver`)
is driven step by step as ``solve_ivp`` drives it, so that a row is written as soon as the
integration passes it and a stop request (a signal, a time limit) is seen after every step. An event
is an indicator whose domain (FMI's: z > 0 or z <= 0) changed over a step; its root is located in
the step's dense output (``brentq``, ``solve_ivp``'s tolerances). At the first root of a step the
master goes to just past it (where the indicator is in its new domain, never beyond the step: the
FMUs decide their discrete states from the values there, as an importer whose integrator returns
the right end of the root's bracket does), makes the event iteration (enter event mode, update the
discrete states of every component and move the values until no update is asked for) and
integrates on in continuous-time mode. The goal of the scenario (its stop condition) is an event of
its own: the run ends on the row at the goal's time.

Rows are recorded on the scenario's output grid (``t_k = t0 + k h``, :class:`~.time_grid.TimeGrid`),
and the last one at the goal's time if the goal ends the run. The switches (a discrete output that
an event changed) are kept in :attr:`ContinuousMaster.switches`. The method and tolerances are
those of the library's continuous reference (:mod:`dipole_fmu.analysis.reference`): DOP853,
``rtol = 1e-10``, ``atol = 1e-12``.

The pythonfmu FMUs are co-simulation only: a system with one is refused naming it.
"""
from __future__ import annotations

import ctypes
import time
from ctypes import POINTER, c_double, c_size_t, c_uint

import numpy as np

from ..errors import FmiCallError, SystemDefinitionError
from .exchange import Exchange, Sampler
from .instance import MODEL_EXCHANGE, FmuInstance
from .stop import RunEnding, RunStatus
from .system import stepping_order
from .time_grid import TimeGrid, time_grid_problems

#: events a run may have before it is refused as chattering (a Zeno run)
MAX_EVENTS = 100_000

#: the tolerance of an event's root in time (solve_ivp's: 4 ulp of 1)
EPS = 4 * np.finfo(float).eps


def _changed_domains(g, g_new, direction):
    """The event functions whose domain (FMI's: z > 0 or z <= 0) changed from ``g`` to ``g_new``:
    either way for ``direction`` 0, from > 0 to <= 0 for a negative one (the goal's margin). (Not
    solve_ivp's rule, which also fires for a function that leaves 0 without changing its domain:
    an indicator left at 0 by an event fired again at once, and the step past it ran away.)"""
    before, after = g > 0, g_new > 0
    return np.flatnonzero((before != after) & ((direction == 0) | (before & (direction < 0))))


def _continuous_input(inst, name):
    """Whether an input may be set in continuous-time mode: a Real (Float) of continuous variability."""
    var = inst.variable(name)
    return var.variability == "continuous" and var.type in ("Real", "Float32", "Float64")


def _direct(inst, name, *argtypes):
    """The FMU's C function ``name`` called directly, not through fmpy's logging wrapper (the
    right-hand side makes millions of calls): ``f(instance, *arguments)``, its status returned."""
    address = ctypes.cast(getattr(inst.library, name), ctypes.c_void_p).value
    return ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, *argtypes)(address)


class _Calls:
    """One instance's calls of the continuous-time mode, direct; any status but OK raises through the
    instance's one error path."""

    def __init__(self, inst):
        me = inst.model_exchange_calls
        self.inst, self.component = inst, inst.fmu.component
        self.set_time = _direct(inst, me["time"], c_double)
        self.set_states = _direct(inst, me["set states"], POINTER(c_double), c_size_t)
        self.derivatives = _direct(inst, me["derivatives"], POINTER(c_double), c_size_t)
        self.indicators = _direct(inst, me["event indicators"], POINTER(c_double), c_size_t)

    def check(self, name, status, t):
        if status:
            raise self.inst.error(self.inst.model_exchange_calls.get(name, name), status, t)


def _value_call(inst, name, kind):
    """A get or set of one type, direct (FMI 3.0's takes the count of values once more)."""
    extra = (c_size_t,) if inst.fmi_version == 3 else ()
    return _direct(inst, name, POINTER(c_uint), c_size_t, POINTER(kind.ctype), *extra)


class ContinuousMaster(RunEnding):
    """Integrate a system of Model Exchange FMUs (the constructor of the fixed-step masters;
    ``step`` is the output interval; ``compiled`` and ``keep_instances`` are ignored: the instances
    are made a run).

    ``method``: solve_ivp's method, DOP853 by default (the reference's: the loops are not stiff); an
    implicit one (``"Radau"``, ``"BDF"``, ``"LSODA"``) is given the system's Jacobian from the FMUs'
    directional derivatives (:meth:`jacobian`)."""

    algorithm = "continuous"
    method, rtol, atol = "DOP853", 1e-10, 1e-12
    #: solve_ivp's methods that take a Jacobian
    IMPLICIT = ("Radau", "BDF", "LSODA")

    def __init__(self, components, connections, step, stop_time, start_time=0.0, record=(),
                 stop_condition=None, progress=None, compiled=None, method=None, keep_instances=False):
        problems = time_grid_problems(step, start_time, stop_time)
        if problems:
            raise SystemDefinitionError("; ".join(problems))
        self.components, self.connections = list(components), list(connections)
        self.step, self.start_time, self.stop_time = float(step), float(start_time), float(stop_time)
        self.record = list(record)
        self.stop_condition = stop_condition
        self.instances = {}
        self.loop = "continuous"
        self.stop_requested = None
        self.status, self.message, self.last_time = None, "", None
        self.steps_done = 0  # (the integrator's steps are not counted: rows recorded after the first)
        self.loop_seconds = 0.0
        #: (time, "component.variable", before, after) of every discrete output an event changed
        self.switches = []
        #: the events located (state events, the goal included)
        self.events = 0
        self._set_up = False
        self._at = None
        if method is not None:
            self.method = method

    # -- preparation ---------------------------------------------------------------------
    def setup(self):
        """Instantiate every FMU for Model Exchange and prepare the exchanges and the recording."""
        if self._set_up:
            return
        try:
            for comp in self.components:
                if comp.name in self.instances:
                    raise SystemDefinitionError(f"component name {comp.name!r} is used twice")
                self.instances[comp.name] = FmuInstance(comp.fmu, comp.name, interface=MODEL_EXCHANGE)
            order = stepping_order([c.name for c in self.components], self.connections,
                                   {n: i.model_description for n, i in self.instances.items()})
            self._flow = [e for name in order for e in self._exchanges_from(name)]
            #: each exchange with its direct get and set; those into continuous inputs, the only
            #: inputs that may be set in continuous-time mode (a discrete input only at an event)
            self._direct_flow = [(e, _value_call(e.src, e.get_name, e.src_kind), _value_call(e.dst, e.set_name, e.dst_kind))
                                 for e in self._flow]
            self._continuous_flow = [d for d in self._direct_flow if _continuous_input(d[0].dst, d[0].dst_vars[0])]
            self._calls = {name: _Calls(inst) for name, inst in self.instances.items()}
            self._samplers = []
            by_call = {}
            for i, (comp, var) in enumerate(self.record):
                inst = self.instances[comp]
                kind = inst.fmi_type(var)
                by_call.setdefault((comp, kind.get), (kind, []))[1].append((i, inst.vr(var)))
            for (comp, _), (kind, items) in by_call.items():
                self._samplers.append(Sampler(self.instances[comp], items, kind))
            #: each sampler with its direct get
            self._direct_samplers = [(s, _value_call(self.instances[s.name], s.get_name, s.fmi_type))
                                     for s in self._samplers]
            self._order = order
            self._with_states = [i for i in self.instances.values() if i.nx]
            self._with_events = [i for i in self.instances.values() if i.nz]
            offsets = np.cumsum([0] + [i.nx for i in self._with_states])
            self._slices = [slice(a, b) for a, b in zip(offsets[:-1], offsets[1:])]
            #: the position of each state derivative in the system's state vector
            self._state_index = {(inst.instance_name, der): part.start + k for inst, part in zip(self._with_states, self._slices)
                                 for k, der in enumerate(inst.derivative_names)}
            self._buffers = {i.instance_name: ((c_double * max(i.nx, 1))(), (c_double * max(i.nz, 1))())
                             for i in self.instances.values()}
            self._discrete = [(inst, v) for inst in self.instances.values() for v in inst.model_description.modelVariables
                              if v.causality == "output" and v.variability == "discrete"]
        except BaseException:
            self.free()
            raise
        self._set_up = True

    def _exchanges_from(self, src):
        groups = {}
        for c in self.connections:
            if c.src == src:
                dst = self.instances[c.dst]
                src_kind, dst_kind = self.instances[src].fmi_type(c.src_var), dst.fmi_type(c.dst_var)
                if src_kind.kind != dst_kind.kind:
                    raise SystemDefinitionError(f"{c}: a {src_kind.name} cannot be connected to a {dst_kind.name}")
                key = (c.dst, src_kind.get, dst_kind.set, _continuous_input(dst, c.dst_var))
                groups.setdefault(key, []).append((c.src_var, c.dst_var))
        return [Exchange(self.instances[src], self.instances[key[0]], pairs) for key, pairs in groups.items()]

    # -- the FMUs as one ODE ---------------------------------------------------------------
    def _propagate(self, t, flow=None):
        """Move the connected values in dependency order: every one (``flow`` None: in event and
        initialization mode) or those of ``flow``."""
        for e, get, put in self._direct_flow if flow is None else flow:
            status = get(*e.get_args)
            if status:
                raise e.src.error(e.get_name, status, t)
            if e.dst_buf is not e.buf:
                problem = e.convert()
                if problem:
                    raise FmiCallError(e.dst_name, e.set_name, None, problem, t)
            status = put(*e.set_args)
            if status:
                raise e.dst.error(e.set_name, status, t)

    def _states(self):
        x = np.empty(sum(i.nx for i in self._with_states))
        for inst, part in zip(self._with_states, self._slices):
            buf = self._buffers[inst.instance_name][0]
            inst.model_exchange("states", buf, inst.nx)
            x[part] = np.frombuffer(buf)
        return x

    def _evaluate(self, t, x):
        """The FMUs at time t and states x, their connected values moved (once per (t, x))."""
        if self._at is not None and self._at[0] == t and np.array_equal(self._at[1], x):
            return
        for calls in self._calls.values():
            calls.check("time", calls.set_time(calls.component, t), t)
        for inst, part in zip(self._with_states, self._slices):
            buf, calls = self._buffers[inst.instance_name][0], self._calls[inst.instance_name]
            np.frombuffer(buf)[:] = x[part]
            calls.check("set states", calls.set_states(calls.component, buf, inst.nx), t)
        self._propagate(t, self._continuous_flow)
        self._at = (t, np.array(x, copy=True))

    def _rhs(self, t, x):
        self._evaluate(t, x)
        dx = np.empty_like(x)
        for inst, part in zip(self._with_states, self._slices):
            buf, calls = self._buffers[inst.instance_name][0], self._calls[inst.instance_name]
            calls.check("derivatives", calls.derivatives(calls.component, buf, inst.nx), t)
            dx[part] = np.frombuffer(buf)
        return dx

    def jacobian(self, t, x):
        """d (state derivatives) / d (states) of the whole system at (t, x), from the FMUs'
        directional derivatives, through the connections in dependency order: each connected output's
        derivative by the states is its FMU's derivative by its inputs (and states) times theirs."""
        self._evaluate(t, x)
        n = len(x)
        by_state = {}  # (component, variable) -> its row d value / d x
        for inst, part in zip(self._with_states, self._slices):
            for k, name in enumerate(inst.state_names):
                row = np.zeros(n)
                row[part.start + k] = 1.0
                by_state[(inst.instance_name, name)] = row
        rows = dict(by_state)

        def knowns_of(name):
            inputs = [(c.dst_var, rows[(c.src, c.src_var)]) for c in self.connections
                      if c.dst == name and (c.src, c.src_var) in rows]
            states = self.instances[name].state_names
            return [v for v, _ in inputs] + list(states), [r for _, r in inputs] + [by_state[(name, s)] for s in states]
        for name in self._order:  # the connected outputs, in dependency order
            inst = self.instances[name]
            outputs = sorted({c.src_var for c in self.connections if c.src == name} - set(inst.state_names))
            knowns, known_rows = knowns_of(name)
            if outputs and knowns:
                chained = inst.directional_derivatives(outputs, knowns, t) @ np.array(known_rows)
                rows.update({(name, out): chained[i] for i, out in enumerate(outputs)})
        dx = np.zeros((n, n))
        for inst in self._with_states:  # then each state derivative, every input known
            knowns, known_rows = knowns_of(inst.instance_name)
            chained = inst.directional_derivatives(inst.derivative_names, knowns, t) @ np.array(known_rows)
            for k, der in enumerate(inst.derivative_names):
                dx[self._state_index[(inst.instance_name, der)]] = chained[k]
        return dx

    def _indicators(self, t, x):
        if getattr(self, "_z_at", None) is not None and self._z_at[0] == t and np.array_equal(self._z_at[1], x):
            return self._z_at[2]
        self._evaluate(t, x)
        z = []
        for inst in self._with_events:
            buf, calls = self._buffers[inst.instance_name][1], self._calls[inst.instance_name]
            calls.check("event indicators", calls.indicators(calls.component, buf, inst.nz), t)
            z.extend(buf)
        self._z_at = (t, np.array(x, copy=True), np.array(z))
        return self._z_at[2]

    def _sample(self, t):
        row = [0.0] * len(self.record)
        for s, get in self._direct_samplers:
            status = get(*s.args)
            if status:
                raise self.instances[s.name].error(s.get_name, status, t)
            for j, i in enumerate(s.columns):
                row[i] = s.buf[j]
        return row

    def _row(self, t, x):
        self._evaluate(t, x)
        return self._sample(t)

    def _goal_margin(self, t, x):
        """< 0 once the goal is reached: max(position error - its tolerance, heading error - its
        tolerance) of the stop condition's state (continuous in the state)."""
        goal = self.stop_condition
        row = self._row(t, x)
        pos, head, _ = goal.stop.error([row[i] for i in goal.columns])
        if goal.stop.heading_tolerance is None:
            return pos - goal.stop.tolerance
        return max(pos - goal.stop.position_tolerance, head - goal.stop.heading_tolerance)

    # -- events ---------------------------------------------------------------------------
    def _discrete_values(self, t):
        return [inst.get(v.name)[0] for inst, v in self._discrete]

    def _event_iteration(self, t, x):
        """Event mode at (t, x): update every component's discrete states (and move the values) until
        none asks for another update; back in continuous-time mode."""
        self._evaluate(t, x)  # (the FMUs hold the values of the last evaluation, which may be another)
        before = self._discrete_values(t)
        for inst in self.instances.values():
            inst.model_exchange("event mode", time=t)
        self._update(t)
        for inst in self.instances.values():
            inst.model_exchange("continuous-time mode", time=t)
        for (inst, v), old, new in zip(self._discrete, before, self._discrete_values(t)):
            if old != new:
                self.switches.append((t, f"{inst.instance_name}.{v.name}", old, new))
        self._at = self._z_at = None

    def _update(self, t):
        for _ in range(100):
            again = False
            for inst in self.instances.values():
                need, terminate, _ = inst.update_discrete_states(time=t)
                if terminate:
                    raise FmiCallError(inst.instance_name, "the event update", 0, "the FMU asked to terminate the "
                                       "simulation (terminateSimulation)", t, "terminateSimulation")
                again = again or need
            self._propagate(t)
            if not again:
                return
        raise FmiCallError(self.components[0].name, "the event iteration", 0, "no fixed point after 100 updates", t,
                           "no fixed point")

    def _past(self, t, sol, t_end, indicator, above):
        """(t', x') just past the root ``t`` of ``indicator`` in the integrator's step that ends at
        ``t_end`` (``sol``: the step's dense output), where the indicator is in FMI's other domain
        than before the event (``above``: it was > 0; the domains are z > 0 and z <= 0): from the root
        itself, steps doubled from 1e-14 (1 + |t|) s until it is, never past the step's end (where it
        is, by the event's detection). The FMUs decide their discrete states there, as under an
        importer that stops where the indicator has changed its domain."""
        tn, tau = t, 1e-14 * (1.0 + abs(t))
        while True:
            xn = np.asarray(sol(tn), dtype=float)
            if (indicator(tn, xn) > 0) != above or tn >= t_end:
                return tn, xn
            tn, tau = min(t + tau, t_end), 2.0 * tau

    # -- the run --------------------------------------------------------------------------
    def _initialize(self):
        t0 = self.start_time
        for comp in self.components:
            inst = self.instances[comp.name]
            for fname, f, args in inst.initialization_calls(t0, self.stop_time):
                inst.call_function(fname, f, (inst.fmu.component, *args), t0)
            inst.set_values(comp.start_values, t0)
        self._propagate(t0)
        for inst in self.instances.values():
            inst.call(f"{inst.prefix}ExitInitializationMode", time=t0)
        self._propagate(t0)
        self._update(t0)  # (initialization ends in event mode)
        for inst in self.instances.values():
            inst.model_exchange("continuous-time mode", time=t0)

    def _event_values(self, t, x):
        """Every event function at (t, x): the components' event indicators, then the goal's margin."""
        z = self._indicators(t, x) if self._n_z else np.empty(0)
        return np.append(z, self._goal_margin(t, x)) if self._goal else z

    def _solver(self, t, x, t_bound):
        """A new :class:`scipy.integrate.OdeSolver` of :attr:`method` from (t, x) to ``t_bound``."""
        import scipy.integrate  # (here: the fixed-step masters' runs and workers do not import it)
        solver = getattr(scipy.integrate, self.method, None) if isinstance(self.method, str) else self.method
        if not (isinstance(solver, type) and issubclass(solver, scipy.integrate.OdeSolver)):
            raise SystemDefinitionError(f"method {self.method!r} is no solve_ivp method (RK45, RK23, DOP853, Radau, "
                                        "BDF, LSODA)")
        jac = {"jac": self.jacobian} if self.method in self.IMPLICIT else {}
        return solver(self._rhs, t, x, t_bound, rtol=self.rtol, atol=self.atol, **jac)

    def run(self, writer):
        """Initialize, integrate to the stop time (or the goal), record into ``writer``; the status.

        The integration is ``solve_ivp``'s loop, step by step on its solver (the same steps, event
        roots and rows): each row is written when the integration passes it, and a stop request (a
        signal, a time limit) is seen after every step of the integrator."""
        from scipy.optimize import brentq  # (solve_ivp's root finder, with its tolerances)

        times = TimeGrid(self.start_time, self.step, self.stop_time)
        loop_start = None
        try:
            self.setup()
            self._initialize()
            t, x = times[0], self._states()
            values = self._row(t, x)
            writer.row(t, values)
            self.last_time = t
            stop = self.stop_condition
            if stop is not None and (outcome := stop(t, values)):
                return self._stopped(outcome)
            self._goal = getattr(stop, "stop", None) is not None
            self._n_z = sum(i.nz for i in self._with_events)
            #: each event function's direction (solve_ivp's): any for an indicator, falling for the goal
            direction = np.append(np.zeros(self._n_z), [-1.0] if self._goal else [])
            k = 1  # the next row's index on the grid
            loop_start = time.perf_counter()
            while True:  # a segment: from the start or an event to the next event or the stop time
                while k < len(times) and times[k] < t:  # (a grid point within the step past an event's root)
                    k += 1
                solver = self._solver(t, x, times[len(times) - 1])
                g = self._event_values(t, x)
                while True:
                    if self._expired():
                        return self._interrupted(self.last_time)
                    message = solver.step()
                    if solver.status == "failed":
                        raise FmiCallError(self.components[0].name, "the integration", 0,
                                           f"{self.method}: {message}", solver.t, "a failure")
                    t_old, t_new = solver.t_old, solver.t
                    sol, index = None, None
                    if len(direction):
                        g_new = self._event_values(t_new, solver.y)
                        active = _changed_domains(g, g_new, direction)
                        if len(active):
                            sol = solver.dense_output()
                            roots = [brentq(lambda s, j=j: self._event_values(s, sol(s))[j], t_old, t_new,
                                            xtol=EPS, rtol=EPS) for j in active]
                            first = int(np.argmin(roots))  # (every event is terminal: the first one ends the segment)
                            index, t_root, above = int(active[first]), roots[first], bool(g[active[first]] > 0)
                            t_end, t_new = t_new, t_root
                        g = g_new
                    while k < len(times) and times[k] <= t_new:  # the rows the step passed (solve_ivp's t_eval)
                        if sol is None:
                            sol = solver.dense_output()
                        tk = times[k]
                        values = self._row(tk, sol(tk))
                        writer.row(tk, values)
                        self.last_time = tk
                        k += 1
                        self.steps_done += 1
                        if stop is not None and (outcome := stop(tk, values)):
                            return self._stopped(outcome)
                    if index is not None:
                        break
                    if solver.status == "finished":
                        self.status = RunStatus.COMPLETED
                        return self.status
                t = float(t_new)
                self.events += 1
                if self.events > MAX_EVENTS:
                    raise FmiCallError(self.components[0].name, "the integration", 0, f"more than {MAX_EVENTS} "
                                       "events (the run chatters)", t, "a failure")
                if self._goal and index == self._n_z:
                    t, x = self._past(t, sol, t_end, self._goal_margin, True)
                    if self.last_time is None or t > self.last_time:
                        writer.row(t, self._row(t, x))
                        self.last_time = t
                        self.steps_done += 1
                    return self._stopped(True)
                t, x = self._past(t, sol, t_end, lambda s, y: self._indicators(s, y)[index], above)
                self._event_iteration(t, x)
        except FmiCallError:
            self.status = RunStatus.FAILED
            raise
        except KeyboardInterrupt:
            return self._keyboard_interrupt()
        finally:
            if loop_start is not None:
                self.loop_seconds = time.perf_counter() - loop_start
            self.free()

    def free(self):
        """Free every instance (terminating it first where allowed)."""
        for inst in self.instances.values():
            inst.free()
