"""The pythonfmu facade shared by the FMU scripts in ``fmu_src/``: one base slave,
:class:`ModelSlave`, that forwards every FMI call to a :class:`~dipole_fmu.fmu.models.FmuModel`.

Bundled into the FMUs: relative imports, the standard library and pythonfmu only.
"""
from __future__ import annotations

from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Causality, Fmi2Status, Fmi2Variability
from pythonfmu.variables import Boolean, Integer, Real, String

from .interface import INTEGER

_SCRIPT_NAMESPACES = []


def keep_script_namespace(namespace):
    """Hold one more reference to an FMU script's module namespace; call it from the script.

    pythonfmu 0.7.0's binary re-executes the script in the module's ``__dict__`` on every
    fmi2Instantiate and then releases a reference to that dict that it never took
    (``Py_DECREF`` of the borrowed ``PyModule_GetDict``).  A script whose functions live
    elsewhere holds few references to its own dict, so the second instance of the same FMU
    in a process crashed on a freed dict.  Each execution of the script calls this once,
    which balances the extra release (one list entry per instantiation).
    """
    _SCRIPT_NAMESPACES.append(namespace)


_CAUSALITY = {c.name: c for c in Fmi2Causality}
_VARIABILITY = {v.name: v for v in Fmi2Variability}


def register_interface(slave, model):
    """Register every variable of ``model.interface`` with the pythonfmu slave.

    Getters and setters go straight to the model, so the values the host reads are always
    the model's current ones (no copies to go stale).
    """
    for var in model.interface:
        cls = Integer if var.type == INTEGER else Real
        slave.register_variable(cls(
            var.name,
            start=var.start,
            causality=_CAUSALITY[var.causality],
            variability=_VARIABILITY[var.variability],
            description=var.description,
            getter=lambda name=var.name: model.get(name),
            setter=lambda value, name=var.name: model.set(name, value),
        ))


class ModelSlave(Fmi2Slave):
    """The pythonfmu slave of every FMU here: forwards each FMI call to :attr:`model_class`.

    An FMU script only names the model: ``class DipoleUnicycleController(ModelSlave):
    model_class = UnicycleControllerModel`` (pythonfmu 0.7.0 finds the slave class by
    inheritance, taking the most derived one).
    """

    #: the :class:`~dipole_fmu.fmu.models.FmuModel` subclass behind the FMU
    model_class = None

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.description = self.model_class.description
        self.model = self.model_class(log=lambda message, status=0: self.log(message, Fmi2Status(status)))
        register_interface(self, self.model)
        #: the names of the Real and Integer variables by value reference (the calls' fast path)
        self._names = {kind: {vr: v.name for vr, v in self.vars.items() if type(v) is kind} for kind in (Real, Integer)}

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self.model.setup_experiment()

    def enter_initialization_mode(self):
        self.model.enter_initialization_mode()

    def exit_initialization_mode(self):
        self.model.exit_initialization_mode()

    def do_step(self, current_time, step_size):
        return self.model.do_step(current_time, step_size)

    def terminate(self):
        self.model.terminate()

    def _get_fmu_state(self):
        return self.model.get_state()

    def _set_fmu_state(self, state):
        self.model.set_state(state)

    @staticmethod
    def _fmu_state_from_bytes(state):
        # pythonfmu calls this on the class (no instance to log with): bytes that are no JSON
        # state become a state that set_state refuses with fmi2Error (instead of fmi2Fatal here)
        try:
            return Fmi2Slave._fmu_state_from_bytes(state)
        except (UnicodeDecodeError, ValueError, RecursionError) as exc:
            return {"model": f"<bytes that are no serialized state: {type(exc).__name__}>"}

    # pythonfmu raises (fmi2Fatal) on a value reference it does not know or of another type;
    # these refuse the call with fmi2Error instead, and the instance stays usable. The check
    # runs only when pythonfmu's call failed: nothing is added to a good call.
    def _refused(self, vrs, kind, call):
        bad = next((vr for vr in vrs if not isinstance(self.vars.get(vr), kind)), None)
        if bad is None:
            raise  # not a value reference problem: pythonfmu's own error stands
        what = type(self.vars[bad]).__name__ if bad in self.vars else "no variable"
        self.model.refuse(f"{self.model.model_name}: {call}: value reference {bad} is {what}, not {kind.__name__}")

    def _get(self, getter, vrs, kind, call, default):
        try:
            return getter(vrs)
        except (KeyError, TypeError):
            self._refused(vrs, kind, call)
            return [default] * len(vrs)

    def _set(self, setter, vrs, values, kind, call):
        try:
            setter(vrs, values)
        except (KeyError, TypeError):
            self._refused(vrs, kind, call)

    # Real and Integer go to the model by name (pythonfmu's own get/set look up and type-check a
    # variable object per value); an unknown reference or one of another type is refused as above
    def _get_model(self, vrs, kind, convert):
        names, get = self._names[kind], self.model.get
        return [convert(get(names[vr])) for vr in vrs]

    def _set_model(self, vrs, values, kind):
        names, set_ = self._names[kind], self.model.set
        for vr, value in zip(vrs, values):  # up to a bad reference, as pythonfmu's own set
            set_(names[vr], value)

    def get_real(self, vrs):
        return self._get(lambda v: self._get_model(v, Real, float), vrs, Real, "fmi2GetReal", 0.0)

    def get_integer(self, vrs):
        return self._get(lambda v: self._get_model(v, Integer, int), vrs, Integer, "fmi2GetInteger", 0)

    def get_boolean(self, vrs):
        return self._get(super().get_boolean, vrs, Boolean, "fmi2GetBoolean", False)

    def get_string(self, vrs):
        return self._get(super().get_string, vrs, String, "fmi2GetString", "")

    def set_real(self, vrs, values):
        self._set(lambda v, x: self._set_model(v, x, Real), vrs, values, Real, "fmi2SetReal")

    def set_integer(self, vrs, values):
        self._set(lambda v, x: self._set_model(v, x, Integer), vrs, values, Integer, "fmi2SetInteger")

    def set_boolean(self, vrs, values):
        self._set(super().set_boolean, vrs, values, Boolean, "fmi2SetBoolean")

    def set_string(self, vrs, values):
        self._set(super().set_string, vrs, values, String, "fmi2SetString")
