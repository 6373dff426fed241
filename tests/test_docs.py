"""The documentation site (docs/): its reference pages are made from the code they document (the
CLI's parsers, the models' declarations) and the build has no warning and no broken internal link."""
import os
import re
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
        rows = {row[0]: row for row in variable_rows(model)}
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


#: the gallery's script the docs' tests run (a sweep: what prints the most of a command's output)
GALLERY_RUN = "plot_wheel_limits"


@pytest.fixture(scope="module")
def built_site(tmp_path_factory):
    """The site built from a copy of docs/ (``-q``; its stderr, the HTML folder), of the gallery's
    scripts only :data:`GALLERY_RUN` run (CI's docs build, README "Documentation", runs them all
    with warnings as errors), with caches of its own (the gallery's FMUs built): as on a new machine."""
    pytest.importorskip("sphinx")
    pytest.importorskip("sphinxarg")
    pytest.importorskip("sphinx_gallery")
    tmp_path = tmp_path_factory.mktemp("site")
    source = tmp_path / "docs"
    shutil.copytree(DOCS, source, ignore=shutil.ignore_patterns("_build", "_generated", "gallery", "sg_*"))
    r = subprocess.run([sys.executable, "-m", "sphinx", "--keep-going", "-q", "-D",
                        f"sphinx_gallery_conf.filename_pattern=/{GALLERY_RUN}", "-b", "html", str(source),
                        str(tmp_path / "html")], capture_output=True, text=True,
                       env=dict(os.environ, DIPOLE_FMU_CACHE=str(tmp_path / "cache")), timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    return r.stderr, tmp_path / "html"


@pytest.mark.slow  # (a Sphinx build and a gallery script, ~20 s: the whole suite, and CI's own docs build after it)
def test_the_docs_build_without_warnings_and_their_references_follow_the_code(built_site):
    # (the only warnings allowed: the gallery's images that were not made, of the scripts not run)
    stderr, html = built_site
    warnings = [line for line in stderr.splitlines() if "WARNING" in line and "gallery/images/sphx_glr_" not in line]
    assert not warnings, stderr[-3000:]
    assert (html / "_images" / f"sphx_glr_{GALLERY_RUN}_001.png").is_file()  # (it ran)
    cli = (html / "cli.html").read_text()
    from dipole_fmu.cli import make_parser
    parser = make_parser()
    commands = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction").choices
    for name, sub in commands.items():
        for action in sub._actions:
            for option in action.option_strings:
                assert option in cli, (name, option)  # every option of every command, from the parser
    fmus = (html / "fmus.html").read_text()
    for name, model in MODELS.items():
        assert name in fmus and all(f"<code class=\"docutils literal notranslate\"><span class=\"pre\">{v.name}"
                                    in fmus for v in model.interface), name


@pytest.mark.slow  # (the site of built_site)
def test_the_built_docs_hold_no_path_of_the_build_machine(built_site, tmp_path_factory):
    # (what the gallery's commands print, their folders and the FMUs' cache, is shown on its pages)
    _, html = built_site
    machine = {str(html.parent), str(DOCS.parent), str(Path.home()) + "/", str(tmp_path_factory.getbasetemp())}
    found = [(page.relative_to(html), path) for page in sorted(html.rglob("*.html")) for path in machine
             if path in page.read_text()]
    assert not found, found


@pytest.mark.slow  # (the site of built_site)
def test_the_cli_reference_writes_options_with_two_hyphens(built_site):
    # (Sphinx's smart quotes made "--backend" of a help text "\u2013backend")
    import html as entities
    import re
    _, html = built_site
    text = entities.unescape(re.sub(r"<[^>]+>", " ", (html / "cli.html").read_text()))
    assert "--backend native --backend python" in text and "--scheduler-file" in text
    assert not re.findall(r"[\u2013\u2014]\w", text), re.findall(r".{30}[\u2013\u2014]\w+", text)


def test_the_readme_figure_is_what_the_gallery_script_makes_now(fmu_dir, tmp_path):
    # the README's figure is committed (GitHub shows it); the gallery's fig3 script makes it when
    # the docs are built: a copy that differs from what the script makes now is stale
    import matplotlib.image
    sys.path.insert(0, str(DOCS / "gallery_src"))
    try:
        from _common import README_FIGURE, run_with_figures
    finally:
        sys.path.pop(0)
    _, figures = run_with_figures("fig3_unicycle", fmu_dir=fmu_dir, out_dir=tmp_path)
    figures["path.png"].savefig(tmp_path / "path.png", dpi=110, pil_kwargs={"compress_level": 1})
    made, committed = matplotlib.image.imread(tmp_path / "path.png"), matplotlib.image.imread(README_FIGURE)
    assert made.shape == committed.shape and abs(made - committed).mean() < 1e-3, (
        "docs/path.png is stale: build the docs (README, Documentation) and commit the figure it writes")


@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("backend", ["native", "python"])
def test_every_fmu_carries_its_documentation_and_icon(fmi3_dir, backend, fmi):
    import io
    import zipfile

    from PIL import Image

    from dipole_fmu.packaging.backends import fmu_path
    from dipole_fmu.packaging.documentation import ICON, INDEX
    for name, model in MODELS.items():
        with zipfile.ZipFile(fmu_path(fmi3_dir, name, backend, fmi)) as z:
            page = z.read(INDEX).decode()
            icon = Image.open(io.BytesIO(z.read(ICON[fmi])))
            assert icon.format == "PNG" and icon.size == (128, 128)
            assert (ICON[3] in z.namelist()) == (fmi == 3) and ("model.png" in z.namelist()) == (fmi == 2)
        interfaces = "Model Exchange and co-simulation" if backend == "native" else "co-simulation"
        assert f"<h1>{name}</h1>" in page and f"FMI {fmi}.0 {interfaces} FMU, {backend} backend" in page
        for v in model.interface:  # every variable with its unit
            assert f"<tr><td>{v.name}</td><td>{v.causality}</td>" in page and f"<td>{v.unit or '1'}</td>" in page, v.name
        if name in ("DipoleUnicycleController", "UnicyclePlant"):  # the equations, from the core module's text
            assert "Derivation" in page or "exact solutions" in page, name


def _readme_commands(section):
    """The commands of a section of the README (its indented lines that run a program, continuation
    lines joined; of a ``a && b`` line, the last command)."""
    readme = (DOCS.parent / "README.md").read_text()
    text = readme.split(f"\n## {section}\n", 1)[1].split("\n## ", 1)[0].replace("\\\n", " ")
    lines = [line.strip().split(" && ")[-1].removeprefix(".venv/bin/") for line in text.splitlines()
             if line.startswith("    ")]
    return [line for line in lines if line.split(" ", 1)[0] in ("dipole-fmu", "fmpy", "printf", "cat")]


@pytest.mark.slow  # (the README's runs and sweeps, ~30 s)
def test_the_readme_examples_leave_the_checkout_clean_and_the_set_up_run_intact(fmu_dir, tmp_path):
    # in a checkout of the README and .gitignore, as a user runs them: one after the other, the
    # FMUs as the set-up's first use built them (out/fmus)
    if shutil.which("git") is None:
        pytest.skip("no git on this machine")
    checkout = tmp_path / "checkout"
    checkout.mkdir()
    for name in ("README.md", ".gitignore"):
        shutil.copy(DOCS.parent / name, checkout / name)
    git = ["git", "-c", "user.name=t", "-c", "user.email=t@t", "-C", str(checkout)]
    for args in (["init", "-q"], ["add", "-A"], ["commit", "-qm", "checkout"]):
        subprocess.run(git + args, check=True, capture_output=True)
    shutil.copytree(fmu_dir, checkout / "out" / "fmus")
    prelude = (f'set -e\ndipole-fmu() {{ "{sys.executable}" -m dipole_fmu.cli "$@"; }}\n'
               f'fmpy() {{ "{sys.executable}" -m fmpy.cli "$@"; }}\n')

    def run(commands):
        r = subprocess.run(["bash", "-c", prelude + "\n".join(commands)], cwd=checkout, capture_output=True,
                           text=True, timeout=600)
        assert r.returncode == 0, (commands, r.stderr[-2000:])

    set_up, examples = _readme_commands("Set-up"), _readme_commands("Three quick examples")
    assert set_up[0] == "dipole-fmu run" and len(examples) == 8, (set_up, examples)
    run(set_up[:1])
    first = checkout / "out" / "fig3_unicycle"
    made = {p.relative_to(first): p.read_bytes() for p in first.rglob("*") if p.is_file()}
    assert first / "results.csv" in [first / p for p in made]
    # the sweeps on a grid of 2 a value instead of 7 x 7 x 4 (the same command, folders and files: 8 points
    # a rule instead of 196, ~60 s less)
    run([re.sub(r"=([^=:\s]+):([^:\s]+):\d+", r"=\1:\2:2", c) if c.startswith("dipole-fmu sweep") else c
         for c in examples])
    now = {p.relative_to(first): p.read_bytes() for p in first.rglob("*") if p.is_file()}
    changed = sorted(str(p) for p in {*made, *now} if made.get(p) != now.get(p))  # (in the set-up run's folder)
    status = subprocess.run(git + ["status", "--porcelain", "--untracked-files=all"], capture_output=True, text=True)
    assert not changed and status.stdout == "", (changed, status.stdout)
