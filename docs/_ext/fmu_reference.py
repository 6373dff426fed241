"""Sphinx extension: writes ``_generated/fmu-variables.md`` (every model's variables, from the
model declarations: :func:`dipole_fmu.packaging.documentation.reference_markdown`) and
``_generated/derivations.md`` (the core modules' own text) when a build starts, for ``fmus.md`` and
``mathematics.md`` to include; a changed declaration or derivation changes the page."""
from pathlib import Path


def _generated(app, name, text):
    """Write ``_generated/<name>`` unless it holds ``text`` already (unchanged: no rebuild of the page)."""
    target = Path(app.srcdir) / "_generated" / name
    target.parent.mkdir(exist_ok=True)
    if not target.is_file() or target.read_text() != text:
        target.write_text(text)


def write_reference(app):
    from dipole_fmu.packaging.documentation import reference_markdown
    _generated(app, "fmu-variables.md", reference_markdown())


#: the core modules whose own text (their docstrings: the derivations) the mathematics page shows
DERIVATIONS = ("fields", "unicycle", "brockett", "polar", "plants")


def write_derivations(app):
    """``_generated/derivations.md``: each core module's docstring (the law or the plant, its
    derivation and where it departs from the paper), as the code states it."""
    import importlib
    import inspect
    parts = []
    for name in DERIVATIONS:
        module = importlib.import_module(f"dipole_fmu.core.{name}")
        parts.append(f"### `dipole_fmu.core.{name}`\n\n```text\n{inspect.getdoc(module)}\n```\n")
    _generated(app, "derivations.md", "\n".join(parts))


def setup(app):
    app.connect("builder-inited", write_reference)
    app.connect("builder-inited", write_derivations)
    return {"parallel_read_safe": True}
