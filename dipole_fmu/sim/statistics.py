"""The statistics a run's summary needs, accumulated as the rows come (row by row or a block at a
time, the same numbers either way), over columns the caller declares (:class:`RunStatistics`)."""
from __future__ import annotations

import ctypes
import math

import numpy as np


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
    numbers either way): count, first and last row, the extremes of the input columns, their
    control effort ``integral u^2 dt`` (the recorded value held over each step, as the zero-order
    hold does), the number of changes of the branch columns and path lengths (the sum of the
    Euclidean distances between consecutive rows of a group of columns). Which columns are which is
    the caller's to say (:func:`dipole_fmu.analysis.loops.statistics_columns`: from the models'
    declarations).

    Parameters
    ----------
    columns : list of str
    inputs : sequence of str
        The columns of the commands a plant is driven by (a controller's u1, u2).
    branches : sequence of str
        The columns of a switching law's branch.
    paths : dict or None
        ``{name: [column, ...]}``: the position columns of each path (for a unicycle ``x``, ``y``).
    peaks : sequence of str
        Other columns whose extremes are kept (:meth:`extremes`; a wheel-limited plant's wheel speeds).
    """

    def __init__(self, columns, inputs=(), branches=(), paths=None, peaks=()):
        self.columns = list(columns)
        self.rows = 0
        self.first_time = self.last_time = None
        self.last = None
        self._inputs = sorted(self.columns.index(c) for c in inputs)
        self._extreme = self._inputs + [self.columns.index(c) for c in peaks if self.columns.index(c) not in self._inputs]
        self._switch = sorted(self.columns.index(c) for c in branches)
        self._paths = {name: [self.columns.index(c) for c in cols] for name, cols in (paths or {}).items()}
        # the accumulators, in arrays the compiled count_rows updates in place (native_loop.c; the
        # same operations as add's, row by row)
        self.minimum = np.full(len(self._extreme), math.inf)
        self.maximum = np.full(len(self._extreme), -math.inf)
        self.nan = np.zeros(len(self._extreme), dtype=np.dtype(ctypes.c_int))  # a NaN seen: the extremes are NaN
        self.switches = np.zeros(len(self._switch), dtype=np.dtype(ctypes.c_long))
        self.effort = np.zeros(len(self._inputs))
        self.length = np.zeros(len(self._paths))
        self._last_row = np.zeros(len(self.columns))  # add_block's row before its block, as floats
        self._tally = None

    def add(self, t, values):
        """Account for one recorded row."""
        if self.rows == 0:
            self.first_time = t
        else:
            last = self.last
            for j, i in enumerate(self._switch):
                if values[i] != last[i]:
                    self.switches[j] += 1
            dt = t - self.last_time
            for j, i in enumerate(self._inputs):
                self.effort[j] = float(self.effort[j]) + (last[i] * last[i]) * dt
            for j, cols in enumerate(self._paths.values()):
                d2 = 0.0
                for i in cols:
                    d = values[i] - last[i]
                    d2 += d * d
                self.length[j] = float(self.length[j]) + math.sqrt(d2)
        for j, i in enumerate(self._extreme):
            v = values[i]
            if v < self.minimum[j]:
                self.minimum[j] = v
            if v > self.maximum[j]:
                self.maximum[j] = v
            if v != v:
                self.nan[j] = 1
        self.rows += 1
        self.last_time, self.last = t, values  # the masters make a new row list for every point

    def add_block(self, times, block, integer_columns=()):
        """Account for consecutive rows at once, as :meth:`add` row by row would: ``times`` and
        ``block`` (rows x columns) float arrays, ``integer_columns`` the columns whose values are
        ints in the rows. In C where the compiled loop is (``count_rows``: row by row, the same
        operations); else with numpy (extremes keep the first of equal values, 0.0 and -0.0, as
        ``<`` does row by row; sums are added in the same order)."""
        m = len(times)
        if m == 0:
            return
        times = np.ascontiguousarray(times, dtype=float)
        block = np.ascontiguousarray(block, dtype=float)
        if self.rows == 0:
            self.first_time = float(times[0])
        else:
            self._last_row[:] = self.last  # (the row before the block, as floats)
        tally = self._compiled()
        if tally is not None:
            lib, t = tally
            t.rows, t.last_time = self.rows, 0.0 if self.last_time is None else self.last_time
            lib.count_rows(ctypes.byref(t), times.ctypes.data_as(ctypes.POINTER(ctypes.c_double)),
                           block.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), m)
        else:
            self._add_block_numpy(times, block)
        self.rows += m
        self.last_time, self.last = float(times[-1]), as_rows(block[-1:], integer_columns)[0]

    def tally(self):
        """The C :class:`~.loop_library.Tally` over these accumulators (``count_rows`` updates them
        in place), or None without the compiled library."""
        compiled = self._compiled()
        return compiled[1] if compiled else None

    def _compiled(self):
        """(the compiled loop's library, the Tally over these arrays), or None without the library."""
        if self._tally is None:
            from .loop_library import Tally, native_loop
            lib = native_loop()
            if lib is None:
                self._tally = False
                return None
            ints = np.dtype(ctypes.c_int)
            self._index = [np.asarray(self._inputs, dtype=ints), np.asarray(self._extreme, dtype=ints),
                           np.asarray(self._switch, dtype=ints),
                           np.asarray([0, *np.cumsum([len(c) for c in self._paths.values()], dtype=int)], dtype=ints),
                           np.asarray([i for c in self._paths.values() for i in c], dtype=ints)]
            inputs, extreme, switch, start, path_columns = (a.ctypes.data for a in self._index)
            self._tally = (lib, Tally(0, 0.0, len(self.columns), self._last_row.ctypes.data,
                                      len(self._inputs), inputs, self.effort.ctypes.data,
                                      len(self._extreme), extreme, self.minimum.ctypes.data, self.maximum.ctypes.data,
                                      self.nan.ctypes.data, len(self._switch), switch, self.switches.ctypes.data,
                                      len(self._paths), start, path_columns, self.length.ctypes.data))
        return self._tally or None

    def _add_block_numpy(self, times, block):
        if self.rows == 0:
            previous, t_before = block[:-1], times
        else:
            previous = np.vstack((self._last_row, block[:-1]))
            t_before = np.concatenate(([self.last_time], times))
        dt = np.diff(t_before)
        moved = block if self.rows else block[1:]
        for j, i in enumerate(self._switch):
            self.switches[j] += int(np.count_nonzero(moved[:, i] != previous[:, i]))
        for j, i in enumerate(self._inputs):
            held = previous[:, i]
            self.effort[j] = _running_sum(float(self.effort[j]), (held * held) * dt)
        for j, i in enumerate(self._extreme):
            column = block[:, i]
            nan = np.isnan(column)
            if nan.any():
                self.nan[j] = 1
                column = column[~nan]
            if column.size:
                low, high = column.min(), column.max()
                if low < self.minimum[j]:
                    self.minimum[j] = float(column[np.argmax(column == low)])
                if high > self.maximum[j]:
                    self.maximum[j] = float(column[np.argmax(column == high)])
        for j, cols in enumerate(self._paths.values()):
            d2 = np.zeros(len(moved))
            for i in cols:
                d = moved[:, i] - previous[:, i]
                d2 = d2 + d * d
            self.length[j] = _running_sum(float(self.length[j]), np.sqrt(d2))

    def final(self):
        """The last row by column name (empty before the first row)."""
        return dict(zip(self.columns, self.last)) if self.last is not None else {}

    def input_extremes(self):
        """``{column: {"min", "max", "max_abs"}}`` of the input columns."""
        return {c: e for c, e in self.extremes().items() if self.columns.index(c) in self._inputs}

    def extremes(self):
        """``{column: {"min", "max", "max_abs"}}`` of the input columns and the peak columns."""
        out = {}
        for j, i in enumerate(self._extreme if self.rows else ()):
            low, high = (math.nan, math.nan) if self.nan[j] else (float(self.minimum[j]), float(self.maximum[j]))
            out[self.columns[i]] = {"min": low, "max": high, "max_abs": max(abs(low), abs(high))}
        return out

    def control_effort(self):
        """``{column: integral of value^2 dt}`` of the input columns, up to the last row."""
        return {self.columns[i]: float(self.effort[j]) for j, i in enumerate(self._inputs)}

    def path_lengths(self):
        """``{name: length}`` of the paths."""
        return {name: float(self.length[j]) for j, name in enumerate(self._paths)}

    def branch_switches(self):
        """``{column: number of changes}`` of the branch columns."""
        return {self.columns[i]: int(self.switches[j]) for j, i in enumerate(self._switch)}
