"""The variable types of FMI 2.0 and FMI 3.0, as a master reads and writes them.

Each type (by the name fmpy gives a variable's type) says which get and set call take it, the C
element of their value arrays, whether the calls take a value count (FMI 3.0's ``nValues``), and
its *kind*: ``real``, ``integer``, ``boolean`` or ``string``. Variables of one kind can be
connected across versions (an FMI 2.0 ``Real`` output to an FMI 3.0 ``Float64`` input; an
``Integer`` to an ``Int32``; a ``Boolean``, an ``int`` in FMI 2.0, to a ``Boolean``, a byte in FMI
3.0): the master converts the values between the two C types.

FMI 2.0 value references are per type (a Boolean and a Real may share a number), FMI 3.0's are
unique within an FMU; either way each type takes its own calls.
"""
from __future__ import annotations

from ctypes import (c_bool, c_char_p, c_double, c_float, c_int, c_int8, c_int16, c_int32, c_int64, c_uint8,
                    c_uint16, c_uint32, c_uint64)

REAL, INTEGER, BOOLEAN, STRING = "real", "integer", "boolean", "string"


class FmiType:
    """How values of one variable type are read and written."""

    __slots__ = ("name", "get", "set", "ctype", "kind", "range")

    def __init__(self, prefix, name, call, ctype, kind, value_range=None):
        self.name, self.kind, self.ctype = name, kind, ctype
        self.get, self.set = f"{prefix}Get{call}", f"{prefix}Set{call}"
        #: (lowest, highest) value of an integer type
        self.range = value_range

    def to_c(self, value):
        """A Python value as the call's C value (a String as UTF-8 bytes)."""
        if self.kind == STRING:
            return str(value).encode("utf-8")
        if self.kind == BOOLEAN:
            return bool(value) if self.ctype is c_bool else int(bool(value))
        return float(value) if self.kind == REAL else self.ctype(value).value

    def from_c(self, value):
        """A C value read from the FMU as Python (Boolean as bool, String as str)."""
        if self.kind == STRING:
            return value.decode("utf-8", errors="replace") if value is not None else ""
        if self.kind == BOOLEAN:
            return bool(value)
        return value

    def __repr__(self):
        return f"FmiType({self.get[:4]} {self.name})"


def _bits(signed, n):
    return (-(1 << (n - 1)), (1 << (n - 1)) - 1) if signed else (0, (1 << n) - 1)


#: FMI 2.0 types (an Enumeration is read as an Integer)
FMI2_TYPES = {t.name: t for t in (
    FmiType("fmi2", "Real", "Real", c_double, REAL),
    FmiType("fmi2", "Integer", "Integer", c_int, INTEGER, _bits(True, 32)),
    FmiType("fmi2", "Enumeration", "Integer", c_int, INTEGER, _bits(True, 32)),
    FmiType("fmi2", "Boolean", "Boolean", c_int, BOOLEAN),
    FmiType("fmi2", "String", "String", c_char_p, STRING),
)}

#: FMI 3.0 types (an Enumeration is read as an Int64); Binary and Clock are not exchanged here
FMI3_TYPES = {t.name: t for t in (
    FmiType("fmi3", "Float64", "Float64", c_double, REAL),
    FmiType("fmi3", "Float32", "Float32", c_float, REAL),
    *(FmiType("fmi3", f"{'' if signed else 'U'}Int{n}", f"{'' if signed else 'U'}Int{n}", ctype, INTEGER,
              _bits(signed, n))
      for signed, n, ctype in ((True, 8, c_int8), (False, 8, c_uint8), (True, 16, c_int16), (False, 16, c_uint16),
                               (True, 32, c_int32), (False, 32, c_uint32), (True, 64, c_int64),
                               (False, 64, c_uint64))),
    FmiType("fmi3", "Enumeration", "Int64", c_int64, INTEGER, _bits(True, 64)),
    FmiType("fmi3", "Boolean", "Boolean", c_bool, BOOLEAN),
    FmiType("fmi3", "String", "String", c_char_p, STRING),
)}

TYPES = {2: FMI2_TYPES, 3: FMI3_TYPES}


def fmi_version(model_description):
    """2 or 3, from a model description's ``fmiVersion``."""
    return 3 if str(model_description.fmiVersion).startswith("3") else 2


def lookup(type_name):
    """The :class:`FmiType` of a type name of either version (an Enumeration as FMI 2.0's, the
    narrower), or None."""
    return FMI2_TYPES.get(type_name) or FMI3_TYPES.get(type_name)
