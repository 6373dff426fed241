"""One FMU instance through fmpy's ``FMU2Slave`` or ``FMU3Slave`` (co-simulation) or ``FMU2Model`` or
``FMU3Model`` (Model Exchange), addressed by variable name: :class:`Fmi2Instance` and
:class:`Fmi3Instance`, made by ``FmuInstance(path, name)`` (``interface=MODEL_EXCHANGE`` for the
second).

A thin layer: the FMI calls keep the standard's names (``fmi2SetReal``, ``fmi3DoStep``, ...) and
go straight to fmpy; this layer adds a logger that keeps the FMU's messages (so that an error
can be reported with what the FMU said), name -> value reference lookup, and **one error path**:
every call goes through :meth:`FmuInstance.call_function`, and any status but OK (Warning included)
raises :class:`~dipole_fmu.errors.FmiCallError` naming the instance, the call, the status and the
FMU's last message. What differs between the versions is in the two subclasses: the
instantiation, the calls up to initialization mode, doStep's arguments and outcome, the value
count of gets and sets, and fmpy's names of the FMU-state calls. The types of both versions are in
:mod:`.fmi_types`.
"""
from __future__ import annotations

from ctypes import byref, c_bool, c_double, c_uint
from pathlib import Path

import numpy as np
from fmpy.fmi1 import FMICallException, calloc, free
from fmpy.fmi2 import (FMU2Model, FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2EventInfo)
from fmpy.fmi3 import FMU3Model, FMU3Slave

from ..errors import FmiCallError, FmuLoadError
from .fmi_types import TYPES, fmi_version
from .loaded import interface_library, load_fmu

STATUS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")
#: the interfaces an instance is made for
CO_SIMULATION, MODEL_EXCHANGE = "co-simulation", "Model Exchange"
#: the status that allows no call but freeing the instance
FATAL = 4


def status_name(prefix, status):
    """``fmi2Error`` and the like, for a status returned by an FMI call."""
    return f"{prefix}{STATUS[status]}" if 0 <= status < len(STATUS) else f"{prefix} status {status}"


# fmpy's logger proxy (which formats the FMU's printf-style messages) keeps ONE Python logger
# for the whole process: the last one installed.  So there is one process-wide dispatcher, and
# each FMI 2.0 instance's callbacks carry its own componentEnvironment, by which messages are routed.
_INSTANCES = {}
_next_id = [1]


def _dispatch(env, instance_name, status, category, message):
    inst = _INSTANCES.get(env or 0)
    if inst is not None:
        inst._log(status, category, message)


_DISPATCH = fmi2CallbackLoggerTYPE(_dispatch)


def _interface_advice(md, interface):
    """What a user can do about an FMU without the ``interface`` a master needs."""
    if interface == CO_SIMULATION:
        return " (a Model Exchange FMU: --master continuous integrates it)"
    if (md.generationTool or "").startswith("PythonFMU"):
        return " (a pythonfmu FMU is co-simulation only: build it with --backend native)"
    return " (a co-simulation FMU: a fixed-step master, gauss-seidel or jacobi, runs it)"


