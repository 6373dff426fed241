"""One co-simulation FMU instance through fmpy's ``FMU2Slave`` or ``FMU3Slave``, addressed by
variable name.

A thin layer: the FMI calls keep the standard's names (``fmi2SetReal``, ``fmi3DoStep``, ...) and
go straight to fmpy; this class adds a logger that keeps the FMU's messages (so that an error
can be reported with what the FMU said), name -> value reference lookup, and the few calls whose
form differs between FMI 2.0 and 3.0 (:meth:`FmuInstance.initialization_calls`,
:meth:`FmuInstance.step_call`, :meth:`FmuInstance.value_args`). The types of both versions are in
:mod:`.fmi_types`.
"""
from __future__ import annotations

from ctypes import byref, c_bool, c_double, c_uint
from pathlib import Path

from fmpy.fmi1 import FMICallException
from fmpy.fmi1 import calloc, free
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                       fmi2CallbackLoggerTYPE)
from fmpy.fmi3 import FMU3Slave

from .fmi_types import TYPES, fmi_version
from .loaded import FmuLoadError, load_fmu

STATUS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")


# fmpy's logger proxy (which formats the FMU's printf-style messages) keeps ONE Python logger
# for the whole process: the last one installed.  So there is one process-wide dispatcher, and
# each instance's callbacks carry its own componentEnvironment, by which messages are routed.
_INSTANCES = {}
_next_id = [1]


def _dispatch(env, instance_name, status, category, message):
    inst = _INSTANCES.get(env or 0)
    if inst is not None:
        inst._log(status, category, message)


_DISPATCH = fmi2CallbackLoggerTYPE(_dispatch)


