"""Container FMUs made by a third-party tool: fmu-manipulation-toolbox's ``fmucontainer``.

:func:`build_container` writes the tool's JSON description for a controller/plant scenario
(explicit links, outputs named ``component_variable``, start values) and runs the tool.
``sequential=False`` is the container's parallel mode (Jacobi), ``True`` its sequential mode
(the FMUs step one after another in our stepping order, like Gauss-Seidel).
"""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

from ..sim.system import stepping_order


def output_name(component, variable):
    """Name of the container output for a recorded variable (the tool itself already exposes
    ``component.variable`` as a local, so the outputs use an underscore)."""
    return f"{component}_{variable}"


def container_description(scenario, step, sequential):
    """The fmucontainer JSON description (a dict) for ``scenario``."""
    scenario = scenario.resolved()  # its built-in FMUs made where missing or stale
    order = stepping_order([c.name for c in scenario.components], scenario.connections, scenario.descriptions)
    file_of = {c.name: f"{c.name}.fmu" for c in scenario.components}
    return {
        "name": f"{scenario.name}_container.fmu", "step_size": step, "sequential": sequential,
        "auto_link": False, "auto_input": False, "auto_output": False, "auto_parameter": False,
        "fmu": [file_of[n] for n in order],
        "link": [[file_of[c.src], c.src_var, file_of[c.dst], c.dst_var] for c in scenario.connections],
        "output": [[file_of[c], v, output_name(c, v)] for c, v in scenario.record],
        "start": [[file_of[c.name], k, v] for c in scenario.components for k, v in c.start_values.items()],
    }


def build_container(scenario, out_dir, step, sequential=False):
    """Build a container FMU of the scenario's system with fmucontainer.

    Parameters
    ----------
    scenario : Scenario
    out_dir : path-like
        Working directory (the FMUs are copied there, one per component name).
    step : float
        The container's internal step.
    sequential : bool

    Returns
    -------
    pathlib.Path
        The container FMU.

    Raises
    ------
    RuntimeError
        With the tool's output if it fails.
    """
    scenario = scenario.resolved()  # its built-in FMUs made where missing or stale
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    for comp in scenario.components:
        shutil.copy2(comp.fmu, out_dir / f"{comp.name}.fmu")
    description = container_description(scenario, step, sequential)
    (out_dir / "container.json").write_text(json.dumps(description, indent=2))
    cmd = [sys.executable, "-c", "from fmu_manipulation_toolbox.cli.fmucontainer import fmucontainer; fmucontainer()",
           "-container", "container.json", "-fmu-directory", str(out_dir)]
    result = subprocess.run(cmd, cwd=out_dir, capture_output=True, text=True)
    target = out_dir / description["name"]
    if result.returncode != 0 or not target.is_file():
        raise RuntimeError(f"fmucontainer failed: {(result.stdout + result.stderr).strip()[-2000:]}")
    return target
