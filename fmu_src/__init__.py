"""FMU sources: one pythonfmu ``Fmi2Slave`` script per FMU (installed as ``dipole_fmu.fmu_src``)."""
