"""Values as a scenario file or the command line writes them: numbers, start values of an FMI type,
FMI versions, result formats, output intervals and time grids, each checked into one line naming
where it was written (``where``: ``file: key`` or ``--option``)."""
from __future__ import annotations

import difflib
import math

from ..errors import ScenarioError
from ..sim.fmi_types import BOOLEAN, INTEGER, STRING, lookup
from ..sim.time_grid import MAX_STEPS, time_grid_problems

#: FMI versions as a scenario writes them (``fmi = 3``, ``"3.0"``, ...)
FMI_NAMES = {2: 2, 3: 3, "2": 2, "3": 3, "2.0": 2, "3.0": 3}  # (2.0 == 2: a float finds its int)

_BOOLEAN_TEXT = {"true": True, "false": False, "1": True, "0": False}


def hint(word, choices):
    """`` (did you mean 'x'?)`` for the closest of ``choices``, or an empty string."""
    close = difflib.get_close_matches(word, list(choices), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def check_keys(where, table, allowed):
    """Refuse a table that is not one, or a key not in ``allowed``."""
    if not isinstance(table, dict):
        raise ScenarioError(f"{where}: expected a table")
    for key in table:
        if key not in allowed:
            raise ScenarioError(f"{where}: unknown key {key!r}{hint(key, allowed)}")


def number(where, value, from_text=False):
    """A finite number; strings only where the value comes from the command line."""
    if isinstance(value, bool) or (isinstance(value, str) and not from_text):
        raise ScenarioError(f"{where}: expected a number, got {value!r}")
    if isinstance(value, str):
        try:
            value = float(value)
        except ValueError:
            raise ScenarioError(f"{where}: expected a number, got {value!r}") from None
    if not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ScenarioError(f"{where}: expected a finite number, got {value!r}")
    return value


def typed(where, var, value, from_text=False):
    """A start value of the variable's FMI type: a finite number for Real (Float64, Float32), a whole
    number in the type's range for Integer, Enumeration and FMI 3.0's integer types, true/false (or
    1/0) for Boolean, text for String."""
    kind = lookup(var.type)
    if kind is None:
        raise ScenarioError(f"{where}: {var.name} is a {var.type}: not a type a scenario can set")
    if kind.kind == STRING:
        if not isinstance(value, str):
            raise ScenarioError(f"{where}: {var.name} is a String, got {value!r}")
        return value
    if kind.kind == BOOLEAN:
        if from_text and isinstance(value, str) and value.strip().lower() in _BOOLEAN_TEXT:
            return _BOOLEAN_TEXT[value.strip().lower()]
        if isinstance(value, bool) or (isinstance(value, int) and value in (0, 1)):
            return bool(value)
        raise ScenarioError(f"{where}: {var.name} is a Boolean: expected true or false, got {value!r}")
    if kind.kind == INTEGER:
        return _whole(where, var, kind, value, from_text)
    return float(number(where, value, from_text))


def _whole(where, var, kind, value, from_text):
    """A whole number in the range of an integer type, exactly (2^53 + 1 and 2^64 - 1 are no doubles:
    an int or its text is taken as it is, a float only if it is whole)."""
    if from_text and isinstance(value, str):
        try:
            value = int(value.strip())
        except ValueError:
            value = number(where, value, from_text)
    elif not (isinstance(value, int) and not isinstance(value, bool)):
        value = number(where, value, from_text)
    low, high = kind.range
    if (isinstance(value, float) and not value.is_integer()) or not low <= int(value) <= high:
        bits = (high - low).bit_length()
        raise ScenarioError(f"{where}: {var.name} is an {var.type} ({'unsigned, ' if low == 0 else ''}{bits} bits), "
                            f"got {value!r}")
    return int(value)


def fmi_for(where, value):
    """An FMI version (2 or 3) as a scenario or the command line gives it, else refused."""
    if isinstance(value, bool) or value not in FMI_NAMES:
        raise ScenarioError(f"{where}: unknown FMI version {value!r}; choose from 2, 3")
    return FMI_NAMES[value]


def output_format_for(where, name):
    """A result format by name (:data:`~dipole_fmu.sim.results.FORMATS`), else refused."""
    from ..sim.results import FORMATS
    if name not in FORMATS:
        raise ScenarioError(f"{where}: unknown result format {name!r}; choose from {', '.join(FORMATS)}")
    return name


def record_every_for(where, interval, step):
    """How many steps an output interval is: a whole multiple of the step (to 1e-9), else refused."""
    if not (math.isfinite(interval) and interval > 0):
        raise ScenarioError(f"{where}: the output interval {interval!r} must be a finite number > 0")
    if not interval / step <= MAX_STEPS:
        raise ScenarioError(f"{where}: the output interval {interval!r} is more than {MAX_STEPS:,} steps of {step!r}")
    n = round(interval / step)
    if n < 1 or abs(n * step - interval) > 1e-9 * interval:
        raise ScenarioError(f"{where}: the output interval {interval!r} is not a multiple of the step {step!r}")
    return n


def check_times(where, step, start, stop, key):
    """Refuse a step, start and stop time that make no time grid (:func:`~dipole_fmu.sim.time_grid.time_grid_problems`)."""
    problems = time_grid_problems(step, start, stop)
    if problems:
        raise ScenarioError(f"{where}: {key}: {problems[0]}")
