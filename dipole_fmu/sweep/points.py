"""The points of a sweep: axes over parameters and start values (``--grid NAME=START:STOP:COUNT``),
their grid or a uniform random sample (``--samples N --seed S``).

``START:STOP:COUNT`` is COUNT points from START to STOP inclusive, except over a **full turn of an
angle**: a variable whose unit is ``rad`` and whose range spans 2 pi (to within 1e-4 rad, so that
``-3.14159:3.14159`` counts) is periodic, its two ends are the same heading, and the COUNT points
are ``START + i (STOP - START) / COUNT`` for i < COUNT: the end is not repeated.
"""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
from ..errors import SweepError

#: how close to 2 pi a range of an angle must be to be a full turn
FULL_TURN_TOLERANCE = 1e-4
#: the most points a sweep has (a grid's product of counts, or --samples): about 2 hours of fig3 points
#: on 2 cores, and the point list in memory a few hundred MB; refused beyond, before anything is allocated
MAX_POINTS = 1_000_000


@dataclass(frozen=True)
class Axis:
    """One swept variable: ``component.variable`` from ``start`` to ``stop`` in ``count`` points."""

    name: str
    start: float
    stop: float
    count: int
    periodic: bool = False

    def values(self):
        """The axis's grid values (a list of floats)."""
        if self.count == 1:
            return [self.start]
        if self.periodic:
            return [self.start + i * (self.stop - self.start) / self.count for i in range(self.count)]
        return np.linspace(self.start, self.stop, self.count).tolist()

    def spec(self):
        """The axis as it is written on the command line (for the sweep's record)."""
        return f"{self.name}={self.start!r}:{self.stop!r}:{self.count}"


def parse_axis(text, unit_of=None):
    """``NAME=START:STOP:COUNT`` as an :class:`Axis`; ``unit_of(name)`` gives the variable's unit
    (to tell a full turn of an angle) and raises SweepError for an unknown variable."""
    where = f"--grid {text}"
    name, sep, rng = text.partition("=")
    parts = rng.split(":")
    if not sep or "." not in name or len(parts) != 3:
        raise SweepError(f"{where}: expected COMPONENT.NAME=START:STOP:COUNT")
    try:
        start, stop = float(parts[0]), float(parts[1])
    except ValueError:
        raise SweepError(f"{where}: START and STOP must be numbers") from None
    try:
        count = int(parts[2])
    except ValueError:
        raise SweepError(f"{where}: COUNT must be a whole number, got {parts[2]!r}") from None
    if not (math.isfinite(start) and math.isfinite(stop)):
        raise SweepError(f"{where}: START and STOP must be finite")
    if count < 1:
        raise SweepError(f"{where}: COUNT must be at least 1, got {count}")
    if count > MAX_POINTS:
        raise SweepError(f"{where}: COUNT {count} is more than a sweep's {MAX_POINTS:,} points")
    if count > 1 and start == stop:
        raise SweepError(f"{where}: START equals STOP: one value needs COUNT 1")
    unit = unit_of(name) if unit_of is not None else None
    periodic = unit == "rad" and abs(abs(stop - start) - 2 * math.pi) <= FULL_TURN_TOLERANCE
    return Axis(name, start, stop, count, periodic)


def grid_points(axes):
    """Every combination of the axes' values, the last axis fastest: a list of ``{name: value}``."""
    names = [a.name for a in axes]
    return [dict(zip(names, combo)) for combo in itertools.product(*(a.values() for a in axes))]


def sample_points(axes, samples, seed):
    """``samples`` points drawn uniformly within the axes' ranges (numpy's PCG64 from ``seed``)."""
    if samples < 1:
        raise SweepError(f"--samples: must be at least 1, got {samples}")
    if samples > MAX_POINTS:
        raise SweepError(f"--samples {samples}: more than a sweep's {MAX_POINTS:,} points")
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise SweepError(f"--seed: must be a whole number >= 0, got {seed!r}")
    rng = np.random.default_rng(seed)
    low = np.array([min(a.start, a.stop) for a in axes])
    high = np.array([max(a.start, a.stop) for a in axes])
    drawn = rng.uniform(low, high, size=(samples, len(axes)))
    return [dict(zip([a.name for a in axes], row)) for row in drawn.tolist()]


def sweep_points(axes, samples=None, seed=0):
    """The grid of ``axes``, or ``samples`` random points within their ranges; refuses an axis named
    twice."""
    names = [a.name for a in axes]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise SweepError(f"--grid: {', '.join(twice)} is swept twice")
    if not axes:
        raise SweepError("--grid: at least one axis is needed (COMPONENT.NAME=START:STOP:COUNT)")
    total = math.prod(a.count for a in axes)
    if samples is None and total > MAX_POINTS:
        raise SweepError(f"--grid: {' x '.join(str(a.count) for a in axes)} = {total:,} points, more than a sweep's "
                         f"{MAX_POINTS:,} (use fewer values, or --samples)")
    return grid_points(axes) if samples is None else sample_points(axes, samples, seed)
