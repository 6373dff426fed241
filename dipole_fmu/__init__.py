"""dipole-fmu: dipole-like vector field controllers for nonholonomic systems as FMI 2.0 and 3.0 FMUs.

Panagou, Tanner, Kyriakopoulos, "Dipole-like fields for stabilization of systems with Pfaffian
constraints".  The math is in :mod:`dipole_fmu.core` (formulas, laws, plant steps; standard
library only); :mod:`dipole_fmu.fmu` puts it behind FMI, :mod:`dipole_fmu.packaging` makes the FMUs
(pythonfmu and native C), :mod:`dipole_fmu.sim` runs them, :mod:`dipole_fmu.scenario` reads
scenarios and SSP archives, :mod:`dipole_fmu.analysis` compares and draws, :mod:`dipole_fmu.testing`
(with the pytest plugin :mod:`dipole_fmu.pytest_plugin`) serves co-simulation tests.

Dependencies point one way: core <- fmu <- build; core <- sim <- scenario <- runner <- sweep, testing <- cli.
"""
__version__ = "0.1.0"


def __getattr__(name):
    """``dipole_fmu.read_results`` (:func:`dipole_fmu.sim.reading.read_results`), imported on first use
    so that ``import dipole_fmu`` stays light."""
    if name == "read_results":
        from .sim.reading import read_results
        return read_results
    raise AttributeError(f"module 'dipole_fmu' has no attribute {name!r}")