class FmuInstance:
    """An instantiated co-simulation FMU; ``FmuInstance(path, name)`` makes the instance class of
    the FMU's version (:class:`Fmi2Instance` or :class:`Fmi3Instance`).

    Parameters
    ----------
    fmu_path : path-like
        The .fmu file.
    instance_name : str
        Instance name passed to fmi2Instantiate or fmi3InstantiateCoSimulation.
    logging_on : bool
        Passed to the instantiation (pythonfmu forwards error details only through the logger).
    interface : str
        :data:`CO_SIMULATION` (the default) or :data:`MODEL_EXCHANGE` (refused with
        :class:`~dipole_fmu.errors.FmuLoadError` for an FMU without that interface).

    Attributes
    ----------
    model_description : fmpy.model_description.ModelDescription
    fmi_version : int
        2 or 3.
    prefix : str
        ``"fmi2"`` or ``"fmi3"``: the prefix of the version's function names.
    variables : dict
        ModelVariable by name.
    messages : list of (str, str, str)
        (status, category, message) of every message the FMU logged.
    fmu : fmpy.fmi2.FMU2Slave or fmpy.fmi3.FMU3Slave
        The raw fmpy object, for calls this class does not wrap.
    """

    fmi_version = 0
    prefix = ""
    #: doStep reports whether it completed its step besides its status (:meth:`step_outcome`)
    step_has_outcome = False

    def __new__(cls, fmu_path, instance_name, logging_on=True, interface=CO_SIMULATION):
        if cls is FmuInstance:
            cls = Fmi3Instance if fmi_version(load_fmu(Path(fmu_path)).model_description) == 3 else Fmi2Instance
        return super().__new__(cls)

    def __init__(self, fmu_path, instance_name, logging_on=True, interface=CO_SIMULATION):
        self.path = Path(fmu_path)
        self.instance_name = instance_name
        loaded = load_fmu(self.path)  # extracted and loaded once per process (by content)
        self.model_description = loaded.model_description
        self.interface = interface
        declared = (self.model_description.modelExchange if interface == MODEL_EXCHANGE
                    else self.model_description.coSimulation)
        if declared is None:
            raise FmuLoadError(f"{self.path}: {self.model_description.modelName} has no {interface} interface"
                               + _interface_advice(self.model_description, interface))
        #: the modelIdentifier of the interface
        self.model_identifier = declared.modelIdentifier
        #: Model Exchange: the numbers of continuous states and of event indicators
        self.nx = self.model_description.numberOfContinuousStates
        self.nz = self.model_description.numberOfEventIndicators
        self._types = TYPES[self.fmi_version]
        self.unzip_dir = loaded.unzip_dir
        #: the FMU's library (ctypes), the one fmpy calls: the compiled loop takes its functions from it
        self.library_path, self.library = interface_library(loaded, self.model_identifier)
        self.variables = {v.name: v for v in self.model_description.modelVariables}
        self.messages = []
        self._freed = True  # until instantiated
        self.failed_status = None
        self._env_id = None
        self.fmu = self._instantiate(loaded, logging_on)
        self._freed = False

    def _instantiate(self, loaded, logging_on):
        raise NotImplementedError

    def _refused(self, call):
        """The FmuLoadError of an instantiation that returned NULL."""
        said = f": {' '.join(self.last_message().split())}" if self.messages else ""
        return FmuLoadError(f"{self.path}: {call} of {self.instance_name!r} failed{said}")

    # -- the one error path ----------------------------------------------------------------
    def call_function(self, fname, f, args, time=None):
        """``f(*args)``, the FMI function ``fname``; any status but OK raises FmiCallError (fmpy
        itself raises only above Warning). ``time``: the simulation time, for the message."""
        try:
            status = f(*args)
        except FMICallException as exc:
            status = exc.status
        if status:
            raise self.error(fname, status, time)

    def error(self, call, status, time=None, problem=""):
        """The :class:`~dipole_fmu.errors.FmiCallError` of a call that returned ``status`` (recorded:
        after a fatal status :meth:`free` makes no call), or, with ``problem``, of a call that returned
        OK without doing its job."""
        if status:
            self.failed_status = max(self.failed_status or 0, status)
        said = "; ".join(p for p in (problem, self.last_message()) if p)
        return FmiCallError(self.instance_name, call, status, said, time, status_name(self.prefix, status))

    def call(self, fname, *args, time=None):
        """One FMI call by its name (fmpy's function), on this instance."""
        self.call_function(fname, getattr(self.fmu, fname), (self.fmu.component, *args), time)

    # -- what differs between FMI 2.0 and 3.0 ------------------------------------------------
    def initialization_calls(self, start_time, stop_time):
        """(call name, function, arguments after the instance) up to initialization mode."""
        raise NotImplementedError

    def step_call(self):
        """(call name, function, arguments after t and h) of doStep: ``f(instance, t, h, *after)``."""
        raise NotImplementedError

    def step_outcome(self, t, h):
        """Why a doStep that returned OK did not complete its step (None: it did)."""
        return None

    def value_args(self, vr, n, buf):
        """The arguments of a get or set after the instance."""
        return (vr, n, buf)

    # -- Model Exchange (the standard's calls by their names in :attr:`model_exchange_calls`) -------
    #: the calls of the continuous-time mode: enter event mode, enter continuous-time mode, set time,
    #: set and get the continuous states, get the derivatives, get the event indicators
    model_exchange_calls = ()

    def model_exchange(self, which, *args, time=None):
        """One Model Exchange call by its role (a key of :attr:`model_exchange_calls`)."""
        self.call(self.model_exchange_calls[which], *args, time=time)

    def update_discrete_states(self, time=None):
        """The event update (fmi2NewDiscreteStates, fmi3UpdateDiscreteStates): ``(another update
        needed, terminate the simulation, the continuous states changed)``."""
        raise NotImplementedError

    @property
    def state_names(self):
        """Model Exchange: the names of the continuous states (the variables the derivatives name)."""
        return [d.variable.derivative.name for d in self.model_description.derivatives]

    @property
    def derivative_names(self):
        """Model Exchange: the names of the state derivatives, in the order of the states."""
        return [d.variable.name for d in self.model_description.derivatives]

    def directional_derivatives(self, unknowns, knowns, time=None):
        """d unknowns / d knowns (variables by name) by the directional derivatives, one call per known."""
        nu, nk = len(unknowns), len(knowns)
        u_vr = (c_uint * nu)(*[self.vr(n) for n in unknowns])
        k_vr = (c_uint * nk)(*[self.vr(n) for n in knowns])
        out, columns = (c_double * nu)(), []
        for j in range(nk):
            seed = (c_double * nk)(*[float(i == j) for i in range(nk)])
            self.call(f"{self.prefix}GetDirectionalDerivative", *self.derivative_args(u_vr, nu, k_vr, nk, seed, out),
                      time=time)
            columns.append(list(out))
        return np.array(columns).T

    def derivative_args(self, u_vr, nu, k_vr, nk, seed, out):
        """The arguments of a directional derivative after the instance."""
        return (u_vr, nu, k_vr, nk, seed, out)

    # -- the FMU state (fmpy's names differ: FMUstate, FMUState) -----------------------------
    #: fmpy's names of the FMU-state calls: get, set, free, serialize, deserialize
    state_calls = ("getFMUstate", "setFMUstate", "freeFMUstate", "serializeFMUstate", "deSerializeFMUstate")

    def get_state(self):
        """A new FMU state of the instance (fmi2GetFMUstate / fmi3GetFMUState)."""
        return getattr(self.fmu, self.state_calls[0])()

    def set_state(self, state):
        """Restore an FMU state; an error raises FMICallException."""
        return getattr(self.fmu, self.state_calls[1])(state)

    def free_state(self, state):
        return getattr(self.fmu, self.state_calls[2])(state)

    def serialize_state(self, state):
        """The bytes of an FMU state."""
        return bytes(getattr(self.fmu, self.state_calls[3])(state))

    def deserialize_state(self, data):
        """An FMU state from bytes of :meth:`serialize_state`."""
        return getattr(self.fmu, self.state_calls[4])(data)

    # -- messages and variables ---------------------------------------------------------------
    def _log(self, status, category, message):
        self.messages.append((STATUS[status] if 0 <= status < len(STATUS) else str(status),
                              category.decode(errors="replace") if category else "",
                              message.decode(errors="replace") if message else ""))

    def last_message(self):
        """The FMU's last logged message, or an empty string."""
        return self.messages[-1][2] if self.messages else ""

    def variable(self, name):
        """ModelVariable by name, with a readable error for an unknown name."""
        try:
            return self.variables[name]
        except KeyError:
            raise KeyError(f"{self.model_description.modelName} has no variable {name!r}; it has: "
                           + ", ".join(self.variables)) from None

    def vr(self, name):
        """Value reference of a variable."""
        return self.variable(name).valueReference

    def fmi_type(self, name):
        """The :class:`~dipole_fmu.sim.fmi_types.FmiType` of a variable."""
        var = self.variable(name)
        kind = self._types.get(var.type)
        if kind is None:
            raise KeyError(f"{self.model_description.modelName}.{name} is a {var.type}: not a type this master "
                           "exchanges or records")
        return kind

    # -- by name -------------------------------------------------------------------------------
    def set(self, **values):
        """Set variables by name, each with the call of its type (Real, Integer, Enumeration,
        Boolean, String; FMI 3.0's Float64, Int32, ...)."""
        self.set_values(values)

    def set_values(self, values, time=None):
        """:meth:`set` of a dictionary; ``time``: the simulation time, for an error's message."""
        for name, value in values.items():
            kind = self.fmi_type(name)
            self.call(kind.set, *self.value_args((c_uint * 1)(self.vr(name)), 1, (kind.ctype * 1)(kind.to_c(value))),
                      time=time)

    def get(self, *names):
        """Values of variables by name, in order (Integer and Enumeration as int, Boolean as bool,
        String as str)."""
        out = []
        for name in names:
            kind = self.fmi_type(name)
            buf = (kind.ctype * 1)()
            self.call(kind.get, *self.value_args((c_uint * 1)(self.vr(name)), 1, buf))
            out.append(kind.from_c(buf[0]))
        return out

    def initialize(self, start_time=0.0, stop_time=None, **values):
        """(setupExperiment,) enterInitializationMode, set ``values``, exitInitializationMode."""
        for fname, _, args in self.initialization_calls(start_time, stop_time):
            self.call(fname, *args, time=start_time)
        self.set_values(values, start_time)
        self.call(f"{self.prefix}ExitInitializationMode", time=start_time)

    def doStep(self, current_time, step_size):
        """fmi2DoStep or fmi3DoStep; any status but OK, or a step not completed, raises FmiCallError."""
        fname, f, after = self.step_call()
        self.call_function(fname, f, (self.fmu.component, current_time, step_size, *after), current_time)
        problem = self.step_outcome(current_time, step_size)
        if problem:
            raise self.error(fname, 0, current_time, problem)

    def reset(self):
        """fmi2Reset or fmi3Reset: the instance as just instantiated, for another run (a sweep's next
        point). False, with nothing called, after a fatal status or once freed; False too when the
        reset itself fails (then the instance is to be freed and made anew)."""
        if self._freed or (self.failed_status is not None and self.failed_status >= FATAL):
            return False
        try:
            status = self.fmu.reset()
        except FMICallException as exc:
            status = exc.status
        if status:
            self.failed_status = max(self.failed_status or 0, status)
            return False
        self.failed_status = None
        self.messages.clear()
        return True

    def free(self):
        """Terminate (if possible) and free the instance.

        The extracted files and the library stay for the next instance of the same FMU
        (:mod:`dipole_fmu.sim.loaded`). After a fatal status no FMI call is allowed but freeing
        (pythonfmu has released the Python object: terminate would crash the process).
        """
        if self._freed:
            return
        self._freed = True
        try:
            if self.failed_status is None or self.failed_status < FATAL:
                try:
                    self.fmu.terminate()
                except FMICallException:
                    pass  # terminate is refused outside step mode and after an error; freeing is still allowed
            # fmpy's freeInstance also closes this instance's handle to the library; the loaded
            # FMU's own handle keeps it mapped (unloading a pythonfmu binary corrupted the heap).
            self.fmu.freeInstance()
        finally:
            _INSTANCES.pop(self._env_id, None)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.free()


