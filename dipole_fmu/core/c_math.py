"""C99's libm where Python's ``math`` raises or differs, for the generated formulas
(:mod:`dipole_fmu.core.generated_formulas`): with these, every input, NaN and infinities included,
gives in Python the doubles the same formulas give in C (``tests/test_codegen.py``).

``sin``/``cos`` of an infinity are NaN (``math`` raises), ``floor`` of a non-finite number is that
number (``math.floor`` raises), a division by zero is IEEE's (a signed infinity, NaN for 0/0;
Python raises), and ``fmin``/``fmax`` ignore a NaN argument and give the second of two equal values,
as glibc (Python's ``min``/``max`` return their first argument whenever a comparison with NaN fails).
``pow`` of zero to a negative power is an infinity, of a negative number to a fractional one NaN,
and an overflow an infinity (``math.pow`` raises). Each equals the ``math`` function or the
operator wherever that gives a finite answer.

Bundled into the pythonfmu FMUs: standard library only.
"""
import math


def c_sin(x):
    return math.sin(x) if x - x == 0.0 else math.nan


def c_cos(x):
    return math.cos(x) if x - x == 0.0 else math.nan


def c_floor(x):
    return float(math.floor(x)) if x - x == 0.0 else x


def c_div(a, b):
    return a / b if b else math.copysign(math.inf, a) * math.copysign(1.0, b) if a and a == a else math.nan


def c_fmin(a, b):
    return b if a != a else a if b != b or a < b else b


def c_fmax(a, b):
    return b if a != a else a if b != b or a > b else b


def c_pow(a, b):
    try:
        return math.pow(a, b)
    except OverflowError:
        return math.copysign(math.inf, a) if b == math.floor(b) and b % 2 else math.inf
    except ValueError:  # (a zero to a negative power, or a negative number to a fractional one)
        if a == 0.0:
            return math.copysign(math.inf, a) if b == math.floor(b) and b % 2 else math.inf
        return math.nan
