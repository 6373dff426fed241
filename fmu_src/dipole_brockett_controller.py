"""DipoleBrockettController FMU: dipole-field controller for Brockett's integrator, law (17). Built by ``dipole-fmu build``."""
from dipole_fmu.fmi.models import BrockettControllerModel
from dipole_fmu.fmi.slave import ModelSlave, keep_script_namespace

keep_script_namespace(globals())  # works around a reference-count bug of pythonfmu 0.7.0


class DipoleBrockettController(ModelSlave):
    model_class = BrockettControllerModel
