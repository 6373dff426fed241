"""The documentation of the models, made from their declarations (:mod:`dipole_fmu.fmu.models`):
the FMU reference page of the docs (:func:`reference_markdown`, written by the docs build), so
that it states exactly what the built modelDescriptions declare (tested)."""
from __future__ import annotations

#: the columns of a model's variable table
COLUMNS = ("variable", "causality", "variability", "type", "unit", "start", "range", "description")


def _number(value):
    return "" if value is None else f"{value:g}"


def variable_rows(model, model_exchange=True):
    """The table rows of a model's variables: a tuple of cell texts each, in :data:`COLUMNS` order
    (unit ``1`` for a dimensionless variable, an empty start for an output, ``[min, max]`` where
    the declaration bounds the value); with ``model_exchange``, the Model Exchange locals of the
    native FMUs after them (state derivatives, event indicators)."""
    rows = []
    for v in (*model.interface, *(model.model_exchange_locals() if model_exchange else ())):
        bounds = "" if v.min is None and v.max is None else f"[{_number(v.min) or '-inf'}, {_number(v.max) or 'inf'}]"
        rows.append((v.name, v.causality, v.variability, v.type, v.unit or "1", _number(v.start), bounds,
                     v.description))
    return rows


def model_markdown(model, level=2):
    """A model's section: its name, its description and the table of its variables."""
    lines = [f"{'#' * level} {model.model_name}", "", model.description, "",
             "| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    for name, *cells in variable_rows(model):
        lines.append("| " + " | ".join([f"`{name}`"] + [c.replace("|", "\\|") for c in cells]) + " |")
    return "\n".join(lines) + "\n"


def reference_markdown(models=None):
    """Every model's section (:func:`model_markdown`), in declaration order."""
    if models is None:
        from ..fmu.models import MODELS
        models = MODELS
    return "\n".join(model_markdown(model) for model in models.values())


#: where an FMU's icon goes, by FMI version (FMI 2.0: ``model.png``; FMI 3.0: terminalsAndIcons)
ICON = {2: "model.png", 3: "terminalsAndIcons/icon.png"}
#: an FMU's documentation page (the standard's ``documentation/index.html``)
INDEX = "documentation/index.html"


def _equations(model):
    """The docstring of the core module the model's docstring names (its law or plant equations)."""
    import importlib
    import inspect
    import re
    doc = inspect.getdoc(model) or ""
    found = re.search(r":(?:mod|func):`~?(dipole_fmu\.core\.\w+)", doc)
    if not found:
        return doc, ""
    module = importlib.import_module(found.group(1))
    return doc, inspect.getdoc(module) or ""


def index_html(model, fmi, digest, backend):
    """``documentation/index.html`` of a built FMU: what the model is, its variables with units,
    the equations (the core module's own text), its default experiment, and what it was built
    from (the package version, the sources' digest: the instantiation token's origin)."""
    from html import escape

    from .. import __version__
    doc, equations = _equations(model)
    model_exchange = backend == "native"  # (pythonfmu is co-simulation only)
    rows = "\n".join("<tr>" + "".join(f"<td>{escape(c)}</td>" for c in row) + "</tr>"
                     for row in variable_rows(model, model_exchange))
    experiment = ", ".join(f"{k} {v:g}" for k, v in model.default_experiment.items())
    return f"""<!DOCTYPE html>
<html lang="en">
<head><meta charset="utf-8"><title>{escape(model.model_name)}</title>
<style>body {{ font-family: sans-serif; max-width: 60em; margin: 2em auto; }}
table {{ border-collapse: collapse; }} td, th {{ border: 1px solid #bbb; padding: 0.2em 0.5em; }}
pre {{ background: #f4f4f4; padding: 1em; white-space: pre-wrap; }}</style></head>
<body>
<h1>{escape(model.model_name)}</h1>
<p>{escape(model.description)}</p>
<p>{escape(doc)}</p>
<p>FMI {fmi}.0 {"Model Exchange and co-simulation" if model_exchange else "co-simulation"} FMU, {escape(backend)} backend, made by dipole-fmu {escape(__version__)} (the
reference implementation of Panagou, Tanner and Kyriakopoulos, "Dipole-like fields for stabilization of
systems with Pfaffian constraints", ICRA 2010). Default experiment: {escape(experiment)}.</p>
<h2>Variables</h2>
<table><tr>{''.join(f'<th>{c}</th>' for c in COLUMNS)}</tr>
{rows}
</table>
<p>Unit "1": dimensionless. Outputs are calculated from the inputs (controllers) or from the state
(plants); an input or parameter outside its range is refused with an error status and a message.</p>
<h2>Equations</h2>
<pre>{escape(equations)}</pre>
<h2>Reference results and sources</h2>
<p><code>dipole-fmu cross-check DIR</code> writes this model's reference result, inputs and experiment in the
FMI Cross-Check layout, and checks the FMU against them. Built from the sources with SHA-256 digest
<code>{escape(digest)}</code> (the digest the build record <code>resources/dipole_fmu_build.json</code>
holds; the same sources give the same FMU).</p>
</body>
</html>
"""


def icon_png(model, size=128):
    """The model's icon (PNG bytes, ``size`` pixels square): a controller is a goal star in the
    field lines of its dipole, a plant a robot's pose arrow; drawn with Pillow, the same bytes
    from the same model."""
    import io
    import math

    from PIL import Image, ImageDraw
    image = Image.new("RGBA", (size, size), (255, 255, 255, 255))
    draw = ImageDraw.Draw(image)
    s = size / 128
    draw.rounded_rectangle((2 * s, 2 * s, 126 * s, 126 * s), radius=14 * s, outline=(60, 60, 60), width=max(1, int(3 * s)))
    if model.model_name.endswith("Controller"):
        for r in (18, 30, 44):  # dipole field lines: circles tangent at the goal, above and below
            for sign in (-1, 1):
                draw.ellipse((64 * s - r * s, 64 * s + sign * r * s - r * s, 64 * s + r * s, 64 * s + sign * r * s + r * s),
                             outline=(120, 140, 200), width=max(1, int(2 * s)))
        points = [(64 * s + (14 if k % 2 == 0 else 6) * s * math.cos(math.pi / 2 + k * math.pi / 5),
                   64 * s - (14 if k % 2 == 0 else 6) * s * math.sin(math.pi / 2 + k * math.pi / 5)) for k in range(10)]
        draw.polygon(points, fill=(210, 40, 40))
    else:
        draw.polygon([(34 * s, 94 * s), (100 * s, 64 * s), (34 * s, 34 * s), (50 * s, 64 * s)], fill=(70, 70, 70))
        draw.line((14 * s, 108 * s, 114 * s, 108 * s), fill=(150, 150, 150), width=max(1, int(3 * s)))
    out = io.BytesIO()
    image.save(out, format="PNG", optimize=False)
    return out.getvalue()


def fmu_documentation(model, fmi, digest, backend):
    """The documentation files of a built FMU, by their path in the archive: its
    ``documentation/index.html`` and its FMI version's icon."""
    return {INDEX: index_html(model, fmi, digest, backend).encode(), ICON[fmi]: icon_png(model)}
