"""FaultyUnicyclePlant FMU: the unicycle plant with an injected doStep failure (for tests). Built by ``dipole-fmu build``."""
from dipole_fmu.fmi.models import FaultyUnicyclePlantModel
from dipole_fmu.fmi.slave import ModelSlave, keep_script_namespace

keep_script_namespace(globals())  # works around a reference-count bug of pythonfmu 0.7.0


class FaultyUnicyclePlant(ModelSlave):
    model_class = FaultyUnicyclePlantModel
