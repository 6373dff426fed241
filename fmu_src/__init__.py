"""FMU sources: the pythonfmu script template (one script per FMU is written from it at build) and the status shim in C (installed as ``dipole_fmu.fmu_src``)."""
