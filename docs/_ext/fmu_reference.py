"""Sphinx extension: writes ``_generated/fmu-variables.md`` (every model's variables, from the
model declarations: :func:`dipole_fmu.packaging.documentation.reference_markdown`) when a build
starts, for ``fmus.md`` to include; a changed declaration changes the page."""
from pathlib import Path


def write_reference(app):
    from dipole_fmu.packaging.documentation import reference_markdown
    target = Path(app.srcdir) / "_generated" / "fmu-variables.md"
    target.parent.mkdir(exist_ok=True)
    text = reference_markdown()
    if not target.is_file() or target.read_text() != text:  # (unchanged: no rebuild of the page)
        target.write_text(text)


def setup(app):
    app.connect("builder-inited", write_reference)
    return {"parallel_read_safe": True}
