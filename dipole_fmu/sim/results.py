"""Result files, streamed to disk as the run goes (CSV or Parquet), and kept in memory when asked:
:class:`ResultWriter`, which also feeds the run's statistics (:mod:`.statistics`); reading a result
back is :mod:`.reading`'s.

Both formats are written in blocks, each complete on disk before the next: a CSV in whole rows
(after every block the file ends on a complete row), Parquet as a folder of complete files, one a
block. A failure, an interrupt, a full disk or a kill leaves everything up to the last block
readable.  Nothing per step is kept in memory (unless asked, for tests and small runs): peak
memory does not depend on the length of the run.
"""
from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np

from ..errors import ResultWriteError
from ..files import replaced_atomically
from .preview import Preview
from .statistics import RunStatistics, as_rows


#: result formats, by the name ``[output] format`` and ``--format`` take
FORMATS = ("csv", "parquet")
#: the result file's name in a run's folder, by format
RESULT_NAMES = {"csv": "results.csv", "parquet": "results.parquet"}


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


class _ArrowBlocks:
    """Rows pending for a file that Arrow writes, one table a flush: rows from the Python loop
    (lists, the integers exact ints) and blocks from the compiled one (float arrays). ``time`` and
    Real columns become float64, Integer and Boolean columns int64 (UInt64 ones uint64)."""

    def __init__(self, path, columns, flush_every, unsigned=()):
        import pyarrow  # noqa: F401  (a missing pyarrow is said before the run, not at its first block)
        self.path = Path(path)
        self.columns = list(columns)
        #: the columns of UInt64 variables: uint64 (the others' integers are int64)
        self.unsigned = {self.columns.index(c) for c in unsigned}
        self.flush_every = flush_every or max(1024, self.BLOCK_VALUES // (len(self.columns) + 1))
        self.integer_columns = None  # known from the first rows
        self._pending, self._count = [], 0

    def rows(self, times, rows):
        if not rows:
            return
        if self.integer_columns is None:
            self.integer_columns = [i for i, v in enumerate(rows[0]) if isinstance(v, int)]
        self._add((times, rows, True))

    def block(self, times, block, integer_columns):
        if self.integer_columns is None:
            self.integer_columns = list(integer_columns)
        self._add((times, block, False))

    def _add(self, segment):
        self._pending.append(segment)
        self._count += len(segment[0])
        if self._count >= self.flush_every:
            self.flush()

    def _integers(self, i, values):
        """An integer column's values, exact: uint64 for a UInt64 variable (or values beyond int64
        that are not negative), else int64."""
        import pyarrow as pa
        kinds = [pa.uint64()] if i in self.unsigned else [pa.int64(), pa.uint64()]
        for kind in kinds:
            try:
                return pa.array(values, type=kind)
            except (OverflowError, pa.ArrowInvalid):
                pass
        raise ResultWriteError(f"{self.path}: a value of {self.columns[i]} ({max(values, key=abs)}) does not fit "
                               f"an {kinds[0]} column") from None

    def _table(self):
        """The pending rows as one pyarrow table (and none pending), or None."""
        if not self._count:
            return None
        import pyarrow as pa
        pending, self._pending, self._count = self._pending, [], 0
        width = len(self.columns)
        times = np.concatenate([np.asarray(t, dtype=float) for t, _, _ in pending])
        block = np.concatenate([np.array(v, dtype=float).reshape(len(v), width) if is_rows else v
                                for _, v, is_rows in pending])
        integer = set(self.integer_columns or ())

        def exact(i):  # an integer column's values: the ints of the rows (exact beyond 2^53), else the block's
            values = []
            for _, v, is_rows in pending:
                values += [row[i] for row in v] if is_rows else v[:, i].astype(np.int64).tolist()
            return self._integers(i, values)
        arrays = [_doubles(times)] + [exact(i) if i in integer else _doubles(block[:, i]) for i in range(width)]
        return pa.Table.from_arrays(arrays, names=["time"] + self.columns)


def _doubles(values):
    """A float64 Arrow array of a float array's values (its buffer: ``pyarrow.array`` of an ndarray
    would first import numpy.ma, 10 ms of a short run)."""
    import pyarrow as pa
    values = np.ascontiguousarray(values, dtype=np.float64)
    return pa.Array.from_buffers(pa.float64(), len(values), [None, pa.py_buffer(values)])


class _CsvFile(_ArrowBlocks):
    """``time`` and the columns as CSV, in whole rows, written in blocks: after every block the file
    ends on a complete row. The header is :mod:`csv`'s (RFC 4180 quoting where a name needs it), the
    values Arrow's (``pyarrow.csv``): the shortest text that reads back to the same double (``0.1``,
    ``-0``, ``1e+308``, ``5e-324``, ``nan``, ``inf``), integers as integers, at about a million rows
    of ten columns a second."""

    #: values (rows x columns) a block by default: 256 kB of doubles, about 600 kB of text (Arrow
    #: writes 0.7-0.8M rows of 10 columns a second from blocks of 1,000 to 50,000 rows alike)
    BLOCK_VALUES = 1 << 15

    def __init__(self, path, columns, flush_every, unsigned=()):
        super().__init__(path, columns, flush_every, unsigned)
        header = io.StringIO()
        csv.writer(header, lineterminator="\n").writerow(["time"] + self.columns)
        self._file = open(self.path, "wb")
        self._writing = None  # the block being written (a thread's future), at most one
        self._write(header.getvalue().encode())

    def flush(self):
        """Hand the pending rows to the writing thread (Arrow formats them without holding the GIL,
        beside the step loop), once the block before them is on disk; a failure of that block is
        raised here (the file cut back to its last whole row)."""
        self._wait()
        table = self._table()
        if table is not None:
            from concurrent.futures import ThreadPoolExecutor
            if not hasattr(self, "_thread"):
                self._thread = ThreadPoolExecutor(1, thread_name_prefix="csv-writer")
            self._writing = self._thread.submit(self._write_table, table)

    def _wait(self):
        writing, self._writing = self._writing, None
        if writing is not None:
            writing.result()  # (its OSError, if any)

    def _write_table(self, table):
        import pyarrow.csv as pcsv
        text = io.BytesIO()
        pcsv.write_csv(table, text, pcsv.WriteOptions(include_header=False, quoting_style="none"))
        self._write(text.getvalue())

    def _write(self, data):
        good = self._file.tell()
        try:
            self._file.write(data)
            self._file.flush()
        except OSError:
            try:
                self._file.truncate(good)
                self._file.close()
            except OSError:
                pass
            raise

    def close(self):
        try:
            if not self._file.closed:
                self.flush()
            self._wait()
        finally:
            if hasattr(self, "_thread"):
                self._thread.shutdown()
            if not self._file.closed:
                self._file.close()


class _ParquetParts(_ArrowBlocks):
    """``time`` and the columns as a Parquet dataset: a folder of complete Parquet files
    (``part-000000.parquet``, ...), one per block of rows, each written beside and renamed into
    place, so that a run that is killed leaves every block written before readable (a single file
    would be unreadable without its footer)."""

    #: values (rows x columns) a part by default: 8 MB of doubles, whatever the system's size
    BLOCK_VALUES = 1 << 20

    def __init__(self, path, columns, flush_every, unsigned=()):
        super().__init__(path, columns, flush_every, unsigned)
        self._part = 0
        if self.path.is_dir():
            for old in self.path.glob("part-*.parquet"):
                old.unlink()
        elif self.path.exists():
            self.path.unlink()
        self.path.mkdir(parents=True, exist_ok=True)

    def flush(self):
        table = self._table()
        if table is None:
            return
        import pyarrow.parquet as pq
        integer = [self.columns[i] for i in sorted(self.integer_columns or ())]
        name = self.path / f"part-{self._part:06d}.parquet"
        with replaced_atomically(name) as f:  # dictionaries only where values repeat (8x faster on doubles)
            pq.write_table(table, f, use_dictionary=integer)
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
        Rows per block written to the file (default: about 2^15 values a block for CSV, 2^20 a
        Parquet part: 5,461 and 174,762 rows of 5 columns).
    every : int
        Record every ``every``-th communication point (counted from the first) and always the last
        one (at :meth:`close`); the statistics see every point.
    format : str or None
        ``"csv"`` or ``"parquet"``; default: ``"parquet"`` when ``path`` ends in ``.parquet``.
    unsigned : sequence of str
        The columns of UInt64 variables (uint64 values; every other integer is an int64).
    statistics : dict or None
        The keyword arguments of the run's :class:`~.statistics.RunStatistics` (``inputs``,
        ``branches``, ``paths``, ``peaks``: which columns are which).
    preview : int or None
        Also keep :attr:`preview`, a :class:`~.preview.Preview` of the recorded rows for figures
        (at least this many buckets of rows, each with its extremes; bounded memory).
    """

    def __init__(self, path, columns, keep=None, flush_every=None, every=1, format=None, unsigned=(),
                 statistics=None, preview=None):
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
        self.stats = RunStatistics(self.columns, **(statistics or {}))
        self._memory = _Memory() if self.keep else None
        self._file = None
        if self.path is not None:
            try:
                if format == "parquet":
                    self._file = _ParquetParts(self.path, self.columns, flush_every, unsigned)
                else:
                    self._file = _CsvFile(self.path, self.columns, flush_every, unsigned)
            except OSError as exc:
                raise ResultWriteError(f"{self.path}: cannot write: {exc.strerror or exc}") from None
        #: the recorded rows' extremes for figures (with ``preview``), else None
        self.preview = None if preview is None else Preview(len(self.columns), preview)
        self._sinks = [s for s in (self._memory, self._file, self.preview) if s is not None]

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