class FmuInstance:
    """An instantiated FMU (FMI 2.0 or 3.0, co-simulation).

    Parameters
    ----------
    fmu_path : path-like
        The .fmu file.
    instance_name : str
        Instance name passed to fmi2Instantiate or fmi3InstantiateCoSimulation.
    logging_on : bool
        Passed to the instantiation (pythonfmu forwards error details only through the logger).

    Attributes
    ----------
    model_description : fmpy.model_description.ModelDescription
    fmi_version : int
        2 or 3.
    variables : dict
        ModelVariable by name.
    messages : list of (str, str, str)
        (status, category, message) of every message the FMU logged.
    fmu : fmpy.fmi2.FMU2Slave or fmpy.fmi3.FMU3Slave
        The raw fmpy object, for calls this class does not wrap.
    """

    def __init__(self, fmu_path, instance_name, logging_on=True):
        self.path = Path(fmu_path)
        self.instance_name = instance_name
        loaded = load_fmu(self.path)  # extracted and loaded once per process (by content)
        self.model_description = loaded.model_description
        self.fmi_version = fmi_version(self.model_description)
        self.prefix = f"fmi{self.fmi_version}"
        self._types = TYPES[self.fmi_version]
        self.unzip_dir = loaded.unzip_dir
        self.variables = {v.name: v for v in self.model_description.modelVariables}
        self.messages = []
        self._freed = True  # until instantiated
        self.failed_status = None
        if self.fmi_version == 3:
            self._instantiate3(loaded, instance_name, logging_on)
            return
        self._env_id = _next_id[0]
        _next_id[0] += 1
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = _DISPATCH
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._callbacks.componentEnvironment = self._env_id
        from fmpy.logging import addLoggerProxy
        addLoggerProxy(byref(self._callbacks))
        self.fmu = FMU2Slave(guid=self.model_description.guid, unzipDirectory=self.unzip_dir,
                             modelIdentifier=self.model_description.coSimulation.modelIdentifier,
                             instanceName=instance_name, libraryPath=loaded.library_path)
        _INSTANCES[self._env_id] = self
        try:
            self.fmu.instantiate(callbacks=self._callbacks, loggingOn=logging_on)
        except Exception:  # fmpy: "Failed to instantiate FMU" (fmi2Instantiate returned NULL)
            _INSTANCES.pop(self._env_id, None)
            said = f": {' '.join(self.last_message().split())}" if self.messages else ""
            raise FmuLoadError(f"{self.path}: fmi2Instantiate of {instance_name!r} failed{said}") from None
        self._freed = False

    def _instantiate3(self, loaded, instance_name, logging_on):
        # FMU3Slave passes no instance environment; each instance has its own logger callback
        self._env_id = None
        self.fmu = FMU3Slave(guid=self.model_description.instantiationToken, unzipDirectory=self.unzip_dir,
                             modelIdentifier=self.model_description.coSimulation.modelIdentifier,
                             instanceName=instance_name, libraryPath=loaded.library_path)
        try:
            self.fmu.instantiate(loggingOn=logging_on,
                                 logMessage=lambda env, status, category, message: self._log(status, category, message))
        except Exception:  # fmpy: "Failed to instantiate FMU" (NULL instance)
            said = f": {' '.join(self.last_message().split())}" if self.messages else ""
            raise FmuLoadError(f"{self.path}: fmi3InstantiateCoSimulation of {instance_name!r} failed{said}") from None
        #: doStep's out-arguments (eventHandlingNeeded, terminateSimulation, earlyReturn,
        #: lastSuccessfulTime), which the compiled loop writes too
        self.step_flags = (c_bool(), c_bool(), c_bool(), c_double())
        self._freed = False

    # -- the calls whose form differs between FMI 2.0 and 3.0 ----------------------------
    def initialization_calls(self, start_time, stop_time):
        """(call name, function, arguments after the instance) up to initialization mode:
        fmi2SetupExperiment and fmi2EnterInitializationMode, or fmi3EnterInitializationMode."""
        fmu, times = self.fmu, (False, 0.0, start_time, stop_time is not None, stop_time or 0.0)
        if self.fmi_version == 3:
            return [("fmi3EnterInitializationMode", fmu.fmi3EnterInitializationMode, times)]
        return [("fmi2SetupExperiment", fmu.fmi2SetupExperiment, times),
                ("fmi2EnterInitializationMode", fmu.fmi2EnterInitializationMode, ())]

    def step_call(self):
        """(call name, function, arguments after t and h) of doStep: ``f(instance, t, h, *after)``;
        FMI 3.0's out-arguments are :meth:`step_outcome`'s."""
        if self.fmi_version == 3:
            return "fmi3DoStep", self.fmu.fmi3DoStep, (True, *(byref(flag) for flag in self.step_flags))
        return "fmi2DoStep", self.fmu.fmi2DoStep, (1,)

    def step_outcome(self, t, h):
        """Why an FMI 3.0 doStep that returned fmi3OK did not complete its step (None: it did):
        the FMU asked to end the simulation, returned early, or asked for event handling."""
        if self.fmi_version != 3:
            return None
        event, terminate, early, last = (flag.value for flag in self.step_flags)
        if terminate:
            return "the FMU asked to terminate the simulation (terminateSimulation)"
        if early:
            return f"it returned early, at t={last!r} (earlyReturn)"
        if event:
            return "it asked for event handling (eventHandlingNeeded), which this master has no event mode for"
        return None

    # -- the FMU state, by either version's calls (fmpy's names differ: FMUstate, FMUState) ----
    def get_state(self):
        """A new FMU state of the instance (fmi2GetFMUstate / fmi3GetFMUState)."""
        return self.fmu.getFMUState() if self.fmi_version == 3 else self.fmu.getFMUstate()

    def set_state(self, state):
        """Restore an FMU state; an error raises FMICallException."""
        return self.fmu.setFMUState(state) if self.fmi_version == 3 else self.fmu.setFMUstate(state)

    def free_state(self, state):
        return self.fmu.freeFMUState(state) if self.fmi_version == 3 else self.fmu.freeFMUstate(state)

    def serialize_state(self, state):
        """The bytes of an FMU state."""
        return bytes(self.fmu.serializeFMUState(state) if self.fmi_version == 3 else self.fmu.serializeFMUstate(state))

    def deserialize_state(self, data):
        """An FMU state from bytes of :meth:`serialize_state`."""
        return self.fmu.deserializeFMUState(data) if self.fmi_version == 3 else self.fmu.deSerializeFMUstate(data)

    def value_args(self, vr, n, buf):
        """The arguments of a get or set after the instance: FMI 3.0 adds the count of values."""
        return (vr, n, buf, n) if self.fmi_version == 3 else (vr, n, buf)

    def failed(self, exc):
        """Record a failed FMI call (fmpy's FMICallException); returns ``exc`` for re-raising.

        After fmi2Fatal no FMI call is allowed (pythonfmu has released the Python object and
        fmi2Terminate or fmi2FreeInstance would crash the process), so :meth:`free` then
        makes none.
        """
        if isinstance(exc, FMICallException):
            self.failed_status = max(self.failed_status or 0, exc.status)
        return exc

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

    def call(self, fname, *args):
        """One raw FMI call (fmpy's function of that name); any status but OK raises
        FMICallException (fmpy itself raises only above Warning)."""
        try:
            status = getattr(self.fmu, fname)(self.fmu.component, *args)
        except FMICallException as exc:
            raise self.failed(exc)
        if status:  # fmi2Warning: treated as a failure too
            raise self.failed(FMICallException(fname, status))

    def set(self, **values):
        """Set variables by name, each with the call of its type (Real, Integer, Enumeration,
        Boolean, String; FMI 3.0's Float64, Int32, ...)."""
        for name, value in values.items():
            kind = self.fmi_type(name)
            self.call(kind.set, *self.value_args((c_uint * 1)(self.vr(name)), 1, (kind.ctype * 1)(kind.to_c(value))))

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
            self.call(fname, *args)
        self.set(**values)
        self.call(f"{self.prefix}ExitInitializationMode")

    def doStep(self, current_time, step_size):
        """fmi2DoStep or fmi3DoStep; any status but OK raises FMICallException."""
        fname, _, after = self.step_call()
        self.call(fname, current_time, step_size, *after)
        problem = self.step_outcome(current_time, step_size)
        if problem:
            raise RuntimeError(f"{self.instance_name}: {fname} at t={current_time!r}: {problem}")

    def free(self):
        """Terminate (if possible) and free the instance.

        The extracted files and the library stay for the next instance of the same FMU
        (:mod:`dipole_fmu.sim.loaded`).
        """
        if self._freed:
            return
        self._freed = True
        try:
            if self.failed_status is None or self.failed_status < 4:  # after fmiFatal only freeing is allowed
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
