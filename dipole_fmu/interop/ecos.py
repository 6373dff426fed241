"""ecos (PyPI ``ecospy``, a C++ co-simulation engine with a fixed-step Jacobi master).

``ecospy``'s library needs ``libtbb.so.12``; the PyPI package ``tbb`` installs it into
``<prefix>/lib``, which is not on the loader's path.  :func:`load_ecospy` preloads it
(RTLD_GLOBAL), so no LD_LIBRARY_PATH is needed.
"""
from __future__ import annotations

import ctypes
import os
import sys
from pathlib import Path


def load_ecospy():
    """Import ecospy after preloading TBB.

    Returns
    -------
    module

    Raises
    ------
    ImportError
        With the reason (package missing, TBB not found), for a test to skip with.
    """
    for prefix in dict.fromkeys([sys.prefix, sys.base_prefix]):
        lib = Path(prefix) / "lib" / "libtbb.so.12"
        if lib.is_file():
            ctypes.CDLL(str(lib), mode=ctypes.RTLD_GLOBAL)
            break
    import ecospy  # noqa: F401  (raises ImportError with its own reason)
    return ecospy


def ecos_simulation(scenario, step, ssp_path=None):
    """An ecos simulation of ``scenario`` (its structure API, or ``ssp_path``) and the arguments of
    its ``init``."""
    scenario = scenario.resolved()  # its built-in FMUs made where missing or stale
    ecospy = load_ecospy()
    if ssp_path is not None:
        return ecospy.EcosSimulation(ssp_path=os.fspath(ssp_path), step_size=step), {}
    structure = ecospy.EcosSimulationStructure()
    for comp in scenario.components:
        structure.add_model(comp.name, os.fspath(comp.fmu))
    for c in scenario.connections:
        structure.make_real_connection(f"{c.src}::{c.src_var}", f"{c.dst}::{c.dst_var}")
    params = {f"{c.name}::{k}": (int(v) if isinstance(v, int) else float(v))
              for c in scenario.components for k, v in c.start_values.items()}
    structure.add_parameter_set("init", params)
    return ecospy.EcosSimulation(structure=structure, step_size=step), {"parameter_set": "init"}


def run_ecos(step, stop_time, record, scenario, ssp_path=None):
    """Run a system in ecos and sample variables after every step.

    Parameters
    ----------
    step, stop_time : float
    record : list of (str, str)
        (component, variable) to sample; Integer variables are read as such.
    scenario : Scenario
        The system: without ``ssp_path`` its components, connections and start values are
        handed to ecos's structure API; with it, it only gives the variable types.
    ssp_path : path-like, optional
        An SSP archive for ecos to load (SystemStructure.ssd and its parameter bindings).

    Returns
    -------
    (list of float, list of list)
        Times (ecos's own clock) and the sampled values, starting after initialization.
        ecos samples after its exchange of the step: a direct-feedthrough output already
        reflects the new inputs (our Jacobi master records before the next exchange).
    """
    integers = {(c, v) for c, v in record
                if next(x for x in scenario.descriptions[c].modelVariables if x.name == v).type == "Integer"}
    sim, init_args = ecos_simulation(scenario, step, ssp_path)
    ids = [(f"{c}::{v}", (c, v) in integers) for c, v in record]

    def sample():
        return [sim.get_integer(i) if is_int else sim.get_real(i) for i, is_int in ids]

    times, rows = [], []
    with sim:
        sim.init(**init_args)
        times.append(sim.get_time())
        rows.append(sample())
        for _ in range(round(stop_time / step)):
            sim.step()
            times.append(sim.get_time())
            rows.append(sample())
        sim.terminate()
    return times, rows
