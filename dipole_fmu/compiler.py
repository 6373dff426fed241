"""The machine's C compiler, for the native builds (:mod:`dipole_fmu.packaging`) and the compiled step
loop (:mod:`dipole_fmu.sim.compiled`); depends on nothing of the package."""
from __future__ import annotations

import shutil
import sysconfig


def find_c_compiler():
    """Path of the C compiler (Python's own ``CC``, else gcc or cc on PATH), or None."""
    cc = sysconfig.get_config_var("CC")
    return (shutil.which(cc.split()[0]) if cc else None) or shutil.which("gcc") or shutil.which("cc")
