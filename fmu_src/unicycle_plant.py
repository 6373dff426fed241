"""UnicyclePlant FMU: unicycle kinematics (9), exact under a held input. Built by ``dipole-fmu build``."""
from dipole_fmu.fmi.models import UnicyclePlantModel
from dipole_fmu.fmi.slave import ModelSlave, keep_script_namespace

keep_script_namespace(globals())  # works around a reference-count bug of pythonfmu 0.7.0


class UnicyclePlant(ModelSlave):
    model_class = UnicyclePlantModel
