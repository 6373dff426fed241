"""The model behind each FMU, by model name (:data:`MODELS`); one module per kind of model:
:mod:`.model` (the FMI-facing base), :mod:`.controllers`, :mod:`.plants`.

Bundled into the pythonfmu FMUs (their scripts name a class of this module).
"""
from __future__ import annotations

from .controllers import BrockettControllerModel, PolarUnicycleControllerModel, UnicycleControllerModel
from .plants import BrockettPlantModel, FaultyUnicyclePlantModel, UnicyclePlantModel

#: Model classes by FMU model name.
MODELS = {m.model_name: m for m in
          (UnicycleControllerModel, UnicyclePlantModel, BrockettControllerModel, BrockettPlantModel,
           FaultyUnicyclePlantModel, PolarUnicycleControllerModel)}
