"""Reading a result back into arrays (:func:`read_results`): a CSV file or a Parquet folder as the
result writer (:mod:`.results`) leaves them, complete or cut by a failure or a kill."""
from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import NamedTuple

import numpy as np


class Results(NamedTuple):
    """A result read back (:func:`read_results`)."""

    time: np.ndarray
    columns: dict
    """``{column: array}`` in the file's order."""
    every: int
    """The decimation of the reading: every n-th row was read (1: all)."""


def read_results(path, max_rows=None):
    """Read a result back into arrays: a CSV file or a Parquet folder (or file) written by
    :class:`ResultWriter`, or what a killed run left of one (a CSV's incomplete last line and a
    Parquet part not yet renamed into place are left out).

    Parameters
    ----------
    path : path-like
    max_rows : int or None
        Read every n-th row so that at most ``max_rows`` (and the last) come back; memory is then
        bounded whatever the length of the run. None: every row.

    Returns
    -------
    Results
        ``(time, columns, every)``: times, columns by name (Integer columns as ints in Parquet,
        floats in CSV), the decimation n.

    Raises
    ------
    ValueError
        For a file that is no result: its first column not ``time``, a column named twice
        (:func:`check_header`), a row that is not numbers, an incomplete last line.
    """
    path = Path(path)
    if path.is_dir() or path.suffix == ".parquet":
        return _read_parquet(path, max_rows)
    return _read_csv(path, max_rows)


def check_header(names):
    """Refuse (ValueError, naming the column) a header a result cannot have: a first column other
    than ``time`` (the rows are aligned by it), a column named twice (one would hide the other)."""
    if not names or names[0] != "time":
        first = names[0] if names else ""
        raise ValueError(f"its first column is {first[:80]!r}, not time (a result has the time first"
                         + (f"; time is column {names.index('time') + 1})" if "time" in names else ")"))
    seen = set()
    for name in names:
        if name in seen:
            raise ValueError(f"column {name[:80]!r} is named twice")
        seen.add(name)


def time_problem(time):
    """Why the times of a result do not order its rows (not finite, or decreasing somewhere), or None."""
    time = np.asarray(time, dtype=float)
    bad = np.nonzero(~np.isfinite(time))[0]
    if len(bad):
        return f"its time {float(time[bad[0]])!r} (row {bad[0] + 1} after the header) is not finite"
    back = np.nonzero(time[1:] < time[:-1])[0]
    if len(back):
        return (f"its time decreases from {float(time[back[0]])!r} to {float(time[back[0] + 1])!r} (row {back[0] + 2} "
                "after the header)")
    return None


def _picked(total, max_rows):
    """The decimation and the row numbers kept of ``total`` rows: every n-th and the last, at most
    ``max_rows`` in all (None: every row)."""
    if max_rows is not None and (isinstance(max_rows, bool) or not isinstance(max_rows, int) or max_rows < 1):
        raise ValueError(f"max_rows = {max_rows!r} must be a whole number >= 1 (or None for every row)")
    if max_rows is None or total <= max_rows:
        return 1, np.arange(total)
    if max_rows == 1:
        return total, np.array([total - 1])
    every = math.ceil((total - 1) / (max_rows - 1))  # rows 0, n, 2n, ... before the last: max_rows - 1 of them
    keep = np.arange(0, total - 1, every)
    return every, np.append(keep, total - 1)


def _read_parquet(path, max_rows):
    import pyarrow as pa
    import pyarrow.parquet as pq
    files = sorted(path.glob("part-*.parquet")) if path.is_dir() else [path]
    metas = [pq.ParquetFile(f) for f in files]
    total = sum(m.metadata.num_rows for m in metas)
    every, keep = _picked(total, max_rows)
    tables, offset = [], 0
    for f in metas:
        n = f.metadata.num_rows
        local = keep[(keep >= offset) & (keep < offset + n)] - offset
        table = f.read()
        tables.append(table if len(local) == n else table.take(pa.array(local)))
        offset += n
    if not tables:
        raise ValueError(f"{path}: no result file in it (part-*.parquet)")
    table = pa.concat_tables(tables)
    names = table.column_names
    check_header(names)
    arrays = [c.to_numpy() for c in table.columns]
    return Results(arrays[0].astype(float), dict(zip(names[1:], arrays[1:])), every)


def _read_csv(path, max_rows):
    with open(path, newline="", encoding="utf-8") as f:
        header = next(csv.reader(f))
        check_header(header)
        total = 0
        last = "\n"
        for line in f:
            total += 1
            last = line
        if not last.endswith("\n") and total and (_writer_killed(path) or not _whole_row(last, len(header))):
            if not _writer_killed(path):
                raise ValueError(f"its last line ({last[:80]!r}) is incomplete")
            total -= 1  # what a killed writer left: its partial last line
    every, keep = _picked(total, max_rows)
    table = np.empty((len(keep), len(header)))
    wanted = set(keep.tolist()) if every > 1 else None
    with open(path, newline="", encoding="utf-8") as f:
        reader = csv.reader(f)
        next(reader)
        i = 0
        for k, row in enumerate(reader):
            if k >= total:
                break
            if wanted is None or k in wanted:
                table[i] = [float(v) for v in row]
                i += 1
    return Results(table[:, 0], {c: table[:, j + 1] for j, c in enumerate(header[1:])}, every)


def _writer_killed(path):
    """The run writing ``path`` did not end: its summary.json beside it still says "running" (a
    killed run's last line may be cut anywhere; another file's last line without a newline is a row)."""
    summary = Path(path).parent / "summary.json"
    try:
        return json.loads(summary.read_text(encoding="utf-8")).get("status") == "running"
    except (OSError, ValueError, AttributeError):
        return False


def _whole_row(line, width):
    """A CSV line of ``width`` numbers."""
    fields = next(csv.reader([line]), [])
    if len(fields) != width:
        return False
    try:
        [float(v) for v in fields]
    except ValueError:
        return False
    return True
