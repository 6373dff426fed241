"""A sweep point's row: its columns, and how a run's statistics and ending make it (for the
point-by-point path, :mod:`.run`, and the batch in C, :mod:`.batch`)."""
from __future__ import annotations

from ..runner import NOT_CONVERGED, summarize
from ..sim.stop import RunStatus

#: the row's columns after the overridden values, in order
OUTCOME_COLUMNS = ("status", "converged", "time_to_goal", "distance", "heading_error", "path_length",
                   "max_abs_u1", "max_abs_u2", "peak_wheel_speed", "effort_u2", "branch_switches", "steps", "wall_time_s",
                   "message")
#: the statuses a point's row has (a part holding another is not a sweep's)
STATUSES = (RunStatus.GOAL_REACHED, NOT_CONVERGED, RunStatus.COMPLETED, RunStatus.STALLED, RunStatus.FAILED,
            RunStatus.INTERRUPTED, "refused", "timeout", "worker lost")
#: what a point's row carries beside its columns, for the sweep's summary only (not in the table): the
#: wall time of its step loop
LOOP_TIME = "loop_time_s"


def _number(value):
    return None if value is None else float(value)


def _peak_wheel_speed(loop, extremes):
    prefix = f"{loop.plant}."
    mine = {c[len(prefix):]: e for c, e in extremes.items() if c.startswith(prefix)}
    return _number(loop.plant_model.peak_wheel_speed(mine, loop.plant_parameters))


def timeout_message(timeout, t):
    """A point's message when its time limit ended it at t."""
    return f"the point's time limit of {timeout:g} s was reached at t = {t!r}"


def outcome_row(row, sc, loops, peaks, stats, status, message, wall, loop_seconds):
    """``row`` (a dict of :data:`OUTCOME_COLUMNS`) filled from a point's run: its statistics
    (:class:`~dipole_fmu.sim.statistics.RunStatistics`), how it ended, its wall time and the wall
    time of its step loop."""
    summary = summarize(sc, stats, status, message, wall)
    row[LOOP_TIME] = loop_seconds
    goal = summary.get("goal") or {}
    row.update(status=summary["status"], message=message, steps=summary["steps"], wall_time_s=summary["wall_time_s"],
               converged=bool(goal.get("reached")) if goal else None,
               time_to_goal=_number(goal.get("time_to_tolerance")), distance=_number(goal.get("distance")),
               heading_error=_number(goal.get("heading_error")))
    if loops:
        loop = loops[0]
        extremes = summary["input_extremes"]
        row.update(path_length=summary["path_length"].get(loop.plant),
                   max_abs_u1=extremes.get(loop.column("u1"), {}).get("max_abs"),
                   max_abs_u2=extremes.get(loop.column("u2"), {}).get("max_abs"),
                   effort_u2=summary["control_effort"].get(loop.column("u2")),
                   peak_wheel_speed=_peak_wheel_speed(loop, stats.extremes()) if peaks else None,
                   branch_switches=summary["branch_switches"].get(loop.column("branch")))
    return row
