"""dipole-fmu: dipole-like vector field controllers for nonholonomic systems as FMI 2.0 FMUs.

Panagou, Tanner, Kyriakopoulos, "Dipole-like fields for stabilization of systems with Pfaffian
constraints".  The math is in :mod:`dipole_fmu.fields`, :mod:`dipole_fmu.laws` and
:mod:`dipole_fmu.plants`; :mod:`dipole_fmu.fmi` packages it as FMUs.
"""
__version__ = "0.1.0"
