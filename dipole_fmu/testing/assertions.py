"""Assertions for co-simulation tests, with failure messages that say what left which band, and when.

Each ``assert_*`` raises :class:`CosimAssertionError` (an AssertionError, so pytest shows its
message) naming the variable, the time and the numbers; :func:`compare_with_reference` is the
check behind :func:`assert_matches_reference` and ``dipole-fmu compare``, returning the verdict
instead of raising.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from ..errors import CosimAssertionError


@dataclass
class Comparison:
    """The outcome of :func:`compare_with_reference`.

    Attributes
    ----------
    ok : bool
    verdict : str
        One line: what matched, or which variable left the band first, when and by how much.
    variable : str or None
        The variable that leaves the band first (else the one closest to its band's edge).
    first_time : float or None
        When ``variable`` first leaves the band (None: it never does).
    worst : dict
        Per compared variable: (largest ratio of |difference| to the band's half-width, its time).
    failing : dict
        Per variable that leaves the band: the first time it does.
    """

    ok: bool
    verdict: str
    variable: str = None
    first_time: float = None
    worst: dict = field(default_factory=dict)
    failing: dict = field(default_factory=dict)


def _columns(result):
    """(time, columns) of a result: a :class:`~dipole_fmu.testing.run.CosimResult`, a
    :class:`~dipole_fmu.sim.results.Results` (``read_results``), or a path to a result file."""
    if not (hasattr(result, "time") and hasattr(result, "columns")):
        from ..sim.reading import read_results
        result = read_results(result)
    columns = {"time": result.time, **result.columns}
    numbers = {}
    for name, values in columns.items():
        array = np.asarray(values)
        if array.dtype.kind not in "biuf" or array.ndim != 1:  # (text, lists, objects: no numbers to compare)
            kind = type(values[0]).__name__ if len(values) else array.dtype.name
            raise ValueError(f"column {name} holds no numbers (it has {kind} values)")
        numbers[name] = array.astype(float)
    time = numbers.pop("time")
    return time, numbers


def _matching_rows(time, ref_time):
    """(index into ``time`` of each reference time, to 1e-9 of the result's step; whether the
    result has a row there)."""
    half, ref_half = 0.5 * time, 0.5 * ref_time  # (halved: no difference of two times overflows)
    tolerance = 1e-9 * (np.min(np.diff(half)) if len(time) > 1 else 0.5)
    index = np.clip(np.searchsorted(time, ref_time), 0, len(time) - 1)
    left = np.clip(index - 1, 0, len(time) - 1)
    nearest = np.where(np.abs(half[left] - ref_half) < np.abs(half[index] - ref_half), left, index)
    return nearest, np.abs(half[nearest] - ref_half) <= tolerance


#: the tolerance of a result against its reference, for `dipole-fmu compare` and the testing API alike:
#: the references are our own runs on x86_64 Linux (bit for bit there); another libm (wine's) moved
#: the closed loop by up to 3.7e-15, and a reference written as text keeps 17 digits
RTOL, ATOL = 1e-9, 1e-12


def tolerance_problems(rtol, atol):
    """Why ``rtol`` and ``atol`` are no tolerances (each must be a finite number >= 0); a list."""
    problems = []
    for name, value in (("rtol", rtol), ("atol", atol)):
        if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)) or not math.isfinite(value) \
                or value < 0:
            problems.append(f"{name} = {value!r} must be a finite number >= 0")
    return problems


def compare_with_reference(result, reference, rtol=RTOL, atol=ATOL, variables=None, method="pointwise"):
    """Compare a result with a reference result, variable by variable.

    Parameters
    ----------
    result, reference
        Results (a :class:`~dipole_fmu.testing.run.CosimResult`, what ``dipole_fmu.read_results``
        returns) or paths of result files (CSV, or a Parquet folder).
    rtol, atol : float
        ``method="pointwise"``: at every reference time the result must lie within
        ``atol + rtol * |reference|`` of it (the result needs a row at each reference time); where
        the reference is not finite (inf, nan) the result must be the same. Each a finite number
        >= 0 (else ValueError); both 0 asks for equality.
    variables : list of str or None
        The variables to compare (default: every variable of the reference, each of which the
        result must have).
    method : str
        ``"pointwise"`` (the strict check above) or ``"band"``: fmpy's ``validate_result``, the
        FMI Cross-Check's band around the reference (the result may have other time points; any
        outlier fails it).

    Returns
    -------
    Comparison

    Raises
    ------
    ValueError
        For tolerances that are not finite numbers >= 0, an unknown method, or times that are not
        finite and non-decreasing.
    """
    problems = tolerance_problems(rtol, atol)
    if problems:
        raise ValueError("; ".join(problems))
    if method not in ("pointwise", "band"):
        raise ValueError(f"unknown method {method!r}; choose from pointwise, band")
    time, columns = _columns(result)
    ref_time, ref_columns = _columns(reference)
    from ..sim.reading import time_problem
    for which, times in (("the result", time), ("the reference", ref_time)):
        problem = time_problem(times)
        if problem:
            raise ValueError(f"{which}'s rows cannot be aligned by time: {problem}")
    names = list(variables) if variables is not None else list(ref_columns)
    missing = [n for n in names if n not in columns or n not in ref_columns]
    if missing:
        lacking = [n for n in missing if n not in columns]
        if lacking:
            return Comparison(False, f"the result lacks {len(lacking)} of the {len(names)} variables compared: "
                                     f"{', '.join(lacking)}", lacking[0])
        return Comparison(False, f"{missing[0]} is not in the reference", missing[0])
    if not names:
        return Comparison(False, "the reference has no variable to compare")
    if not len(time) or not len(ref_time):
        return Comparison(False, f"{'the result' if not len(time) else 'the reference'} has no rows")
    if method == "band":
        with np.errstate(all="ignore"):  # (fmpy's arithmetic near the largest double)
            return _band(time, columns, ref_time, ref_columns, names)
    rows, present = _matching_rows(time, ref_time)
    if not present.any():
        return Comparison(False, "the result has no row at any of the reference's times (pointwise needs them: "
                                 "use the same step and output interval, or method='band')")
    absent = None if present.all() else float(ref_time[int(np.argmin(present))])
    rows, ref_time = rows[present], ref_time[present]  # a band failure before a missing row is reported first
    worst, failing, first, equal = {}, {}, None, True
    for name in names:
        got, want = columns[name][rows], ref_columns[name][present]
        equal = equal and bool(np.all((got == want) | (np.isnan(got) & np.isnan(want))))
        excess = _excess(got, want, atol, rtol)
        k = int(np.argmax(excess))
        worst[name] = (float(excess[k]), float(ref_time[k]))
        outside = np.nonzero(excess > 1.0)[0]
        if len(outside):
            i = int(outside[0])
            failing[name] = float(ref_time[i])
            if first is None or ref_time[i] < failing[first] or (ref_time[i] == failing[first] and name < first):
                first = name
    if first is None and absent is not None:
        return Comparison(False, f"the result has no row at the reference's t={absent!r} (it ends at "
                                 f"t={time[-1]!r}; pointwise needs every reference time: the same step and output "
                                 f"interval, or method='band'), though it matches up to there", None, absent, worst)
    if first is None:
        name = max(worst, key=lambda n: worst[n][0])
        closest = (f"closest to its band: {name}, {worst[name][0]:.3g} of it at t={worst[name][1]:.9g}"
                   if not equal else "every value equal to the reference's")
        return Comparison(True, f"{len(names)} variable{'s' * (len(names) > 1)} within atol {atol:g} + rtol {rtol:g} "
                                f"* |reference| at all {len(ref_time)} reference times ({closest})", name, None, worst,
                          failing)
    t = failing[first]
    i = int(np.nonzero(ref_time == t)[0][0])
    got, want = float(columns[first][rows][i]), float(ref_columns[first][present][i])
    others = [n for n in failing if n != first]
    also = f"; also outside: {', '.join(f'{n} (from t={failing[n]:.9g})' for n in others)}" if others else ""
    return Comparison(False, f"{first} leaves the band at t={t:.9g}: {got!r} against the reference's {want!r} "
                             f"(|difference| {abs(got - want):.3g} > atol {atol:g} + rtol {rtol:g} * |reference| = "
                             f"{atol + rtol * abs(want):.3g}){also}", first, t, worst, failing)


def _excess(got, want, atol, rtol):
    """|got - want| as a share of the band atol + rtol |want| (> 1: outside). Where the reference is
    not finite, the result must be the same value (nan where it is nan, the same infinity): 0 if it
    is, inf if not; a nan result against a finite reference is outside."""
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        finite = np.isfinite(want)
        difference = np.abs(got - want)
        band = atol + rtol * np.abs(want)
        ratio = np.where(band > 0, difference / np.where(band > 0, band, 1.0), np.where(difference == 0, 0.0, np.inf))
        # near the largest double the difference or the band overflows: both halved, the ratio is the same
        # and the halves are finite (the band's, or infinite: then the finite difference is within it)
        overflow = np.isfinite(got) & finite & (np.isinf(difference) | np.isinf(band))
        if overflow.any():
            ratio = np.where(overflow, np.abs(0.5 * got - 0.5 * want) / (0.5 * atol + 0.5 * rtol * np.abs(want)), ratio)
        same = (got == want) | (np.isnan(got) & np.isnan(want))
        return np.where(finite, np.where(np.isnan(got), np.inf, ratio), np.where(same, 0.0, np.inf))


def _band(time, columns, ref_time, ref_columns, names):
    from fmpy.util import validate_signal
    worst, failing, first = {}, {}, None
    for name in names:
        _, _, _, outliers = validate_signal(t=time, y=columns[name], t_ref=ref_time, y_ref=ref_columns[name])
        outliers = np.asarray(outliers, dtype=bool)
        share = float(np.mean(outliers)) if len(outliers) else 0.0
        worst[name] = (share, float(time[int(np.argmax(outliers))]) if outliers.any() else None)
        if outliers.any():
            failing[name] = float(time[int(np.argmax(outliers))])
            if first is None or failing[name] < failing[first]:
                first = name
    if first is None:
        return Comparison(True, f"{len(names)} variable{'s' * (len(names) > 1)} inside fmpy's band around the reference at all "
                                f"{len(time)} result times", None, None, worst, failing)
    return Comparison(False, f"{first} leaves fmpy's band around the reference at t={failing[first]:.9g} "
                             f"({worst[first][0]:.1%} of its points outside)", first, failing[first], worst, failing)


def assert_matches_reference(result, reference, rtol=RTOL, atol=ATOL, variables=None, method="pointwise"):
    """Assert that ``result`` matches ``reference`` (:func:`compare_with_reference`); the failure
    names the variable that leaves the band first and when."""
    comparison = compare_with_reference(result, reference, rtol, atol, variables, method)
    if not comparison.ok:
        raise CosimAssertionError(comparison.verdict)
    return comparison


def assert_converges(result, tol, within, state=None, goal=None, heading_tol=None):
    """Assert that the loop's state comes within ``tol`` of the goal by ``within`` s and stays there
    to the end.

    With ``state`` (recorded state variables) and ``goal`` given, "within" is the Euclidean
    distance. Else the result's scenario says: its stop condition's position distance must be at
    most ``tol`` and, if the condition has a heading tolerance, the wrapped heading error (the
    opposite heading counting where the scenario accepts it) at most ``heading_tol`` (default: the
    scenario's); without a stop condition, its one controller-plant loop's state and goal,
    Euclidean.
    """
    time, columns = _columns(result)
    scenario = getattr(result, "scenario", None)
    by_stop = state is None and goal is None and scenario is not None and scenario.stop is not None
    if by_stop:
        state, goal = list(scenario.stop.state), list(scenario.stop.goal)
    elif state is None or goal is None:
        state_default, goal_default = _loop_goal(result)
        state, goal = state or state_default, goal if goal is not None else goal_default
    missing = [s for s in state if s not in columns]
    if missing:
        raise CosimAssertionError(f"{missing[0]} was not recorded (recorded: {', '.join(columns)})")
    where = ", ".join(state)
    if by_stop:
        stop = scenario.stop
        errors = np.array([stop.error(row)[:2] for row in np.column_stack([columns[s] for s in state]).tolist()],
                          dtype=float)
        distance = errors[:, 0]
        inside = distance <= tol
        if stop.heading_tolerance is not None:
            heading_tol = stop.heading_tolerance if heading_tol is None else heading_tol
            inside &= errors[:, 1] <= heading_tol
            where += f"; heading within {heading_tol:g} rad{' (or opposite)' if stop.accept_opposite_heading else ''}"
    else:
        distance = np.sqrt(sum((columns[s] - g) ** 2 for s, g in zip(state, goal)))
        inside = distance <= tol
    if not inside.any():
        k = int(np.nanargmin(distance))
        raise CosimAssertionError(f"({where}) never comes within {tol:g} of the goal {tuple(goal)}: closest "
                                  f"{distance[k]:.3g} at t={time[k]:.9g} (the run ends at t={time[-1]:.9g})")
    outside = np.nonzero(~inside)[0]
    settled = 0 if not len(outside) else int(outside[-1]) + 1
    if settled >= len(time):
        raise CosimAssertionError(f"({where}) leaves the {tol:g} neighbourhood of the goal again: {distance[-1]:.3g} "
                                  f"away at the end, t={time[-1]:.9g}")
    if time[settled] > within:
        raise CosimAssertionError(f"({where}) stays within {tol:g} of the goal only from t={time[settled]:.9g}, "
                                  f"later than {within:g} s (distance {distance[np.searchsorted(time, within)]:.3g} "
                                  f"at t={within:g})")
    return float(time[settled])


def _loop_goal(result):
    scenario = getattr(result, "scenario", None)
    if scenario is None:
        raise CosimAssertionError("give state= and goal=: the result carries no scenario to take them from")
    if scenario.stop is not None:
        return list(scenario.stop.state), list(scenario.stop.goal)
    from ..analysis.loops import find_loops
    loops = find_loops(scenario)
    if len(loops) != 1:
        raise CosimAssertionError(f"give state= and goal=: the scenario has {len(loops)} controller-plant loops")
    return list(loops[0].states), list(loops[0].goal)


def observed_order(errors, steps):
    """The slope of log(error) against log(step) (least squares): the convergence order."""
    errors, steps = np.asarray(errors, dtype=float), np.asarray(steps, dtype=float)
    if len(errors) != len(steps) or len(errors) < 2:
        raise ValueError(f"an order needs at least two (step, error) pairs, got {len(steps)} steps and "
                         f"{len(errors)} errors")
    if not (np.all(errors > 0) and np.all(steps > 0) and np.all(np.isfinite(errors))):
        raise ValueError("errors and steps must be finite numbers > 0 (an error of 0 has no logarithm)")
    return float(np.polyfit(np.log(steps), np.log(errors), 1)[0])


def assert_order(errors, steps, order, tol=0.1):
    """Assert that ``errors`` fall with ``steps`` at ``order`` (the fitted slope within ``tol``)."""
    observed = observed_order(errors, steps)
    if not math.isclose(observed, order, abs_tol=tol):
        pairs = ", ".join(f"h={h:g}: {e:.3g}" for h, e in zip(steps, errors))
        raise CosimAssertionError(f"observed order {observed:.3f}, expected {order:g} +- {tol:g} ({pairs})")
    return observed
