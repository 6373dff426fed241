"""Sphinx configuration of the dipole-fmu documentation (``sphinx-build -W -b html docs docs/_build/html``)."""
import sys
from pathlib import Path

import dipole_fmu

sys.path.insert(0, str(Path(__file__).parent / "_ext"))

project = "dipole-fmu"
author = "the dipole-fmu developers"
copyright = "2026, the dipole-fmu developers"
release = version = dipole_fmu.__version__

extensions = [
    "myst_parser",  # the pages are Markdown (MyST)
    "sphinxarg.ext",  # the CLI reference, from the argparse parsers themselves
    "fmu_reference",  # the FMU reference, from the model declarations (_ext/fmu_reference.py)
    "sphinx_gallery.gen_gallery",  # the gallery: every figure made by running its script at build time
]
sphinx_gallery_conf = {
    "examples_dirs": "gallery_src",
    "gallery_dirs": "gallery",
    "filename_pattern": r"/plot_",  # every plot_*.py is run
    "ignore_pattern": r"_common\.py",
    "matplotlib_animations": (True, "jshtml"),  # (no ffmpeg needed)
    "download_all_examples": False,
    "remove_config_comments": True,
}
# smart quotes, but no dashes: `--` stays `--` where an argparse help text (the CLI reference) names an
# option in plain text ("--backend", not "–backend")
smartquotes_action = "qe"
myst_heading_anchors = 3  # links to a page's sections by their titles
myst_enable_extensions = ["colon_fence"]
source_suffix = {".md": "markdown", ".rst": "restructuredtext"}  # (the gallery writes reST)
exclude_patterns = ["_build", "examples", "_generated", "_ext", "gallery_src"]
html_theme = "furo"
html_title = f"dipole-fmu {release}"
suppress_warnings = []
