"""Result files: a CSV streamed to disk as the run goes, the running statistics the summary
needs, and reading the CSV back for figures.

The CSV is written in whole rows (RFC 4180 quoting, by :mod:`csv`), in blocks; after every block
the file ends on a complete row, so a failure, an interrupt or a full disk leaves a valid,
truncated file.  Nothing per step is kept in memory (unless asked, for tests and small runs):
peak memory does not depend on the length of the run.  The summary JSON is written atomically.
"""
from __future__ import annotations

import csv
import io
import json
import math
import os
import tempfile
from contextlib import contextmanager
from pathlib import Path

import numpy as np


class ResultWriteError(RuntimeError):
    """A result file could not be written (disk full, no permission); one line naming the file
    and the time reached.  The command line exits with its own status (4) for it."""


class RunStatistics:
    """What the summary needs, accumulated row by row: count, first and last row, the extremes
    of the input columns (``*.u1``, ``*.u2``) and the number of changes of the branch columns."""

    def __init__(self, columns):
        self.columns = list(columns)
        self.rows = 0
        self.first_time = self.last_time = None
        self.last = None
        self._extreme = [i for i, c in enumerate(self.columns) if c.endswith((".u1", ".u2"))]
        self._switch = [i for i, c in enumerate(self.columns) if c.endswith(".branch")]
        self.minimum = {i: math.inf for i in self._extreme}
        self.maximum = {i: -math.inf for i in self._extreme}
        self.nan = set()  # input columns that held a NaN: their extremes are NaN
        self.switches = {i: 0 for i in self._switch}

    def add(self, t, values):
        """Account for one recorded row."""
        if self.rows == 0:
            self.first_time = t
        else:
            for i in self._switch:
                if values[i] != self.last[i]:
                    self.switches[i] += 1
        for i in self._extreme:
            v = values[i]
            if v < self.minimum[i]:
                self.minimum[i] = v
            if v > self.maximum[i]:
                self.maximum[i] = v
            if v != v:
                self.nan.add(i)
        self.rows += 1
        self.last_time, self.last = t, values  # the masters make a new row list for every point

    def add_block(self, times, block, rows):
        """Account for consecutive rows at once, as :meth:`add` row by row would: ``block`` is their
        values as a float array (rows x columns), ``rows`` the same rows as lists (the last one is
        kept). Extremes keep the first of equal values (0.0 and -0.0), as ``<`` does row by row."""
        m = len(times)
        if m == 0:
            return
        if self.rows == 0:
            self.first_time = times[0]
        for i in self._switch:
            column = block[:, i]
            self.switches[i] += int(np.count_nonzero(column[1:] != column[:-1]))
            if self.rows and column[0] != self.last[i]:
                self.switches[i] += 1
        for i in self._extreme:
            column = block[:, i]
            finite = np.isnan(column)
            if finite.any():
                self.nan.add(i)
                column = column[~finite]
            if column.size:
                low, high = column.min(), column.max()
                if low < self.minimum[i]:
                    self.minimum[i] = float(column[np.argmax(column == low)])
                if high > self.maximum[i]:
                    self.maximum[i] = float(column[np.argmax(column == high)])
        self.rows += m
        self.last_time, self.last = times[-1], rows[-1]

    def final(self):
        """The last row by column name (empty before the first row)."""
        return dict(zip(self.columns, self.last)) if self.last is not None else {}

    def input_extremes(self):
        """``{column: {"min", "max", "max_abs"}}`` of the input columns."""
        out = {}
        for i in self._extreme if self.rows else ():
            low, high = (math.nan, math.nan) if i in self.nan else (self.minimum[i], self.maximum[i])
            out[self.columns[i]] = {"min": low, "max": high, "max_abs": max(abs(low), abs(high))}
        return out

    def branch_switches(self):
        """``{column: number of changes}`` of the branch columns."""
        return {self.columns[i]: self.switches[i] for i in self._switch}


