"""The statistics a run's summary needs, accumulated as the rows come (row by row or a block at a
time, the same numbers either way), over columns the caller declares (:class:`RunStatistics`)."""
from __future__ import annotations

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