class Fmi2Instance(FmuInstance):
    """An FMI 2.0 co-simulation instance (fmpy's ``FMU2Slave``)."""

    fmi_version = 2
    prefix = "fmi2"

    def _instantiate(self, loaded, logging_on):
        self._env_id = _next_id[0]
        _next_id[0] += 1
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = _DISPATCH
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._callbacks.componentEnvironment = self._env_id
        from fmpy.logging import addLoggerProxy
        addLoggerProxy(byref(self._callbacks))
        md = self.model_description
        kind = FMU2Model if self.interface == MODEL_EXCHANGE else FMU2Slave
        fmu = kind(guid=md.guid, unzipDirectory=self.unzip_dir, modelIdentifier=self.model_identifier,
                   instanceName=self.instance_name, libraryPath=self.library_path)
        _INSTANCES[self._env_id] = self
        try:
            fmu.instantiate(callbacks=self._callbacks, loggingOn=logging_on)
        except Exception:  # fmpy: "Failed to instantiate FMU" (fmi2Instantiate returned NULL)
            _INSTANCES.pop(self._env_id, None)
            raise self._refused("fmi2Instantiate") from None
        return fmu

    def initialization_calls(self, start_time, stop_time):
        """fmi2SetupExperiment and fmi2EnterInitializationMode."""
        times = (False, 0.0, start_time, stop_time is not None, stop_time or 0.0)
        return [("fmi2SetupExperiment", self.fmu.fmi2SetupExperiment, times),
                ("fmi2EnterInitializationMode", self.fmu.fmi2EnterInitializationMode, ())]

    def step_call(self):
        return "fmi2DoStep", self.fmu.fmi2DoStep, (1,)

    model_exchange_calls = {"event mode": "fmi2EnterEventMode", "continuous-time mode": "fmi2EnterContinuousTimeMode",
                            "time": "fmi2SetTime", "set states": "fmi2SetContinuousStates",
                            "states": "fmi2GetContinuousStates", "derivatives": "fmi2GetDerivatives",
                            "event indicators": "fmi2GetEventIndicators"}

    def update_discrete_states(self, time=None):
        info = fmi2EventInfo()
        self.call("fmi2NewDiscreteStates", byref(info), time=time)
        return bool(info.newDiscreteStatesNeeded), bool(info.terminateSimulation), bool(info.valuesOfContinuousStatesChanged)


