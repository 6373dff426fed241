"""FaultyUnicyclePlant FMU: the unicycle plant with an injected doStep failure (for tests).

A thin pythonfmu slave; the behaviour is :class:`dipole_fmu.fmi.models.FaultyUnicyclePlantModel`.
Build with ``dipole-fmu build`` (which bundles the library and completes the modelDescription).
"""
from pythonfmu import Fmi2Slave

from dipole_fmu.fmi.models import FaultyUnicyclePlantModel
from dipole_fmu.fmi.slave import keep_script_namespace, slave_methods

keep_script_namespace(globals())  # works around a reference-count bug of pythonfmu 0.7.0


class FaultyUnicyclePlant(Fmi2Slave):
    (__init__, exit_initialization_mode, do_step,
     _get_fmu_state, _set_fmu_state) = slave_methods(FaultyUnicyclePlantModel)
