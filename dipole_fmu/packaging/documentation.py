"""The documentation of the models, made from their declarations (:mod:`dipole_fmu.fmu.models`):
the FMU reference page of the docs (:func:`reference_markdown`, written by the docs build), so
that it states exactly what the built modelDescriptions declare (tested)."""
from __future__ import annotations

#: the columns of a model's variable table
COLUMNS = ("variable", "causality", "variability", "type", "unit", "start", "range", "description")


def _number(value):
    return "" if value is None else f"{value:g}"


def _cell(text):
    return str(text).replace("|", "\\|")


def variable_rows(model):
    """The table rows of a model's variables: a tuple of cell texts each, in :data:`COLUMNS` order
    (unit ``1`` for a dimensionless variable, an empty start for an output, ``[min, max]`` where
    the declaration bounds the value)."""
    rows = []
    for v in model.interface:
        bounds = "" if v.min is None and v.max is None else f"[{_number(v.min) or '-inf'}, {_number(v.max) or 'inf'}]"
        rows.append((f"`{v.name}`", v.causality, v.variability, v.type, v.unit or "1", _number(v.start), bounds,
                     _cell(v.description)))
    return rows


def model_markdown(model, level=2):
    """A model's section: its name, its description and the table of its variables."""
    lines = [f"{'#' * level} {model.model_name}", "", model.description, "",
             "| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    lines += ["| " + " | ".join(row) + " |" for row in variable_rows(model)]
    return "\n".join(lines) + "\n"


def reference_markdown(models=None):
    """Every model's section (:func:`model_markdown`), in declaration order."""
    if models is None:
        from ..fmu.models import MODELS
        models = MODELS
    return "\n".join(model_markdown(model) for model in models.values())
