"""A run's rows for its figures, bounded whatever the run's length: :class:`Preview`.

Up to :attr:`Preview.RAW_ROWS` rows it keeps them all. Beyond, the rows are cut, as they come,
into buckets of consecutive rows; of each bucket the preview keeps its first and last row and, for
every column, the rows of its minimum and maximum (the M4 decimation of line charts: a line drawn
through the kept rows covers the same pixels as the line through all of them, at any resolution
coarser than a bucket). When the buckets reach twice :attr:`Preview.buckets`, neighbours merge two
by two and new buckets hold twice as many rows, so the preview holds between ``buckets`` and ``2
buckets`` buckets: memory and the figures' cost do not grow with the run.
"""
from __future__ import annotations

import numpy as np


class Preview:
    """The bounded extract of a run's rows that keeps every bucket's extremes.

    Parameters
    ----------
    n_columns : int
        Values a row (besides its time).
    buckets : int
        The preview holds at least this many buckets (once the run has as many rows) and fewer than twice.
    """

    #: runs of up to this many rows are kept whole
    RAW_ROWS = 1 << 15

    def __init__(self, n_columns, buckets=1024):
        self.width = n_columns + 1  # the time, then the values
        self.buckets = int(buckets)
        #: rows a bucket (for the rows to come); 0 while every row is kept
        self.size = 0
        self._raw = []
        #: rows seen
        self.count = 0
        self._kept = []  # arrays (buckets, 2 + 2 n_columns, width): each bucket's kept rows
        self._n_buckets = 0
        self._partial = np.empty((0, self.width))  # the rows of the bucket being filled
        self._pending = []  # rows of the Python loop, as lists, until there are enough for a block

    def rows(self, times, rows):
        """Rows of the Python loop (lists)."""
        self._pending += [[t, *values] for t, values in zip(times, rows)]
        if len(self._pending) >= 1024:
            self._flush_pending()

    def block(self, times, block, integer_columns=()):
        """Consecutive rows at once: ``times`` and ``block`` (rows x values) arrays."""
        self._flush_pending()
        data = np.empty((len(times), self.width))
        data[:, 0], data[:, 1:] = times, block
        self._add(data)

    def _flush_pending(self):
        if self._pending:
            rows, self._pending = self._pending, []
            self._add(np.array(rows, dtype=float).reshape(len(rows), self.width))

    def _add(self, data):
        self.count += len(data)
        if self.size == 0:  # every row kept, until there are too many
            self._raw.append(data)
            if self.count <= self.RAW_ROWS:
                return
            data, self._raw, self.size = np.concatenate(self._raw), [], 1
            while len(data) // self.size >= 2 * self.buckets:  # between buckets and 2 buckets buckets
                self.size *= 2
        if len(self._partial):
            data = np.concatenate([self._partial, data])
        while len(data) >= self.size:
            room = max(2 * self.buckets - self._n_buckets, 1)  # buckets of this size before a merge
            whole = min(len(data) // self.size, room)
            full = data[:whole * self.size].reshape(whole, self.size, self.width)
            self._kept.append(_extremes(full))
            self._n_buckets += whole
            data = data[whole * self.size:]
            if self._n_buckets >= 2 * self.buckets:
                self._merge()
        self._partial = data.copy()

    def _merge(self):
        kept = np.concatenate(self._kept) if len(self._kept) > 1 else self._kept[0]
        pairs = len(kept) // 2
        merged = _extremes(kept[:2 * pairs].reshape(pairs, 2 * kept.shape[1], self.width))
        self._kept = [merged] + ([kept[2 * pairs:]] if len(kept) % 2 else [])
        self._n_buckets = len(merged) + len(kept) % 2
        self.size *= 2

    def close(self):
        self._flush_pending()

    def arrays(self):
        """``(t, values)``: the kept rows in time order, each once (a rows x values array)."""
        self._flush_pending()
        parts = self._raw + [k.reshape(-1, self.width) for k in self._kept] + [self._partial]
        data = np.concatenate(parts) if parts else np.empty((0, self.width))
        _, first = np.unique(data[:, 0], return_index=True)  # (the rows' times increase: one row each)
        data = data[first]
        return data[:, 0].copy(), data[:, 1:].copy()


def _extremes(buckets):
    """Of each bucket (buckets x rows x width), its first and last row and the rows of each value
    column's minimum and maximum (a NaN's row where there is one), in time order:
    buckets x (2 + 2 (width - 1)) x width."""
    n, size, width = buckets.shape
    values = buckets[:, :, 1:]
    picks = [np.zeros((n, 1), dtype=np.intp), np.full((n, 1), size - 1, dtype=np.intp),
             np.argmin(values, axis=1), np.argmax(values, axis=1)]
    index = np.sort(np.concatenate(picks, axis=1), axis=1)
    return np.take_along_axis(buckets, index[:, :, None], axis=1)
