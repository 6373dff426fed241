"""Files replaced whole: a temporary file renamed over the target (:func:`replaced_atomically`), and
the summary JSON written that way (:func:`write_json`)."""
from __future__ import annotations

import json
import math
import os
import tempfile
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from .errors import ResultWriteError


def write_json(path, summary):
    """Write a summary dict as JSON, atomically (a temporary file renamed over the target), with
    non-finite numbers as strings so that the file stays valid JSON.

    Raises
    ------
    ResultWriteError
        Naming the file; the previous file, if any, is left as it was.
    """
    def clean(v):
        if isinstance(v, float) and not math.isfinite(v):
            return str(v)
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [clean(x) for x in v]
        if isinstance(v, np.generic):
            return clean(v.item())
        return v
    path = Path(path)
    try:
        with replaced_atomically(path, "w", encoding="utf-8") as f:
            json.dump(clean(summary), f, indent=2)
            f.write("\n")
    except OSError as exc:
        raise ResultWriteError(f"{path}: cannot write: {exc.strerror or exc}") from None


@contextmanager
def replaced_atomically(path, mode="wb", **kwargs):
    """Open a temporary file beside ``path`` for writing, and rename it over ``path`` when the
    block ends without error (else remove it): readers see the old file or the new one, whole.
    The new file gets the mode a plain ``open`` would give it (umask applied)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.fchmod(fd, 0o666 & ~umask)
        with os.fdopen(fd, mode, **kwargs) as f:
            yield f
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
