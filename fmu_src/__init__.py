"""FMU sources: one pythonfmu script per FMU, naming its model (a ``ModelSlave``) (installed as ``dipole_fmu.fmu_src``)."""
