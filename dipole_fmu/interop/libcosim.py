"""libcosim (the Open Simulation Platform's engine, PyPI ``libcosimpy``) on our SSP archives.

libcosim runs a fixed-step Jacobi master; it reads the SSD's components, connections and
parameter bindings and ignores our annotations.  Its first ``step()`` includes initialization
and ends at ``t0 + h``.
"""
from __future__ import annotations

import numpy as np


def libcosim_execution(ssp_path, step):
    """A libcosim execution of an SSP archive with a last-value observer: ``(execution, observer,
    {component: slave index}, {component: {variable: value reference}})``."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.WARNING)
    execution = CosimExecution.from_ssp_file(str(ssp_path), step_size=round(step * 1e9))
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    index = {s.name.decode(): s.index for s in execution.slave_infos()}
    references = {name: {v.name.decode(): v.reference for v in execution.slave_variables(i)}
                  for name, i in index.items()}
    return execution, observer, index, references


def run_libcosim_ssp(ssp_path, step, n_steps, record):
    """Run an SSP archive for ``n_steps`` steps of ``step`` and sample Real variables.

    Parameters
    ----------
    ssp_path : path-like
    step : float
        Communication step (s); libcosim counts time in nanoseconds.
    n_steps : int
    record : list of (str, str)
        (component, variable) pairs, Real variables.

    Returns
    -------
    numpy.ndarray, shape (n_steps, len(record))
        The values after each step, at ``t0 + h, t0 + 2h, ...``.
    """
    execution, observer, index, references = libcosim_execution(ssp_path, step)
    groups = {}
    for column, (comp, var) in enumerate(record):
        groups.setdefault(comp, []).append((column, references[comp][var]))
    out = np.empty((n_steps, len(record)))
    for k in range(n_steps):
        if not execution.step():
            raise RuntimeError(f"libcosim: step {k + 1} of {ssp_path} failed")
        for comp, items in groups.items():
            values = observer.last_real_values(index[comp], [vr for _, vr in items])
            out[k, [column for column, _ in items]] = values
    return out
