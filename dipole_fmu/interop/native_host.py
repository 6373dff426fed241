"""Running our FMUs in a non-Python FMI host (a C program, a Modelica tool).

A pythonfmu binary embeds CPython but is not linked against libpython: a host that dlopens
it fails with ``undefined symbol: _Py_NoneStruct``.  The least an integrator must do:

1. make libpython's symbols global before the FMU is loaded: ``LD_PRELOAD=<libpython3.X.so>``
   (or ``dlopen(libpython, RTLD_NOW | RTLD_GLOBAL)`` in the host);
2. let the embedded interpreter find its standard library, ``PYTHONHOME=<base prefix>``.

Nothing else: pythonfmu and our library are inside the FMU, and what the FMU bundles uses the
standard library only (no numpy, no site-packages; tested with numpy made unimportable).

:func:`native_environment` computes these for the running interpreter; ``dipole-fmu
native-env`` prints them as shell ``export`` lines.  :func:`system_description` writes the
plain-text system description read by the C host of ``tests/c_host/fmi_host.c`` (FMI 2.0, or
compiled with ``-DFMI_VERSION=3`` FMI 3.0).
"""
from __future__ import annotations

import os
import sys
import sysconfig
from pathlib import Path


def libpython_path():
    """Path of the shared libpython of the running interpreter.

    Raises
    ------
    FileNotFoundError
        If this Python was built without ``--enable-shared`` (then no host can load a
        pythonfmu FMU with this interpreter).
    """
    libdir = Path(sysconfig.get_config_var("LIBDIR") or "")
    version = f"{sys.version_info.major}.{sys.version_info.minor}"
    for name in (f"libpython{version}.so.1.0", sysconfig.get_config_var("LDLIBRARY") or "", f"libpython{version}.so"):
        if name and (libdir / name).is_file() and name.endswith((".so", ".so.1.0")):
            return libdir / name
    raise FileNotFoundError(f"no shared libpython in {libdir}: this Python was built without --enable-shared")


def native_environment(base=None):
    """Environment variables a non-Python host needs to run our FMUs with this interpreter.

    Parameters
    ----------
    base : dict or None
        Environment to extend (default: ``os.environ``).

    Returns
    -------
    dict
    """
    env = dict(os.environ if base is None else base)
    env["LD_PRELOAD"] = str(libpython_path())
    env["PYTHONHOME"] = sys.base_prefix
    return env


def system_description(scenario, order, unzip_dirs, algorithm, n_steps, every=1, platform=None):
    """The C host's input text for a scenario.

    Parameters
    ----------
    scenario : Scenario
    order : list of str
        Stepping order (Gauss-Seidel) and numbering of the FMUs.
    unzip_dirs : dict
        Component name -> directory the FMU was extracted to.
    algorithm : str
        ``"gauss-seidel"`` or ``"jacobi"``.
    n_steps : int
        Number of steps of ``scenario.step``.
    every : int
        Print every ``every``-th communication point (and the last).
    platform : str or None
        Whose binaries the host loads (:data:`dipole_fmu.packaging.platforms.PLATFORMS`, for FMI 3.0
        FMUs :data:`~dipole_fmu.packaging.platforms.FMI3_PLATFORMS`; the host built for that platform;
        default: this machine's). Every FMU of the system must be of one FMI version (the host's).

    Returns
    -------
    str
    """
    scenario = scenario.resolved()  # its built-in FMUs made where missing or stale
    from ..packaging.platforms import HOST_PLATFORM, PLATFORMS_BY_FMI
    from ..sim.fmi_types import fmi_version
    versions = {fmi_version(scenario.descriptions[n]) for n in order}
    if len(versions) != 1:
        raise ValueError("the C host runs FMUs of one FMI version: this system mixes 2.0 and 3.0")
    version = versions.pop()
    binary = PLATFORMS_BY_FMI[version][platform or HOST_PLATFORM[version]]
    index = {name: i for i, name in enumerate(order)}
    variables = {n: {v.name: v for v in scenario.descriptions[n].modelVariables} for n in order}

    def ref(comp, var):
        v = variables[comp][var]
        return f"{v.valueReference} {'I' if v.type in ('Integer', 'Int32') else 'R'}"

    lines = []
    for name in order:
        md = scenario.descriptions[name]
        so = Path(unzip_dirs[name]) / "binaries" / binary.folder / f"{md.coSimulation.modelIdentifier}{binary.suffix}"
        resources = Path(unzip_dirs[name]) / "resources"
        if version == 3:  # FMI 3.0: a path ending with a separator, and the instantiation token
            lines.append(f"fmu {name} {so} {resources}{os.sep} {md.instantiationToken}")
        else:
            lines.append(f"fmu {name} {so} {resources.as_uri()} {md.guid}")
    for name in order:
        for var, value in scenario.component(name).start_values.items():
            lines.append(f"start {index[name]} {ref(name, var)} {value!r}")
    for dst in order:  # links into each FMU, in stepping order (as our masters propagate)
        for c in scenario.connections:
            if c.dst == dst:
                src_vr = variables[c.src][c.src_var].valueReference
                lines.append(f"connect {index[c.src]} {src_vr} {index[c.dst]} {ref(c.dst, c.dst_var)}")
    for comp, var in scenario.record:
        lines.append(f"record {index[comp]} {ref(comp, var)}")
    lines.append(f"run {algorithm} {scenario.step!r} {n_steps}")
    lines.append(f"every {every}")
    return "\n".join(lines) + "\n"