class Fmi3Instance(FmuInstance):
    """An FMI 3.0 co-simulation instance (fmpy's ``FMU3Slave``)."""

    fmi_version = 3
    prefix = "fmi3"
    step_has_outcome = True
    state_calls = ("getFMUState", "setFMUState", "freeFMUState", "serializeFMUState", "deserializeFMUState")

    def _instantiate(self, loaded, logging_on):
        # FMU3Slave passes no instance environment; each instance has its own logger callback
        md = self.model_description
        kind = FMU3Model if self.interface == MODEL_EXCHANGE else FMU3Slave
        fmu = kind(guid=md.instantiationToken, unzipDirectory=self.unzip_dir, modelIdentifier=self.model_identifier,
                   instanceName=self.instance_name, libraryPath=self.library_path)
        try:
            fmu.instantiate(loggingOn=logging_on,
                            logMessage=lambda env, status, category, message: self._log(status, category, message))
        except Exception:  # fmpy: "Failed to instantiate FMU" (NULL instance)
            raise self._refused("fmi3InstantiateModelExchange" if self.interface == MODEL_EXCHANGE
                                else "fmi3InstantiateCoSimulation") from None
        #: doStep's out-arguments (eventHandlingNeeded, terminateSimulation, earlyReturn,
        #: lastSuccessfulTime), which the compiled loop writes too
        self.step_flags = (c_bool(), c_bool(), c_bool(), c_double())
        return fmu

    def initialization_calls(self, start_time, stop_time):
        """fmi3EnterInitializationMode with the start and stop time."""
        times = (False, 0.0, start_time, stop_time is not None, stop_time or 0.0)
        return [("fmi3EnterInitializationMode", self.fmu.fmi3EnterInitializationMode, times)]

    def step_call(self):
        """FMI 3.0's out-arguments are :meth:`step_outcome`'s."""
        return "fmi3DoStep", self.fmu.fmi3DoStep, (True, *(byref(flag) for flag in self.step_flags))

    def step_outcome(self, t, h):
        """Why a doStep that returned fmi3OK did not complete its step (None: it did): the FMU asked
        to end the simulation, returned early, or asked for event handling."""
        event, terminate, early, last = (flag.value for flag in self.step_flags)
        if terminate:
            return "the FMU asked to terminate the simulation (terminateSimulation)"
        if early:
            return f"it returned early, at t={last!r} (earlyReturn)"
        if event:
            return "it asked for event handling (eventHandlingNeeded), which this master has no event mode for"
        return None

    def value_args(self, vr, n, buf):
        """FMI 3.0's gets and sets take the count of values once more."""
        return (vr, n, buf, n)

    def derivative_args(self, u_vr, nu, k_vr, nk, seed, out):
        return (u_vr, nu, k_vr, nk, seed, nk, out, nu)

    model_exchange_calls = {"event mode": "fmi3EnterEventMode", "continuous-time mode": "fmi3EnterContinuousTimeMode",
                            "time": "fmi3SetTime", "set states": "fmi3SetContinuousStates",
                            "states": "fmi3GetContinuousStates", "derivatives": "fmi3GetContinuousStateDerivatives",
                            "event indicators": "fmi3GetEventIndicators"}

    def update_discrete_states(self, time=None):
        flags = [c_bool() for _ in range(5)]
        next_time = c_double()
        self.call("fmi3UpdateDiscreteStates", *(byref(f) for f in flags), byref(next_time), time=time)
        need, terminate, _, values_changed, _ = (f.value for f in flags)
        return need, terminate, values_changed
