"""Small helpers shared by the control laws (bundled into the FMUs: standard library only)."""
from __future__ import annotations

import math


class ParameterError(ValueError):
    """A parameter is outside the range for which the closed loop is analysed to converge.

    The message names the parameter(s); it is raised at FMU initialization and when a
    tunable parameter is set to a bad value.
    """


class Problem(str):
    """A readable problem with a parameter set; :attr:`names` are the parameters it involves.

    A problem of one parameter (``k = -1``) is refused when that parameter is set; a problem
    of a combination (``k <= 2 k1``) only once all values of a call are applied, since the
    values may arrive in any order.
    """

    def __new__(cls, names, text):
        self = super().__new__(cls, text)
        self.names = tuple(names)
        return self


def raise_problems(owner, problems):
    """Raise :class:`ParameterError` listing ``problems`` (a list of readable strings), if any."""
    if problems:
        raise ParameterError(f"{owner}: " + "; ".join(problems))


def positive(name, value):
    """A list with one problem if ``value`` is not a finite number > 0, else an empty list."""
    if not (math.isfinite(value) and value > 0.0):
        return [Problem((name,), f"parameter {name} = {value!r} must be a finite number > 0")]
    return []


def non_negative(name, value):
    """A list with one problem if ``value`` is not a finite number >= 0, else an empty list."""
    if not (math.isfinite(value) and value >= 0.0):
        return [Problem((name,), f"parameter {name} = {value!r} must be a finite number >= 0")]
    return []


def finite(name, value):
    """A list with one problem if ``value`` is not finite, else an empty list."""
    if not math.isfinite(value):
        return [Problem((name,), f"parameter {name} = {value!r} must be finite")]
    return []