class ResultWriter:
    """Write ``time`` and the recorded variables to CSV, row by row, and keep the statistics.

    Parameters
    ----------
    path : path-like or None
        CSV file; None writes no file.
    columns : list of str
        Column names after ``time`` (``component.variable``).
    keep : bool or None
        Also keep every row in memory (:attr:`times`, :attr:`rows`, :meth:`arrays`); default:
        only when there is no file.
    flush_every : int
        Rows per block written to the file.
    every : int
        Record every ``every``-th communication point (counted from the first) and always the last
        one (at :meth:`close`); the statistics see every point.
    """

    def __init__(self, path, columns, keep=None, flush_every=2000, every=1):
        self.columns = list(columns)
        self.every = int(every)
        self._seen = 0
        self._unrecorded = None  # the last point seen, when it was not recorded
        self.path = None if path is None else Path(path)
        self.keep = path is None if keep is None else keep
        self.times, self.rows = [], []
        self.stats = RunStatistics(self.columns)
        self._flush_every = flush_every
        self._pending = 0
        self._buffer = io.StringIO()
        self._csv = csv.writer(self._buffer, lineterminator="\n")
        self._file = None
        if self.path is not None:
            self._file = open(self.path, "w", newline="", encoding="utf-8")
            self._csv.writerow(["time"] + self.columns)
            self._write_block()

    def row(self, t, values):
        """Append one communication point (recorded if it is an ``every``-th one)."""
        self.stats.add(t, values)
        self._seen += 1
        if (self._seen - 1) % self.every:
            self._unrecorded = (t, values)
            return
        self._unrecorded = None
        self._record(t, values)

    def block(self, times, block, rows):
        """Append consecutive communication points at once (what :meth:`row` does for each):
        ``block`` their values as a float array, ``rows`` the same as lists in the rows' types."""
        self.stats.add_block(times, block, rows)
        every, seen = self.every, self._seen
        self._seen += len(times)
        if every == 1:
            if self.keep and self._file is None:
                self.times.extend(times)
                self.rows.extend(rows)
                self._unrecorded = None
                return
            picked = range(len(times))
        else:
            picked = range((-seen) % every, len(times), every)
        for i in picked:
            self._record(times[i], rows[i])
        last = len(times) - 1
        self._unrecorded = None if (seen + last) % every == 0 else (times[last], rows[last])

    def _record(self, t, values):
        if self.keep:
            self.times.append(t)
            self.rows.append(values)
        if self._file is not None:
            self._csv.writerow([repr(t)] + [repr(v) for v in values])
            self._pending += 1
            if self._pending >= self._flush_every:
                self._write_block()

    def _write_block(self):
        """Write the buffered rows; on failure, cut the file back to its last whole row."""
        text = self._buffer.getvalue()
        self._buffer.seek(0)
        self._buffer.truncate()
        self._pending = 0
        good = self._file.tell()
        try:
            self._file.write(text)
            self._file.flush()
        except OSError as exc:
            try:
                self._file.truncate(good)
                self._file.close()
            except OSError:
                pass
            self._file = None
            when = f" after t = {self.stats.last_time!r}" if self.stats.last_time is not None else ""
            raise ResultWriteError(f"{self.path}: cannot write{when}: {exc.strerror or exc}; the file "
                                   "keeps the rows up to its last complete one") from None

    def close(self):
        """Record the last point if decimation skipped it, write what is buffered and close the CSV
        file (it ends on a complete row)."""
        if self._unrecorded is not None:
            last, self._unrecorded = self._unrecorded, None
            if self._file is not None or self.keep:
                self._record(*last)
        if self._file is not None:
            try:
                self._write_block()
            finally:
                if self._file is not None:
                    self._file.close()
                    self._file = None

    def arrays(self):
        """``(t, data)`` of the rows kept in memory (``keep=True``)."""
        if not self.keep:
            raise ValueError("the rows were streamed to the file, not kept: read_results(path)")
        t = np.array(self.times)
        data = np.array(self.rows, dtype=float).reshape(len(self.rows), len(self.columns))
        return t, {c: data[:, i] for i, c in enumerate(self.columns)}


def read_results(path, max_rows=200_000):
    """Read a result CSV back, every n-th row so that at most ``max_rows`` (and the last) come back.

    Memory is bounded by ``max_rows``, whatever the length of the run.

    Returns
    -------
    (numpy.ndarray, dict, int)
        Times, columns by name, and the decimation n (1: every row).
    """
    with open(path, newline="", encoding="utf-8") as f:
        header = next(csv.reader(f))
        total = sum(1 for _ in f)
    every = max(1, math.ceil(total / max_rows))
    keep = range(0, total, every)
    table = np.empty((len(keep) + (1 if total and (total - 1) % every else 0), len(header)))
    with open(path, newline="", encoding="utf-8") as f:
        reader = csv.reader(f)
        next(reader)
        i = 0
        for k, row in enumerate(reader):
            if k % every == 0 or k == total - 1:
                table[i] = [float(v) for v in row]
                i += 1
    return table[:, 0], {c: table[:, j + 1] for j, c in enumerate(header[1:])}, every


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
