"""Why a run stops: its statuses, and the stop condition on a scenario's goal.

A master calls its stop condition ``test(t, values)`` after each recorded row (True: the goal is
reached; a :class:`RunStatus` string: the run ends with that status). Two optional parts let the
compiled loop skip the per-row Python call without changing a result: ``prefilter`` (a
:class:`GoalPrefilter`), which the C loop evaluates on every row, handing over only rows that could
reach the goal; and ``scan(block)``, which takes a block of rows the C loop found far from the goal
into account at once and says where the test itself must look (a stall). The test on the rows it is
handed stays the exact one, so both loops end on the same row with the same status.
"""
from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np


class RunStatus:
    """Why a run ended."""

    COMPLETED, GOAL_REACHED, FAILED, INTERRUPTED = "completed", "goal reached", "failed", "interrupted"
    #: the stop condition said the run cannot move any more (its inputs zero, its state unchanged)
    STALLED = "stalled"


class RunEnding:
    """How a master's run ends (the fixed-step masters and the continuous one): its :attr:`status`
    and :attr:`message`."""

    #: a ``time.perf_counter()`` value after which the run stops, its stop request ``"timeout"`` (a
    #: sweep point's time limit), or None; seen where a stop request is (between the compiled loop's
    #: chunks, ~10 ms; every step of the Python loop)
    deadline = None

    def _expired(self):
        """Whether the run is to stop now: a stop request, or the :attr:`deadline` passed (which
        becomes the stop request ``"timeout"``)."""
        if self.stop_requested is None and self.deadline is not None and time.perf_counter() >= self.deadline:
            self.stop_requested = "timeout"
        return self.stop_requested is not None

    def _stopped(self, outcome):
        """The run ends on its stop condition: ``True`` is the goal reached, a string a
        :class:`RunStatus` of its own (``STALLED``), with the condition's ``message``."""
        self.status = outcome if isinstance(outcome, str) else RunStatus.GOAL_REACHED  # (any true value: the goal)
        if self.status != RunStatus.GOAL_REACHED:
            self.message = getattr(self.stop_condition, "message", "") or self.message
        return self.status

    def _interrupted(self, t):
        """A stop request (a signal, a time limit: ``stop_requested``) ends the run at t."""
        self.status = RunStatus.INTERRUPTED
        self.message = f"interrupted ({self.stop_requested}) at t={t:.9g}"
        return self.status

    def _keyboard_interrupt(self):
        self.status = RunStatus.INTERRUPTED
        self.message = f"interrupted (KeyboardInterrupt) at t={self.last_time!r}"
        return self.status


class GoalPrefilter(NamedTuple):
    """What the compiled loop tests on every row (``native_loop.c``'s ``near_goal``): a row is handed
    to the exact test unless it is clearly farther from the goal than a tolerance (by a margin far
    above rounding)."""

    columns: tuple
    """The columns of the position (or of the whole state)."""
    goal: tuple
    tolerance: float
    """Of the Euclidean distance of ``columns`` from ``goal``."""
    heading: int = None
    """The heading's column, or None."""
    heading_goal: float = 0.0
    heading_tolerance: float = 0.0
    """Of the wrapped heading error."""
    opposite: bool = False
    """The opposite heading (goal + pi) is accepted too."""


