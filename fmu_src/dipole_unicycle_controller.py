"""DipoleUnicycleController FMU: dipole-field unicycle controller, law (12)/(13). Built by ``dipole-fmu build``."""
from dipole_fmu.fmi.models import UnicycleControllerModel
from dipole_fmu.fmi.slave import ModelSlave, keep_script_namespace

keep_script_namespace(globals())  # works around a reference-count bug of pythonfmu 0.7.0


class DipoleUnicycleController(ModelSlave):
    model_class = UnicycleControllerModel
