"""Result files: a CSV written as the run goes (so a failure or an interrupt leaves a valid,
truncated file), and the arrays kept in memory for the summary and the figures."""
from __future__ import annotations

import json
import math

import numpy as np


class ResultWriter:
    """Write ``time`` and the recorded variables to CSV, row by row.

    Parameters
    ----------
    path : path-like or None
        CSV file; None keeps the results in memory only.
    columns : list of str
        Column names after ``time`` (``component.variable``).
    flush_every : int
        Rows between flushes to disk.
    """

    def __init__(self, path, columns, flush_every=2000):
        self.columns = list(columns)
        self.times = []
        self.rows = []
        self._file = None
        self._flush_every = flush_every
        if path is not None:
            self._file = open(path, "w", newline="")
            self._file.write(",".join(["time"] + self.columns) + "\n")

    def row(self, t, values):
        """Append one communication point."""
        self.times.append(t)
        self.rows.append(values)
        if self._file is not None:
            self._file.write(",".join(map(repr, [t] + values)) + "\n")
            if len(self.rows) % self._flush_every == 0:
                self._file.flush()

    def close(self):
        """Flush and close the CSV file (every row written so far is complete)."""
        if self._file is not None:
            self._file.close()
            self._file = None

    def arrays(self):
        """``(t, data)``: a time array and a dict of column arrays."""
        t = np.array(self.times)
        data = np.array(self.rows, dtype=float).reshape(len(self.rows), len(self.columns))
        return t, {c: data[:, i] for i, c in enumerate(self.columns)}


def write_json(path, summary):
    """Write a summary dict as JSON (non-finite numbers as strings, so the file stays valid JSON)."""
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
    with open(path, "w") as f:
        json.dump(clean(summary), f, indent=2)
        f.write("\n")
