"""What the gallery's scripts share: where the FMUs they run are built, one scenario run with its
figures, and a command run as a user runs it."""
import contextlib
from pathlib import Path

from dipole_fmu.analysis.plots import make_figures
from dipole_fmu.packaging.backends import FMUS_BY_NAME, build_all
from dipole_fmu.packaging.platforms import HOST_PLATFORM
from dipole_fmu.runner import run_scenario
from dipole_fmu.scenario import find_scenario, load_scenario
from dipole_fmu.sim.compiled import cache_dir

#: the gallery's FMUs: built on first use, kept until their sources change
FMU_DIR = cache_dir() / "docs-fmus"
DOCS = Path(__file__).resolve().parents[1]
#: the gallery's runs write their results here
OUT_DIR = DOCS / "_build" / "gallery-runs"
#: the README's figure (made by plot_fig3_unicycle.py)
README_FIGURE = DOCS / "path.png"


def run_with_figures(name, reference=False, fmu_dir=FMU_DIR, out_dir=OUT_DIR, **overrides):
    """Run the shipped scenario ``name`` (with ``with_overrides`` keywords) and make its figures:
    (the run's result, its figures by file name)."""
    scenario = load_scenario(find_scenario(name), fmu_dir).with_overrides(**overrides)
    result = run_scenario(scenario, Path(out_dir) / name, reference=reference)
    figures = make_figures(scenario.resolved(), result.loops, result.t, result.data, result.references)
    return result, figures


def command(*args):
    """``dipole-fmu ARGS --fmu-dir FMU_DIR`` run from :data:`OUT_DIR`, its FMUs built beforehand
    (quietly): what it prints, which the gallery shows, names the folders as its arguments do
    (``--out sweep``), never this machine's paths. Returns its exit status."""
    from dipole_fmu.cli import main
    build_all(FMU_DIR, list(FMUS_BY_NAME), "native", [HOST_PLATFORM[2]])
    OUT_DIR.mkdir(parents=True, exist_ok=True)
    with contextlib.chdir(OUT_DIR):
        return main([*map(str, args), "--fmu-dir", str(FMU_DIR)])
