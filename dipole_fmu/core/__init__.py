"""Plain formulas and laws, standard library only: the fields, the unicycle and Brockett laws with
their branch logic and parameter checks, the plant steps. What the pythonfmu FMUs bundle and
what the native FMUs' C is generated from (:mod:`dipole_fmu.packaging.codegen`)."""
