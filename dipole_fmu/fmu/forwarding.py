"""What the pythonfmu slaves of both FMI versions share (:mod:`.slave` for FMI 2.0 with pythonfmu,
:mod:`.slave3` for FMI 3.0 with pythonfmu3): values go straight to the model by name, and a value
reference that is unknown or of another type is refused with an error the instance survives.

pythonfmu and pythonfmu3 raise (fmi2Fatal, fmi3Fatal) on a value reference they do not know or of
another type, and look up and type-check a variable object per value; here the model answers, and
the check runs only when a call failed. Bundled into the FMUs: standard library only.
"""
from __future__ import annotations

#: the kinds of values, and what a refused get returns for each
KINDS = ("real", "integer", "boolean", "string")
_CONVERT = {"real": (float, 0.0), "integer": (int, 0), "boolean": (bool, False), "string": (str, "")}


def getter(kind):
    """A slave's get method of one kind (pythonfmu's ``get_real``, pythonfmu3's ``get_float64``, ...)."""
    convert, default = _CONVERT[kind]
    return lambda self, vrs: self.get_values(vrs, kind, convert, default)


def setter(kind):
    """A slave's set method of one kind."""
    return lambda self, vrs, values: self.set_values(vrs, values, kind)


class ForwardingSlave:
    """Mixed into a pythonfmu slave whose :attr:`model` is an :class:`~dipole_fmu.fmu.model.FmuModel`.

    A subclass names its variable classes by kind (:attr:`types`: ``real``, ``integer``,
    ``boolean``, ``string``), the calls of each kind for messages (:attr:`calls`: get, set) and
    calls :meth:`index_variables` once its variables are registered."""

    types = {}
    calls = {}

    def exit_initialization_mode(self):
        self.model.exit_initialization_mode()

    def terminate(self):
        self.model.terminate()

    def index_variables(self):
        """Remember which value references are the model's variables, by kind (the calls' fast path)."""
        self._names = {kind: {vr: v.name for vr, v in self.vars.items() if type(v) is cls and v.name in
                              self.model.variables} for kind, cls in self.types.items()}

    def _own(self, vr, kind):
        """The value of a variable of the slave itself (FMI 3.0's time), or KeyError/TypeError."""
        var = self.vars[vr]
        if type(var) is not self.types[kind]:
            raise TypeError(vr)
        return var.getter()

    def get_values(self, vrs, kind, convert, default):
        names, get = self._names[kind], self.model.get
        try:
            return [convert(get(names[vr]) if vr in names else self._own(vr, kind)) for vr in vrs]
        except (KeyError, TypeError):
            self._refused(vrs, kind, 0)
            return [default] * len(vrs)

    def set_values(self, vrs, values, kind):
        names, set_ = self._names[kind], self.model.set
        for vr, value in zip(vrs, values):  # up to a bad reference, as pythonfmu's own set
            if vr not in names:
                self._refused(vrs, kind, 1)
                return
            set_(names[vr], value)

    def _refused(self, vrs, kind, setting):
        names, cls = self._names[kind], self.types[kind]
        if setting:
            bad = next(vr for vr in vrs if vr not in names)
        else:
            bad = next(vr for vr in vrs if vr not in names and type(self.vars.get(vr)) is not cls)
        what = type(self.vars[bad]).__name__ if bad in self.vars else "no variable"
        if bad in self.vars and self.vars[bad].name not in self.model.variables:
            what = f"{self.vars[bad].name}, the independent variable (it cannot be set)"
        self.model.refuse(f"{self.model.model_name}: {self.calls[kind][setting]}: value reference {bad} is {what}, "
                          f"not {cls.__name__}")

    @staticmethod
    def state_from_bytes(from_bytes, state):
        """pythonfmu's state from bytes, or for bytes that are no JSON state a state that the
        model's set_state refuses with an error (instead of a fatal exception here)."""
        try:
            return from_bytes(state)
        except (UnicodeDecodeError, ValueError, RecursionError) as exc:
            return {"model": f"<bytes that are no serialized state: {type(exc).__name__}>"}
