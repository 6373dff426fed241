"""What a master moves in a step: :class:`Exchange` (a group of values from one component's outputs
to another's inputs, one get and one set) and :class:`Sampler` (one get of recorded variables).

Both hold their value-reference arrays, buffers and the FMI functions' arguments, prepared before
the step loop; the Python loop and the compiled one (:mod:`.compiled`) use the same buffers.
"""
from __future__ import annotations

import math
from ctypes import c_float, c_uint

#: the largest finite Float32
FLOAT32_MAX = 3.4028234663852886e38


class Exchange:
    """Copy a group of values from one component's outputs to another's inputs, one get and one set
    (of the source's and the destination's type: the values are converted between them where the
    C types differ)."""

    __slots__ = ("src", "dst", "get", "set", "src_c", "dst_c", "src_vr", "dst_vr", "n", "buf", "dst_buf", "src_name",
                 "dst_name", "get_name", "set_name", "reuse", "get_args", "set_args", "src_kind",
                 "dst_kind", "dst_vars")

    def __init__(self, src, dst, pairs):
        src_kind, dst_kind = src.fmi_type(pairs[0][0]), dst.fmi_type(pairs[0][1])
        self.src, self.dst = src, dst
        self.src_kind, self.dst_kind = src_kind, dst_kind
        self.src_name, self.dst_name = src.instance_name, dst.instance_name
        n = len(pairs)
        self.n = n
        self.dst_vars = [b for _, b in pairs]
        self.src_vr = (c_uint * n)(*[src.vr(a) for a, _ in pairs])
        self.dst_vr = (c_uint * n)(*[dst.vr(b) for _, b in pairs])
        self.buf = (src_kind.ctype * n)()  # a String is passed on as the source's pointer, set at once
        #: the values in the destination's C type (the same buffer when the types agree)
        self.dst_buf = self.buf if dst_kind.ctype is src_kind.ctype else (dst_kind.ctype * n)()
        self.get, self.set = getattr(src.fmu, src_kind.get), getattr(dst.fmu, dst_kind.set)
        self.get_name, self.set_name = src_kind.get, dst_kind.set
        self.src_c, self.dst_c = src.fmu.component, dst.fmu.component
        self.get_args = (self.src_c, *src.value_args(self.src_vr, n, self.buf))
        self.set_args = (self.dst_c, *dst.value_args(self.dst_vr, n, self.dst_buf))
        #: columns of the recorded row that hold the values this exchange gets, when the source has
        #: not been set or stepped since they were recorded (the get is then not needed); else None
        self.reuse = None

    def convert(self):
        """The values got, into the destination's C type; why one does not fit (or None): an integer
        outside the destination type's range, or a finite number a Float32 cannot hold (it would
        arrive as an infinity)."""
        low_high = self.dst_kind.range
        single = self.dst_kind.ctype is c_float
        for j in range(self.n):
            value = self.buf[j]
            if (low_high is not None and not low_high[0] <= value <= low_high[1]) or (
                    single and math.isfinite(value) and abs(value) > FLOAT32_MAX):
                return (f"{self.src_name} gives {value!r} for {self.dst_name}.{self.dst_vars[j]}, outside "
                        f"the range of its type {self.dst_kind.name}")
            self.dst_buf[j] = value
        return None


class Sampler:
    """One get of a group of recorded variables of one component and type."""

    __slots__ = ("name", "get", "get_name", "component", "vr", "n", "buf", "columns", "kind", "copy", "args",
                 "fmi_type")

    def __init__(self, inst, items, kind):
        self.name, self.component, self.kind, self.fmi_type = inst.instance_name, inst.fmu.component, kind.kind, kind
        self.get, self.get_name = getattr(inst.fmu, kind.get), kind.get
        self.n = len(items)
        self.vr = (c_uint * self.n)(*[vr for _, vr in items])
        self.buf = (kind.ctype * self.n)()  # Boolean values are recorded as 0 and 1
        self.args = (self.component, *inst.value_args(self.vr, self.n, self.buf))
        self.columns = [column for column, _ in items]  # positions in the recorded row
        #: in the step loop, (exchange, index) holding each value already, got after the component's
        #: step and untouched since (the get is then not needed); else None
        self.copy = None
