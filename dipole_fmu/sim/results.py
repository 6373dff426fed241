"""Result files: streamed to disk as the run goes (CSV or Parquet), the running statistics the
summary needs, and reading a result back into arrays (:func:`read_results`).

Both formats are written in blocks, each complete on disk before the next: a CSV in whole rows
(after every block the file ends on a complete row), Parquet as a folder of complete files, one a
block. A failure, an interrupt, a full disk or a kill leaves everything up to the last block
readable.  Nothing per step is kept in memory (unless asked, for tests and small runs): peak
memory does not depend on the length of the run.  The summary JSON is written atomically.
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
from typing import NamedTuple

import numpy as np


class ResultWriteError(RuntimeError):
    """A result file could not be written (disk full, no permission); one line naming the file
    and the time reached.  The command line exits with its own status (4) for it."""


#: result formats, by the name ``[output] format`` and ``--format`` take
FORMATS = ("csv", "parquet")
#: the result file's name in a run's folder, by format
RESULT_NAMES = {"csv": "results.csv", "parquet": "results.parquet"}


def as_rows(block, integer_columns):
    """Rows of a float array as lists, ints in ``integer_columns`` (the rows' types in the Python loop)."""
    rows = block.tolist()
    if integer_columns:
        for row in rows:
            for i in integer_columns:
                row[i] = int(row[i])
    return rows


def _running_sum(total, terms):
    """``total + terms[0] + terms[1] + ...`` added left to right (as row by row does: the same bits
    whatever the chunks)."""
    if len(terms) == 0:
        return total
    return float(np.cumsum(np.concatenate(([total], terms)))[-1])


class RunStatistics:
    """What the summary needs, accumulated row by row or a block of rows at a time (the same
    numbers either way): count, first and last row, the extremes of the input columns (``*.u1``,
    ``*.u2``), their control effort ``integral u^2 dt`` (the recorded value held over each step,
    as the zero-order hold does), the number of changes of the branch columns and path lengths
    (the sum of the Euclidean distances between consecutive rows of a group of columns).

    Parameters
    ----------
    columns : list of str
    paths : dict or None
        ``{name: [column, ...]}``: the position columns of each path (for a unicycle ``x``, ``y``).
    peaks : sequence of str
        Other columns whose extremes are kept (:meth:`extremes`; a wheel-limited plant's wheel speeds).
    """

    def __init__(self, columns, paths=None, peaks=()):
        self.columns = list(columns)
        self.rows = 0
        self.first_time = self.last_time = None
        self.last = None
        self._inputs = [i for i, c in enumerate(self.columns) if c.endswith((".u1", ".u2"))]
        self._extreme = self._inputs + [self.columns.index(c) for c in peaks if self.columns.index(c) not in self._inputs]
        self._switch = [i for i, c in enumerate(self.columns) if c.endswith(".branch")]
        self.minimum = {i: math.inf for i in self._extreme}
        self.maximum = {i: -math.inf for i in self._extreme}
        self.nan = set()  # input columns that held a NaN: their extremes are NaN
        self.switches = {i: 0 for i in self._switch}
        self.effort = {i: 0.0 for i in self._inputs}
        self.paths = {name: [self.columns.index(c) for c in cols] for name, cols in (paths or {}).items()}
        self.length = {name: 0.0 for name in self.paths}

    def add(self, t, values):
        """Account for one recorded row."""
        if self.rows == 0:
            self.first_time = t
        else:
            last = self.last
            for i in self._switch:
                if values[i] != last[i]:
                    self.switches[i] += 1
            dt = t - self.last_time
            for i in self._inputs:
                self.effort[i] += (last[i] * last[i]) * dt
            for name, cols in self.paths.items():
                d2 = 0.0
                for i in cols:
                    d = values[i] - last[i]
                    d2 += d * d
                self.length[name] += math.sqrt(d2)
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

    def add_block(self, times, block, integer_columns=()):
        """Account for consecutive rows at once, as :meth:`add` row by row would: ``times`` and
        ``block`` (rows x columns) float arrays, ``integer_columns`` the columns whose values are
        ints in the rows. Extremes keep the first of equal values (0.0 and -0.0), as ``<`` does row
        by row; sums are added in the same order."""
        m = len(times)
        if m == 0:
            return
        times = np.asarray(times, dtype=float)
        if self.rows == 0:
            self.first_time = float(times[0])
            previous, t_before = block[:-1], times
        else:
            previous = np.vstack((np.asarray(self.last, dtype=float), block[:-1]))
            t_before = np.concatenate(([self.last_time], times))
        dt = np.diff(t_before)
        moved = block if self.rows else block[1:]
        for i in self._switch:
            self.switches[i] += int(np.count_nonzero(moved[:, i] != previous[:, i]))
        for i in self._inputs:
            held = previous[:, i]
            self.effort[i] = _running_sum(self.effort[i], (held * held) * dt)
        for i in self._extreme:
            column = block[:, i]
            nan = np.isnan(column)
            if nan.any():
                self.nan.add(i)
                column = column[~nan]
            if column.size:
                low, high = column.min(), column.max()
                if low < self.minimum[i]:
                    self.minimum[i] = float(column[np.argmax(column == low)])
                if high > self.maximum[i]:
                    self.maximum[i] = float(column[np.argmax(column == high)])
        for name, cols in self.paths.items():
            d2 = np.zeros(len(moved))
            for i in cols:
                d = moved[:, i] - previous[:, i]
                d2 = d2 + d * d
            self.length[name] = _running_sum(self.length[name], np.sqrt(d2))
        self.rows += m
        self.last_time, self.last = float(times[-1]), as_rows(block[-1:], integer_columns)[0]

    def final(self):
        """The last row by column name (empty before the first row)."""
        return dict(zip(self.columns, self.last)) if self.last is not None else {}

    def input_extremes(self):
        """``{column: {"min", "max", "max_abs"}}`` of the input columns."""
        return {c: e for c, e in self.extremes().items() if self.columns.index(c) in self._inputs}

    def extremes(self):
        """``{column: {"min", "max", "max_abs"}}`` of the input columns and the peak columns."""
        out = {}
        for i in self._extreme if self.rows else ():
            low, high = (math.nan, math.nan) if i in self.nan else (self.minimum[i], self.maximum[i])
            out[self.columns[i]] = {"min": low, "max": high, "max_abs": max(abs(low), abs(high))}
        return out

    def control_effort(self):
        """``{column: integral of value^2 dt}`` of the input columns, up to the last row."""
        return {self.columns[i]: self.effort[i] for i in self._inputs}

    def path_lengths(self):
        """``{name: length}`` of the paths."""
        return dict(self.length)

    def branch_switches(self):
        """``{column: number of changes}`` of the branch columns."""
        return {self.columns[i]: self.switches[i] for i in self._switch}


class _Memory:
    """The recorded rows kept in memory: blocks as arrays, materialized as lists when asked."""

    def __init__(self):
        self.segments = []  # (times, rows) lists, or (times, block, integer columns) arrays
        self._lists = ([], [])

    def rows(self, times, rows):
        self.segments.append((times, rows))

    def block(self, times, block, integer_columns):
        self.segments.append((times, block, integer_columns))

    def lists(self):
        times, rows = self._lists
        for segment in self.segments:
            if len(segment) == 2:
                times.extend(segment[0])
                rows.extend(segment[1])
            else:
                times.extend(np.asarray(segment[0], dtype=float).tolist())
                rows.extend(as_rows(segment[1], segment[2]))
        self.segments = []
        return self._lists

    def flush(self):
        pass

    def close(self):
        pass


class _CsvFile:
    """``time`` and the columns as CSV, in whole rows (RFC 4180 quoting, by :mod:`csv`), values as
    Python's ``repr`` (they read back to the same doubles), written in blocks: after every block the
    file ends on a complete row."""

    def __init__(self, path, columns, flush_every):
        self.path = Path(path)
        self.flush_every = flush_every or 2000
        self._pending = 0
        self._buffer = io.StringIO()
        self._csv = csv.writer(self._buffer, lineterminator="\n")
        self._csv.writerow(["time"] + list(columns))
        self._file = open(self.path, "w", newline="", encoding="utf-8")
        self.flush()

    def rows(self, times, rows):
        writerow = self._csv.writerow
        for t, values in zip(times, rows):
            writerow([repr(t)] + [repr(v) for v in values])
        self._pending += len(rows)
        if self._pending >= self.flush_every:
            self.flush()

    def block(self, times, block, integer_columns):
        times = np.asarray(times, dtype=float)
        for start in range(0, len(times), self.flush_every):  # as text a slice at a time (bounded memory)
            stop = start + self.flush_every
            self.rows(times[start:stop].tolist(), as_rows(block[start:stop], integer_columns))

    def flush(self):
        """Write the buffered rows; on failure, cut the file back to its last whole row."""
        text = self._buffer.getvalue()
        self._buffer.seek(0)
        self._buffer.truncate()
        self._pending = 0
        good = self._file.tell()
        try:
            self._file.write(text)
            self._file.flush()
        except OSError:
            try:
                self._file.truncate(good)
                self._file.close()
            except OSError:
                pass
            self._file = None
            raise

    def close(self):
        if self._file is not None:
            try:
                self.flush()
            finally:
                if self._file is not None:
                    self._file.close()
                    self._file = None


class _ParquetParts:
    """``time`` and the columns as a Parquet dataset: a folder of complete Parquet files
    (``part-000000.parquet``, ...), one per block of rows, each written beside and renamed into
    place, so that a run that is killed leaves every block written before readable (a single file
    would be unreadable without its footer). ``time`` and Real columns are float64, Integer and
    Boolean columns int64."""

    #: values (rows x columns) per part by default: 8 MB of doubles, whatever the system's size
    PART_VALUES = 1 << 20

    def __init__(self, path, columns, flush_every, unsigned=()):
        import pyarrow  # noqa: F401  (a missing pyarrow is said before the run, not at its first block)
        self.path = Path(path)
        self.columns = list(columns)
        #: the columns of UInt64 variables: uint64 (the others' integers are int64)
        self.unsigned = {self.columns.index(c) for c in unsigned}
        self.flush_every = flush_every or max(1024, self.PART_VALUES // (len(self.columns) + 1))
        self.integer_columns = None  # known from the first rows
        self._pending, self._count, self._part = [], 0, 0
        if self.path.is_dir():
            for old in self.path.glob("part-*.parquet"):
                old.unlink()
        elif self.path.exists():
            self.path.unlink()
        self.path.mkdir(parents=True, exist_ok=True)

    def rows(self, times, rows):
        if not rows:
            return
        if self.integer_columns is None:
            self.integer_columns = [i for i, v in enumerate(rows[0]) if isinstance(v, int)]
        # the integers as the ints they are (a double holds them exactly only up to 2^53)
        exact = {i: [row[i] for row in rows] for i in self.integer_columns}
        self._add(np.asarray(times, dtype=float), np.array(rows, dtype=float).reshape(len(rows), len(self.columns)),
                  exact)

    def block(self, times, block, integer_columns):
        if self.integer_columns is None:
            self.integer_columns = list(integer_columns)
        self._add(np.asarray(times, dtype=float), block)

    def _integers(self, i, values):
        import pyarrow as pa
        kind = pa.uint64() if i in self.unsigned else pa.int64()
        try:
            return pa.array(values, type=kind)
        except (OverflowError, pa.ArrowInvalid):
            raise ResultWriteError(f"{self.path}: a value of {self.columns[i]} does not fit a Parquet {kind} column "
                                   "(write CSV instead: [output] format = \"csv\")") from None

    def _add(self, times, block, exact=None):
        self._pending.append((times, block, exact))
        self._count += len(times)
        if self._count >= self.flush_every:
            self.flush()

    def flush(self):
        if not self._count:
            return
        import pyarrow as pa
        import pyarrow.parquet as pq
        pending = self._pending
        times = np.concatenate([t for t, _, _ in pending])
        block = np.concatenate([b for _, b, _ in pending])
        self._pending, self._count = [], 0
        integer = set(self.integer_columns or ())

        def exact(i):  # an integer column's values: the ints of the rows, else the block's
            values = []
            for _, b, ints in pending:
                values += ints[i] if ints is not None else b[:, i].astype(np.int64).tolist()
            return self._integers(i, values)
        arrays = [pa.array(times)] + [exact(i) if i in integer else pa.array(block[:, i])
                                      for i in range(len(self.columns))]
        table = pa.Table.from_arrays(arrays, names=["time"] + self.columns)
        name = self.path / f"part-{self._part:06d}.parquet"
        with replaced_atomically(name) as f:  # dictionaries only where values repeat (8x faster on doubles)
            pq.write_table(table, f, use_dictionary=[self.columns[i] for i in sorted(integer)])
        self._part += 1

    def close(self):
        self.flush()


class ResultWriter:
    """Record ``time`` and the recorded variables, row by row or a block at a time: streamed to a
    file (CSV or Parquet) and/or kept in memory, with the run's statistics.

    Parameters
    ----------
    path : path-like or None
        The result file (CSV) or folder (Parquet); None writes no file.
    columns : list of str
        Column names after ``time`` (``component.variable``).
    keep : bool or None
        Also keep every recorded row in memory (:attr:`times`, :attr:`rows`, :meth:`arrays`);
        default: only when there is no file.
    flush_every : int or None
        Rows per block written to the file (default 2000 for CSV; for Parquet about 2^20 values a
        part, 174,762 rows of 5 columns).
    every : int
        Record every ``every``-th communication point (counted from the first) and always the last
        one (at :meth:`close`); the statistics see every point.
    format : str or None
        ``"csv"`` or ``"parquet"``; default: ``"parquet"`` when ``path`` ends in ``.parquet``.
    paths : dict or None
        Position columns of the paths whose lengths the statistics measure (:class:`RunStatistics`).
    unsigned : sequence of str
        The columns of UInt64 variables (Parquet stores them as uint64, every other integer as int64).
    peaks : sequence of str
        Columns whose extremes the statistics keep besides the inputs' (:class:`RunStatistics`).
    """

    def __init__(self, path, columns, keep=None, flush_every=None, every=1, format=None, paths=None, unsigned=(),
                 peaks=()):
        self.columns = list(columns)
        self.every = int(every)
        self._seen = 0
        self._unrecorded = None  # the last point seen, when it was not recorded
        self.path = None if path is None else Path(path)
        if format is None:
            format = "parquet" if self.path is not None and self.path.suffix == ".parquet" else "csv"
        if format not in FORMATS:
            raise ValueError(f"result format {format!r} is not one of {', '.join(FORMATS)}")
        self.format = format
        self.keep = path is None if keep is None else keep
        self.stats = RunStatistics(self.columns, paths, peaks)
        self._memory = _Memory() if self.keep else None
        self._file = None
        if self.path is not None:
            try:
                if format == "parquet":
                    self._file = _ParquetParts(self.path, self.columns, flush_every, unsigned)
                else:
                    self._file = _CsvFile(self.path, self.columns, flush_every)
            except OSError as exc:
                raise ResultWriteError(f"{self.path}: cannot write: {exc.strerror or exc}") from None
        self._sinks = [s for s in (self._memory, self._file) if s is not None]

    @property
    def times(self):
        """The recorded times kept in memory (``keep``), a list."""
        return self._memory.lists()[0] if self._memory is not None else []

    @property
    def rows(self):
        """The recorded rows kept in memory (``keep``), lists in the rows' types."""
        return self._memory.lists()[1] if self._memory is not None else []

    def row(self, t, values):
        """Append one communication point (recorded if it is an ``every``-th one)."""
        self.stats.add(t, values)
        self._seen += 1
        if (self._seen - 1) % self.every:
            self._unrecorded = ([t], [values])
            return
        self._unrecorded = None
        self._to_sinks("rows", [t], [values])

    def block(self, times, block, integer_columns=()):
        """Append consecutive communication points at once (what :meth:`row` does for each):
        ``times`` and ``block`` (rows x columns) float arrays, ``integer_columns`` the columns whose
        values are ints (Integer, Boolean)."""
        self.stats.add_block(times, block, integer_columns)
        every, seen = self.every, self._seen
        self._seen += len(times)
        if every == 1:
            self._to_sinks("block", times, block, integer_columns)
            self._unrecorded = None
            return
        first = (-seen) % every
        self._to_sinks("block", times[first::every], block[first::every], integer_columns)
        last = len(times) - 1
        self._unrecorded = None if (seen + last) % every == 0 else \
            ([float(times[last])], as_rows(block[last:], integer_columns))

    def _to_sinks(self, kind, *args):
        if len(args[0]) == 0:
            return
        for sink in self._sinks:
            self._guard(getattr(sink, kind), *args)

    def _guard(self, write, *args):
        try:
            write(*args)
        except OSError as exc:
            self._file_failed(exc)

    def _file_failed(self, exc):
        self._sinks = [s for s in self._sinks if s is not self._file]
        self._file = None
        when = f" after t = {self.stats.last_time!r}" if self.stats.last_time is not None else ""
        raise ResultWriteError(f"{self.path}: cannot write{when}: {exc.strerror or exc}; the file "
                               "keeps the rows up to its last complete block") from None

    def close(self):
        """Record the last point if decimation skipped it, write what is buffered and close the file
        (a CSV ends on a complete row; a Parquet folder holds complete files only)."""
        if self._unrecorded is not None:
            last, self._unrecorded = self._unrecorded, None
            self._to_sinks("rows", *last)
        if self._file is not None:
            sink = self._file
            self._sinks = [s for s in self._sinks if s is not sink]
            self._file = None
            try:
                sink.close()
            except OSError as exc:
                self._file = sink
                self._file_failed(exc)

    def arrays(self):
        """``(t, data)`` of the rows kept in memory (``keep=True``)."""
        if not self.keep:
            raise ValueError("the rows were streamed to the file, not kept: read_results(path)")
        times, rows = self._memory.lists()
        t = np.array(times, dtype=float)
        data = np.array(rows, dtype=float).reshape(len(rows), len(self.columns))
        return t, {c: data[:, i] for i, c in enumerate(self.columns)}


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
    """
    path = Path(path)
    if path.is_dir() or path.suffix == ".parquet":
        return _read_parquet(path, max_rows)
    return _read_csv(path, max_rows)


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
    arrays = [c.to_numpy() for c in table.columns]
    return Results(arrays[0].astype(float), dict(zip(names[1:], arrays[1:])), every)


def _read_csv(path, max_rows):
    with open(path, newline="", encoding="utf-8") as f:
        header = next(csv.reader(f))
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
