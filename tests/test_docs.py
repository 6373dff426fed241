"""The documentation site (docs/): its reference pages are made from the code they document (the
CLI's parsers, the models' declarations) and the build has no warning and no broken internal link."""
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from dipole_fmu.fmu.models import MODELS
from dipole_fmu.packaging.backends import declared_description
from dipole_fmu.packaging.documentation import reference_markdown, variable_rows

DOCS = Path(__file__).parents[1] / "docs"


def test_the_fmu_reference_states_what_the_model_descriptions_declare():
    for name, model in MODELS.items():
        rows = {row[0].strip("`"): row for row in variable_rows(model)}
        md = declared_description(name, 2)  # (tested equal to the built FMUs' in test_scenario.py)
        assert set(rows) == {v.name for v in md.modelVariables}, name
        for v in md.modelVariables:
            _, causality, variability, kind, unit, start, bounds, _ = rows[v.name]
            assert (causality, variability, kind, unit) == (v.causality, v.variability, v.type, v.unit or "1"), v.name
            assert start == ("" if v.start is None else f"{float(v.start):g}"), (name, v.name, start, v.start)
            if v.min is not None or v.max is not None:
                assert bounds.startswith("[") and bounds.endswith("]"), (name, v.name)
    text = reference_markdown()
    assert all(f"## {name}\n" in text for name in MODELS)


def test_the_docs_build_without_warnings_and_their_references_follow_the_code(tmp_path):
    pytest.importorskip("sphinx")
    pytest.importorskip("sphinxarg")
    source = tmp_path / "docs"
    shutil.copytree(DOCS, source, ignore=shutil.ignore_patterns("_build", "_generated"))
    r = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html", str(source),
                        str(tmp_path / "html")], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-3000:]
    cli = (tmp_path / "html" / "cli.html").read_text()
    from dipole_fmu.cli import make_parser
    parser = make_parser()
    commands = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction").choices
    for name, sub in commands.items():
        for action in sub._actions:
            for option in action.option_strings:
                assert option in cli, (name, option)  # every option of every command, from the parser
    fmus = (tmp_path / "html" / "fmus.html").read_text()
    for name, model in MODELS.items():
        assert name in fmus and all(f"<code class=\"docutils literal notranslate\"><span class=\"pre\">{v.name}"
                                    in fmus for v in model.interface), name
