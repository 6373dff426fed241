"""The communication points of a fixed-step run, ``t_k = t0 + k h``, and the checks of a step,
start and stop time that make such a grid (used by the masters and the scenario loader alike)."""
from __future__ import annotations

import math

#: Longest run accepted (communication steps); a longer one is almost surely a unit mistake.
MAX_STEPS = 100_000_000


def time_grid_problems(step, start, stop):
    """Why ``step``, ``start`` and ``stop`` make no time grid (a list of problems, empty when they do):
    finite numbers, step > 0, stop after start, the step no longer than the run, at most
    :data:`MAX_STEPS` steps, and ``t0 + k h`` representable up to ``stop`` to within 1e-6 h (one
    ulp of the largest time below 1e-6 of the step: start 1e14 with h = 1e-3 gave 500 rows with 33
    distinct times)."""
    problems = [f"{name} must be finite, got {value!r}"
                for name, value in (("step", step), ("start_time", start), ("stop_time", stop))
                if not math.isfinite(value)]
    if problems:
        return problems
    if not step > 0:
        return [f"step must be > 0, got {step!r}"]
    if not stop > start:
        return [f"stop_time {stop!r} must be after start_time {start!r}"]
    if step > stop - start:
        problems.append(f"step {step!r} is longer than the run ({stop - start!r})")
    if (stop - start) / step > MAX_STEPS:
        problems.append(f"step {step!r} gives more than {MAX_STEPS:,} steps")
    ulp = math.ulp(max(abs(start), abs(stop)))
    if ulp > 1e-6 * step:
        problems.append(f"step {step!r} is too small for times up to {max(abs(start), abs(stop))!r}: doubles there "
                        f"are {ulp!r} apart, more than 1e-6 of the step (shift the start time towards 0)")
    return problems


class TimeGrid:
    """Communication points ``t_k = t0 + k h`` (no accumulated drift), the last one at the stop
    time; each point is computed on demand, so the grid itself is not stored (the recorded rows
    are, by the result writer)."""

    def __init__(self, start, step, stop):
        self.start, self.step, self.stop = start, step, stop
        self.n = math.ceil((stop - start) / step - 1e-9)  # number of steps
        tail = stop - (start + (self.n - 1) * step)
        #: the last step's length: shortened to land on the stop time, or exactly h when the stop
        #: time is on the grid (to 1e-9 h)
        self.last_step = step if abs(tail - step) <= 1e-9 * step else tail

    def __len__(self):
        return self.n + 1

    def __getitem__(self, k):
        if k < 0:
            k += self.n + 1
        if not 0 <= k <= self.n:
            raise IndexError(k)
        return self.stop if k == self.n else self.start + k * self.step

    def step_at(self, k):
        """The length of step k (from t_k to t_k+1)."""
        return self.step if k < self.n - 1 else self.last_step
