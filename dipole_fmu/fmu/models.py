"""The models there are, by model name (:data:`MODELS`): every model class declared in
:mod:`.controllers` and :mod:`.plants` (a subclass of :class:`~dipole_fmu.fmu.model.FmuModel` with a
``model_name`` of its own), in the order they are declared. Adding a model is declaring its class
in one of those modules: nothing is listed here.

Bundled into the pythonfmu FMUs (their scripts take their model class from :data:`MODELS`).
"""
from __future__ import annotations

from . import controllers, plants
from .model import FmuModel


def declared_models(*modules):
    """The model classes declared in ``modules``, in declaration order."""
    found = []
    for module in modules:
        for value in vars(module).values():
            if (isinstance(value, type) and issubclass(value, FmuModel) and value.__module__ == module.__name__
                    and value.__dict__.get("model_name")):
                found.append(value)
    return found


#: Model classes by FMU model name.
MODELS = {m.model_name: m for m in declared_models(controllers, plants)}
