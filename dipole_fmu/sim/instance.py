"""One co-simulation FMU instance through fmpy's ``FMU2Slave``, addressed by variable name.

A thin layer: the FMI calls keep the standard's names (``setReal``, ``doStep``, ...) and go
straight to fmpy; this class adds a logger that keeps the FMU's messages (so that an error
can be reported with what the FMU said) and name -> value reference lookup.
"""
from __future__ import annotations

from ctypes import byref
from pathlib import Path

from fmpy.fmi1 import FMICallException
from fmpy.fmi1 import calloc, free
from fmpy.fmi2 import (FMU2Slave, fmi2Boolean, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2False, fmi2Integer, fmi2Real, fmi2String,
                       fmi2True, fmi2ValueReference)

from .loaded import FmuLoadError, load_fmu

STATUS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")


class FmiType:
    """How values of one FMI 2.0 variable type are read and written: the get and set function
    names and the C element type of their value arrays.  Value references are per type in FMI 2.0
    (a Boolean and a Real may share a number), so each type takes its own calls."""

    __slots__ = ("name", "get", "set", "ctype")

    def __init__(self, name, call, ctype):
        self.name, self.get, self.set, self.ctype = name, f"fmi2Get{call}", f"fmi2Set{call}", ctype

    def to_c(self, value):
        """A Python value as the call's C value (a String as UTF-8 bytes)."""
        if self.name == "String":
            return str(value).encode("utf-8")
        if self.name == "Boolean":
            return fmi2True if value else fmi2False
        return self.ctype(value).value if self.name != "Real" else float(value)

    def from_c(self, value):
        """A C value read from the FMU as Python (Boolean as bool, String as str)."""
        if self.name == "String":
            return value.decode("utf-8", errors="replace") if value is not None else ""
        if self.name == "Boolean":
            return bool(value)
        return value


#: FMI 2.0 variable types by the name fmpy gives them (an Enumeration is read as an Integer).
FMI_TYPES = {t.name: t for t in (FmiType("Real", "Real", fmi2Real), FmiType("Integer", "Integer", fmi2Integer),
                                 FmiType("Enumeration", "Integer", fmi2Integer),
                                 FmiType("Boolean", "Boolean", fmi2Boolean), FmiType("String", "String", fmi2String))}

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
    """An instantiated FMU.

    Parameters
    ----------
    fmu_path : path-like
        The .fmu file.
    instance_name : str
        Instance name passed to fmi2Instantiate.
    logging_on : bool
        Passed to fmi2Instantiate (pythonfmu forwards error details only through the logger).

    Attributes
    ----------
    model_description : fmpy.model_description.ModelDescription
    variables : dict
        ModelVariable by name.
    messages : list of (str, str, str)
        (status, category, message) of every message the FMU logged.
    fmu : fmpy.fmi2.FMU2Slave
        The raw fmpy object, for calls this class does not wrap.
    """

    def __init__(self, fmu_path, instance_name, logging_on=True):
        self.path = Path(fmu_path)
        self.instance_name = instance_name
        loaded = load_fmu(self.path)  # extracted and loaded once per process (by content)
        self.model_description = loaded.model_description
        self.unzip_dir = loaded.unzip_dir
        self.variables = {v.name: v for v in self.model_description.modelVariables}
        self.messages = []
        self._freed = True  # until instantiated
        self.failed_status = None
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
        """The :class:`FmiType` of a variable."""
        return FMI_TYPES[self.variable(name).type]

    def call(self, fname, *args):
        """One raw FMI call (fmpy's function of that name); any status but fmi2OK raises
        FMICallException (fmpy itself raises only above fmi2Warning)."""
        try:
            status = getattr(self.fmu, fname)(self.fmu.component, *args)
        except FMICallException as exc:
            raise self.failed(exc)
        if status:  # fmi2Warning: treated as a failure too
            raise self.failed(FMICallException(fname, status))

    def set(self, **values):
        """Set variables by name, each with the call of its type (Real, Integer, Enumeration,
        Boolean, String)."""
        for name, value in values.items():
            kind = self.fmi_type(name)
            self.call(kind.set, (fmi2ValueReference * 1)(self.vr(name)), 1, (kind.ctype * 1)(kind.to_c(value)))

    def get(self, *names):
        """Values of variables by name, in order (Integer and Enumeration as int, Boolean as bool,
        String as str)."""
        out = []
        for name in names:
            kind = self.fmi_type(name)
            buf = (kind.ctype * 1)()
            self.call(kind.get, (fmi2ValueReference * 1)(self.vr(name)), 1, buf)
            out.append(kind.from_c(buf[0]))
        return out

    def initialize(self, start_time=0.0, stop_time=None, **values):
        """setupExperiment, enterInitializationMode, set ``values``, exitInitializationMode."""
        try:
            self.fmu.setupExperiment(startTime=start_time, stopTime=stop_time)
            self.fmu.enterInitializationMode()
            self.set(**values)
            self.fmu.exitInitializationMode()
        except FMICallException as exc:
            raise self.failed(exc)

    def doStep(self, current_time, step_size):
        """fmi2DoStep."""
        try:
            return self.fmu.doStep(currentCommunicationPoint=current_time, communicationStepSize=step_size)
        except FMICallException as exc:
            raise self.failed(exc)

    def free(self):
        """fmi2Terminate (if possible) and fmi2FreeInstance.

        The extracted files and the library stay for the next instance of the same FMU
        (:mod:`dipole_fmu.sim.loaded`).
        """
        if self._freed:
            return
        self._freed = True
        try:
            if self.failed_status is not None and self.failed_status >= 4:
                # FMI 2.0: no call is allowed after fmi2Fatal (pythonfmu has already released
                # the Python object; terminate or free would touch it again and crash).
                return
            try:
                self.fmu.terminate()
            except FMICallException:
                pass  # terminate is refused after an error; freeing is still allowed
            # fmpy's freeInstance also closes this instance's handle to the library; the loaded
            # FMU's own handle keeps it mapped (unloading a pythonfmu binary corrupted the heap).
            self.fmu.freeInstance()
        finally:
            _INSTANCES.pop(self._env_id, None)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.free()