class GoalTest:
    """The stop condition of a scenario's goal on a recorded row: ``test(t, values)``.

    True when the goal is reached (``stop.reached``, a
    :class:`~dipole_fmu.scenario.model.StopCondition`), and :data:`RunStatus.STALLED` when the inputs
    (``inputs``, the columns of the commands) have been zero and the state unchanged for
    :attr:`STALL_STEPS` rows in a row: such a run cannot move any more (at r = 0 the dipole laws give
    u = 0) and would go on to its stop time.

    Parameters
    ----------
    stop : StopCondition
    columns : list of int
        The recorded columns of ``stop.state``.
    inputs : list of int
        The recorded columns of the commands (none: no stall test).
    """

    #: rows of zero inputs and an unchanged state after which a run is stalled
    STALL_STEPS = 100

    def __init__(self, stop, columns, inputs=()):
        self.stop, self.columns, self.inputs = stop, list(columns), list(inputs)
        if stop.heading_tolerance is not None:
            self.prefilter = GoalPrefilter(tuple(self.columns[:2]), tuple(stop.goal[:2]), stop.position_tolerance,
                                           self.columns[2], stop.goal[2], stop.heading_tolerance,
                                           bool(stop.accept_opposite_heading))
        else:
            self.prefilter = GoalPrefilter(tuple(self.columns), tuple(stop.goal), stop.tolerance)
        #: rows in a row with zero inputs and the state unchanged, and the last row's state
        self._still, self._last, self.message = 0, None, ""
        self._c_columns = None  # the columns as C arrays (scan in C)

    def __call__(self, t, values):
        state = [values[i] for i in self.columns]
        if self.stop.reached(state):
            return True
        if self.inputs:
            still = state == self._last and all(values[i] == 0 for i in self.inputs)
            self._still, self._last = (self._still + 1 if still else 0), state
            if self._still >= self.STALL_STEPS:
                self.message = self.stall_message(t)
                return RunStatus.STALLED
        return False

    def stall_message(self, t):
        """What a run that stalled at t says."""
        return (f"stalled at t={t:.9g}: the inputs have been 0 and the state unchanged for {self.STALL_STEPS} steps, "
                "short of the goal")

    def scan(self, block):
        """Take rows that do not reach the goal (a float array, one row per line, as the compiled
        loop's prefilter passed them) into account: the index of the first row on which the run
        stalls, with the rows before it counted (the test is then called on that row and says so),
        or None with every row counted. The same counting as the test's, row by row (exact: it
        compares values, it computes none)."""
        n = len(block)
        if not self.inputs or n == 0:
            return None
        from .loop_library import native_loop
        lib = native_loop()
        if lib is not None:
            return self._scan_compiled(lib, block)
        state = block[:, self.columns]
        before = np.empty_like(state)
        before[1:] = state[:-1]
        unchanged = np.ones(n, dtype=bool)
        if self._last is None:
            unchanged[0] = False
        else:
            before[0] = self._last
        unchanged &= (state == before).all(axis=1) & (block[:, self.inputs] == 0).all(axis=1)
        # the count on each row: rows since the last changed one (or the count so far plus the row's number)
        index = np.arange(n)
        last_changed = np.maximum.accumulate(np.where(unchanged, -1, index))
        count = np.where(last_changed < 0, self._still + index + 1, index - last_changed)
        stalled = np.flatnonzero(count >= self.STALL_STEPS)
        end = n if len(stalled) == 0 else int(stalled[0])
        if end:
            self._still = int(count[end - 1])
            self._last = [float(v) for v in state[end - 1]]
        return None if end == n else end

    def _scan_compiled(self, lib, block):
        """:meth:`scan` in C (``scan_stall``: row by row, the same counting)."""
        import ctypes
        block = np.ascontiguousarray(block, dtype=float)
        n, width = block.shape
        if self._c_columns is None:
            ints = ctypes.c_int * max(len(self.columns), 1)
            self._c_columns = (ints(*self.columns), (ctypes.c_int * max(len(self.inputs), 1))(*self.inputs))
        state, inputs = self._c_columns
        still, has_last = ctypes.c_long(self._still), ctypes.c_int(self._last is not None)
        last = (ctypes.c_double * max(len(self.columns), 1))(*(self._last or ()))
        end = lib.scan_stall(block.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), n, width, state, len(self.columns),
                             inputs, len(self.inputs), self.STALL_STEPS, ctypes.byref(still), last,
                             ctypes.byref(has_last))
        if end:
            self._still = still.value
            self._last = [float(v) for v in last[:len(self.columns)]]
        return None if end == n else int(end)
