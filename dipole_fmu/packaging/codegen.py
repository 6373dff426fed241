"""One source of the formulas: sympy expressions, printed as Python and as C99 from the same graph.

Each formula is defined once here (:data:`FORMULAS`), reduced by common-subexpression elimination
(``sympy.cse``), and printed twice from the same reduced graph, statement by statement in the same
order: as the standard-library Python module :mod:`dipole_fmu.core.generated_formulas` (committed, so
that nothing at run time needs sympy, and bundled into the pythonfmu FMUs) and as C99 functions
for the native FMUs (compiled with ``-ffp-contract=off``, without ``-ffast-math``).  Both printers
print the same sympy tree, so every operation happens in the same order; with the same libm the
two give the same doubles (tested), elsewhere within a few ulp.

    python -m dipole_fmu.packaging.codegen            # rewrite dipole_fmu/core/generated_formulas.py
    python -m dipole_fmu.packaging.codegen --check    # exit 1 if the committed module is stale

The field (7), the unicycle law (12)/(13), Brockett's law (17) and the exact plant steps (9)
and (14) come from here; the branch logic stays hand-written (it is small, and decides on the
quantities these formulas return).
Build-time only: sympy is imported here and nowhere at run time.
"""
from __future__ import annotations

import argparse
import functools
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import sympy as sp
from sympy.core.mul import _keep_coeff
from sympy.printing.c import C99CodePrinter
from sympy.printing.precedence import PRECEDENCE, precedence
from sympy.printing.pycode import PythonCodePrinter

GENERATED_PY = Path(__file__).resolve().parents[1] / "core" / "generated_formulas.py"


@dataclass(frozen=True)
class Formula:
    """A function of scalar arguments returning a tuple of scalars, as sympy expressions."""

    name: str
    doc: str
    arguments: tuple
    results: tuple
    #: ``(symbol, expression)`` statements evaluated first, in order, that the results use: where
    #: the order of operations matters (sympy would reorder ``a * (b / c)`` into ``a * b / c``)
    definitions: tuple = ()


def _unicycle_step():
    x, y, theta, u1, u2, dt = sp.symbols("x y theta u1 u2 dt", real=True)
    a = u2 * dt / 2  # half the turn over the step: the chord of the arc has direction theta + a
    sinc = sp.Piecewise((1 - a ** 2 / 6, sp.Abs(a) < sp.Float("1e-4")), (sp.sin(a) / a, True))
    chord = u1 * dt * sinc
    return Formula("unicycle_step", "Exact solution of (9) after ``dt`` with (u1, u2) held (a circular arc).",
                   (x, y, theta, u1, u2, dt),
                   (x + chord * sp.cos(theta + a), y + chord * sp.sin(theta + a), theta + u2 * dt))


def _brockett_step():
    x1, x2, x3, u1, u2, dt = sp.symbols("x1 x2 x3 u1 u2 dt", real=True)
    # under a held input the terms in t of dx3/dt = x1(t) u2 - x2(t) u1 cancel: x3 is linear in t
    return Formula("brockett_step", "Exact solution of (14) after ``dt`` with (u1, u2) held.",
                   (x1, x2, x3, u1, u2, dt),
                   (x1 + u1 * dt, x2 + u2 * dt, x3 + (x1 * u2 - x2 * u1) * dt))


def _saturate(value):
    """``value`` limited to the finite doubles (a product or sum that would overflow gives the largest one)."""
    largest = sp.Float(1.7976931348623157e308)
    return sp.Min(sp.Max(value, -largest), largest)


def _brockett_laws():
    x1, x2, x3, k, k1, k2, k3 = sp.symbols("x1 x2 x3 k k1 k2 k3", real=True)
    # (17) with u1 = -k1 x1 simplified to u2 = -(k - k1) x3/x1 - k1 x2; each product and the sum
    # saturate, so that finite inputs give finite outputs (never inf - inf)
    ratio = sp.Symbol("ratio", real=True)  # x3/x1 first: x3 (k - k1) may overflow where x3/x1 does not
    regular = Formula("brockett_regular", "Regular branch of (17), x1 != 0: (u1, u2, h).",
                      (x1, x2, x3, k, k1),
                      (_saturate(-k1 * x1), _saturate(_saturate(-(k - k1) * ratio) - _saturate(k1 * x2)),
                       _saturate(x1 * x3)), ((ratio, x3 / x1),))
    push_off = Formula("brockett_push_off", "The x1 = 0 branch of (17): (u1, u2, h).",
                       (x1, x2, x3, k2, k3),
                       (_saturate(-k3 * x3), _saturate(-k2 * x2), _saturate(x1 * x3)))
    return regular, push_off


PI, TWO_PI = sp.Float(math.pi), sp.Float(2 * math.pi)  # literals: strict C99 has no M_PI


def _field(phi):
    """The planar point-dipole field direction (7) at polar angle phi, moment along +x."""
    return 2 * sp.cos(phi) ** 2 - sp.sin(phi) ** 2, 3 * sp.sin(phi) * sp.cos(phi)


def _dipole_field():
    x, y, phi = sp.symbols("x y phi", real=True)
    return Formula("point_dipole_field", "Field (7) direction at (x, y): (F_x, F_y); at the origin phi = 0.",
                   (x, y), _field(phi), ((phi, sp.atan2(y, x)),))


def _unicycle():
    x, y, theta, xg, yg, thg, k = sp.symbols("x y theta x_goal y_goal theta_goal k", real=True)
    xr, yr, th, r, phi, shifted, misalignment, h, d = sp.symbols("xr yr th r phi shifted misalignment h d", real=True)
    zero = sp.UnevaluatedExpr(sp.Float(0.0))  # "+ 0.0" turns -0.0 into 0.0 (atan2(0, -0.0) is pi)
    c, s = sp.cos(thg), sp.sin(thg)
    frame = ((xr, sp.Add(c * (x - xg) + s * (y - yg), zero, evaluate=False)),
             (yr, sp.Add(-s * (x - xg) + c * (y - yg), zero, evaluate=False)),
             (th, theta - thg))
    fx, fy = _field(phi)
    geometry = frame + (
        (r, sp.sqrt(xr ** 2 + yr ** 2)), (phi, sp.atan2(yr, xr)),
        (shifted, sp.atan2(fy, fx) - th + PI),  # wrapped to [-pi, pi) with floor, the same in C and Python
        (misalignment, shifted - TWO_PI * sp.floor(shifted / TWO_PI) - PI))
    outputs = (r, phi, th, (3 * sp.sin(2 * phi - th) - sp.sin(th)) / 2, 3 * sp.cos(2 * phi - th) + sp.cos(th),
               misalignment, sp.tanh(r))
    tanh_over_r = sp.Piecewise((1 - r ** 2 / 3, r < sp.Float("1e-4")), (sp.tanh(r) / r, True))
    return (
        Formula("goal_frame", "A pose in the goal frame (origin at the goal, x axis along theta_goal).",
                (x, y, theta, xg, yg, thg), (xr, yr, th), frame),
        Formula("unicycle_geometry", "The quantities of law (12)/(13) at a pose, in the goal frame: "
                "(r, phi, theta, h, D, theta_d - theta wrapped, u1 = tanh r).",
                (x, y, theta, xg, yg, thg), outputs, geometry),
        Formula("unicycle_regular_u2", "Corrected (12): the u2 that gives dh/dt = -k h (D != 0).",
                (r, phi, th, h, d, k), ((2 * k * h + 6 * tanh_over_r * sp.sin(th - phi) * sp.cos(2 * phi - th)) / d,)),
        Formula("unicycle_turn_u2", "The lower branch of (13) and the turn in place: u2 = k (theta_d - theta).",
                (misalignment, k), (k * misalignment,)),
    )


def _wrapped(symbol, angle):
    """``angle`` wrapped to [-pi, pi) with floor (the same in C and Python), as ``symbol``."""
    shifted = sp.Symbol(f"{symbol.name}_shifted", real=True)
    return ((shifted, angle + PI), (symbol, shifted - TWO_PI * sp.floor(shifted / TWO_PI) - PI))


def _polar():
    """The classical polar-coordinates law of Aicardi, Casalino, Bicchi and Balestrino (1995), its
    forward speed saturated, and its branch: see :mod:`dipole_fmu.core.polar` for the derivation."""
    from ..core import polar

    x, y, theta, xg, yg, thg = sp.symbols("x y theta x_goal y_goal theta_goal", real=True)
    gamma, k, h, u_max, r_stop = sp.symbols("gamma k h u_max r_stop", real=True)
    xr, yr, th, e, bearing, alpha, u = sp.symbols("xr yr th e bearing alpha u", real=True)
    zero = sp.UnevaluatedExpr(sp.Float(0.0))
    c, s = sp.cos(thg), sp.sin(thg)
    frame = ((xr, sp.Add(c * (x - xg) + s * (y - yg), zero, evaluate=False)),
             (yr, sp.Add(-s * (x - xg) + c * (y - yg), zero, evaluate=False)),
             (th, theta - thg))
    # e: distance to the goal; bearing: direction of the goal seen from the robot (Aicardi's theta);
    # alpha = bearing - heading; both wrapped to [-pi, pi)
    geometry = frame + ((e, sp.sqrt(xr ** 2 + yr ** 2)),) + _wrapped(bearing, sp.atan2(-yr, -xr)) \
        + _wrapped(alpha, bearing - th)
    free = gamma * e * sp.cos(alpha)  # the unsaturated forward speed
    saturated = sp.Abs(free) > u_max
    u1 = sp.Piecewise((sp.Min(u_max, sp.Max(-u_max, free)), saturated), (free, True))
    speed_over_e = sp.Piecewise((u1 / e, saturated), (gamma * sp.cos(alpha), True))  # e > 0 where saturated
    sinc = sp.Piecewise((1 - alpha ** 2 / 6, sp.Abs(alpha) < sp.Float("1e-4")), (sp.sin(alpha) / alpha, True))
    at_goal = e <= r_stop
    branch = sp.Piecewise((sp.Float(polar.AT_GOAL), at_goal), (sp.Float(polar.SATURATED), saturated),
                          (sp.Float(polar.REGULAR), True))
    return (Formula("polar_law", "Aicardi et al. (1995) with |u1| <= u_max: (e, bearing, alpha, u1, u2, branch) in "
                    "the goal frame; within r_stop of the goal (0, 0) and branch AT_GOAL, else SATURATED where "
                    "|u1| is limited, REGULAR otherwise.", (x, y, theta, xg, yg, thg, gamma, k, h, u_max, r_stop),
                    (e, bearing, alpha, sp.Piecewise((sp.Float(0.0), at_goal), (u, True)),
                     sp.Piecewise((sp.Float(0.0), at_goal),
                                  (k * alpha + speed_over_e * sinc * (alpha + h * bearing), True)), branch),
                    geometry + ((u, u1),)),)


def jacobian(name, doc, functions, arguments, with_respect_to):
    """A formula of the partial derivatives of ``functions`` (sympy expressions of ``arguments``)
    with respect to ``with_respect_to``, row by row (``d f_i / d v_j`` at ``i * len(v) + j``):
    exact, sympy's differentiation of the same expressions the laws and plants are."""
    return Formula(name, doc, tuple(arguments),
                   tuple(sp.diff(f, v) for f in functions for v in with_respect_to))


def closed_forms():
    """The continuous-time right-hand sides and laws as single expressions of their arguments (no
    intermediate symbols, no wrap): what their exact derivatives are taken of (:func:`jacobians`).
    Returns ``{name: (functions, arguments)}``."""
    x, y, theta, u1, u2 = sp.symbols("x y theta u1 u2", real=True)
    x1, x2, x3, k, k1, k2, k3 = sp.symbols("x1 x2 x3 k k1 k2 k3", real=True)
    r, phi = sp.sqrt(x ** 2 + y ** 2), sp.atan2(y, x)
    h = (3 * sp.sin(2 * phi - theta) - sp.sin(theta)) / 2
    d = 3 * sp.cos(2 * phi - theta) + sp.cos(theta)
    speed = sp.tanh(r)
    regular = (2 * k * h + 6 * speed / r * sp.sin(theta - phi) * sp.cos(2 * phi - theta)) / d
    fx, fy = _field(phi)
    turn = k * (sp.atan2(fy, fx) - theta)  # (the wrap of theta_d - theta: derivative 0 almost everywhere)
    # the polar law (Aicardi et al.) in the goal frame: alpha = bearing - theta + 2 pi turns (turns: the
    # whole turns its wrap to [-pi, pi) takes off, a constant between wraps); sin(alpha)/alpha as the
    # law's series near 0; saturated, u1 = sigma u_max (sigma = +-1, the sign of the free speed)
    gamma, h_weight, u_max, sigma, turns = sp.symbols("gamma h u_max sigma turns", real=True)
    e, bearing = sp.sqrt(x ** 2 + y ** 2), sp.atan2(-y, -x)
    alpha = bearing - theta + TWO_PI * turns
    sinc = sp.Piecewise((1 - alpha ** 2 / 6, sp.Abs(alpha) < sp.Float("1e-4")), (sp.sin(alpha) / alpha, True))
    free = gamma * e * sp.cos(alpha)
    polar_u2 = lambda speed_over_e: k * alpha + speed_over_e * sinc * (alpha + h_weight * bearing)  # noqa: E731
    return {
        "unicycle": ((u1 * sp.cos(theta), u1 * sp.sin(theta), u2), (x, y, theta, u1, u2)),
        "unicycle_output": ((h, d), (x, y, theta)),
        "polar_regular": ((free, polar_u2(gamma * sp.cos(alpha))), (x, y, theta, gamma, k, h_weight, turns)),
        "polar_saturated": ((sigma * u_max, polar_u2(sigma * u_max / e)),
                            (x, y, theta, k, h_weight, u_max, sigma, turns)),
        "brockett": ((u1, u2, x1 * u2 - x2 * u1), (x1, x2, x3, u1, u2)),
        "unicycle_regular": ((speed, regular), (x, y, theta, k)),
        "unicycle_turn": ((speed, turn), (x, y, theta, k)),
        "brockett_regular": ((-k1 * x1, -(k - k1) * x3 / x1 - k1 * x2), (x1, x2, x3, k, k1)),
        "brockett_push_off": ((-k3 * x3, -k2 * x2), (x1, x2, x3, k2, k3)),
    }


def right_hand_sides():
    """The plants' continuous kinematics (9) and (14) (Model Exchange's derivatives): the closed forms
    the Jacobians are taken of."""
    forms = closed_forms()
    return tuple(Formula(name, doc, forms[system][1], forms[system][0]) for name, system, doc in (
        ("unicycle_rhs", "unicycle", "The unicycle kinematics (9): (u1 cos theta, u1 sin theta, u2)."),
        ("brockett_rhs", "brockett", "Brockett's nonholonomic integrator (14): (u1, u2, x1 u2 - x2 u1).")))


def jacobians():
    """The exact Jacobians of the plants' right-hand sides (d f / d (state, input), for Model
    Exchange and linearization) and of the controllers' laws per branch (d (u1, u2) / d state, at
    the goal frame's pose: the goal at the origin, heading 0)."""
    forms = closed_forms()
    made = []
    for name, doc, wrt in (
            ("unicycle_jacobian", "d (dx/dt, dy/dt, dtheta/dt) / d (x, y, theta, u1, u2) of (9), row by row.", 5),
            ("brockett_jacobian", "d (dx1/dt, dx2/dt, dx3/dt) / d (x1, x2, x3, u1, u2) of (14), row by row.", 5),
            ("unicycle_regular_jacobian", "d (u1, u2) / d (x, y, theta) of the regular branch (12), u1 = tanh r, "
             "in the goal frame (r > 0, D != 0), row by row.", 3),
            ("unicycle_turn_jacobian", "d (u1, u2) / d (x, y, theta) of the turning branch u2 = k (theta_d - theta), "
             "u1 = tanh r, in the goal frame (r > 0), row by row.", 3),
            ("brockett_regular_jacobian", "d (u1, u2) / d (x1, x2, x3) of the regular branch of (17) (x1 != 0), "
             "row by row.", 3),
            ("brockett_push_off_jacobian", "d (u1, u2) / d (x1, x2, x3) of the x1 = 0 branch of (17), row by row.", 3),
            ("unicycle_output_jacobian", "d (h, D) / d (x, y, theta) of the output h and the denominator D of (12), "
             "in the goal frame (r > 0), row by row.", 3),
            ("polar_regular_jacobian", "d (u1, u2) / d (x, y, theta) of the polar law, its speed not saturated, in the "
             "goal frame (e > 0), row by row.", 3),
            ("polar_saturated_jacobian", "d (u1, u2) / d (x, y, theta) of the polar law, its speed saturated at "
             "sigma u_max, in the goal frame (e > 0), row by row.", 3)):
        functions, arguments = forms[name.removesuffix("_jacobian")]
        made.append(jacobian(name, doc, functions, arguments, arguments[:wrt]))
    return tuple(made)


FORMULAS = (_unicycle_step(), _brockett_step(), *_brockett_laws(), _dipole_field(), *_unicycle(), *_polar(), *right_hand_sides(),
            *jacobians())


class _Printing:
    """What both printers share: floats that round-trip, and squares as a product.

    ``x**2`` would be ``pow(x, 2)``: C compilers turn that into ``x*x`` while Python calls libm's
    ``pow``, which may differ by an ulp; ``x*x`` is the same in both."""

    def _print_Float(self, expr):
        return repr(float(expr))

    def _print_Pow(self, expr, *args, **kwargs):
        if expr.exp == 2:
            base = self.parenthesize(expr.base, 100)  # above every operator: a product of atoms
            return f"({base}*{base})"
        if expr.exp == -sp.S.Half:  # one over the square root in both (sympy's C would call pow)
            return self.RECIPROCAL.format(self._print(sp.sqrt(expr.base)))
        if expr.exp.is_number and expr.exp not in (-1, sp.S.Half):  # libm's pow, the exponent a double
            return f"{self.POW}({self._print(expr.base)}, {float(expr.exp)!r})"
        return super()._print_Pow(expr, *args, **kwargs)


class _Python(_Printing, PythonCodePrinter):
    """Python with ``math.`` functions (no numpy), total as C's libm is: where ``math`` raises or
    differs (``sin``/``cos`` of an infinity, ``floor`` of a non-finite number, ``min``/``max`` with a
    NaN, a division by zero), :mod:`dipole_fmu.core.c_math` gives C's value, so that every input, NaN and
    infinities included, gives the same doubles in both."""

    POW = "c_pow"
    RECIPROCAL = "c_div(1.0, {})"

    def _print_sin(self, expr):
        return f"c_sin({self._print(expr.args[0])})"

    def _print_cos(self, expr):
        return f"c_cos({self._print(expr.args[0])})"

    def _print_floor(self, expr):
        return f"c_floor({self._print(expr.args[0])})"

    def _print_Min(self, expr):
        return self._nested("c_fmin", expr.args)

    def _print_Max(self, expr):
        return self._nested("c_fmax", expr.args)

    def _print_Mul(self, expr):
        """sympy's ``CodePrinter._print_Mul`` with the division ``num/den`` as ``c_div(num, den)``."""
        text = super()._print_Mul(expr)
        c, e = expr.as_coeff_Mul()
        sign = "-" if c < 0 else ""
        body = _keep_coeff(-c, e) if c < 0 else expr
        args = body.as_ordered_factors() if self.order not in ("old", "none") else sp.Mul.make_args(body)
        if not any(a.is_commutative and a.is_Pow and a.exp.is_Rational and a.exp.is_negative for a in args):
            return text
        numerator, denominator = [], []
        for item in args:
            if item.is_commutative and item.is_Pow and item.exp.is_Rational and item.exp.is_negative:
                denominator.append(sp.Pow(item.base, -item.exp, evaluate=item.exp == -1))
            else:
                numerator.append(item)
        prec = precedence(expr)
        if len(numerator) == 1 and sign == "-":
            a_str = [self.parenthesize(numerator[0], 0.5 * (PRECEDENCE["Pow"] + PRECEDENCE["Mul"]))]
        else:
            a_str = [self.parenthesize(x, prec) for x in numerator] or ["1"]
        b_str = [self.parenthesize(x, prec) for x in denominator]
        return f"{sign}c_div({'*'.join(a_str)}, {'*'.join(b_str)})"

    def _print_Pow(self, expr, *args, **kwargs):
        if expr.exp == -1:
            return f"c_div(1, {self._print(expr.base)})"
        return super()._print_Pow(expr, *args, **kwargs)

    def _nested(self, name, args):
        first, *rest = args
        text = self._print(first)
        for arg in rest:
            text = f"{name}({text}, {self._print(arg)})"
        return text


class _C(_Printing, C99CodePrinter):
    """C99 with libm."""

    POW = "pow"
    RECIPROCAL = "(1.0/{})"


def _statements(formula):
    """(common subexpressions, results) of a formula after CSE, in evaluation order."""
    symbols = sp.numbered_symbols("t_")
    return sp.cse(list(formula.results), symbols=symbols, optimizations=None)


def python_source():
    """The text of :mod:`dipole_fmu.core.generated_formulas`."""
    out = ['"""Formulas generated by ``python -m dipole_fmu.packaging.codegen`` from :mod:`dipole_fmu.packaging.codegen` (do not edit).',
           "", "Standard library only: bundled into the pythonfmu FMUs.", '"""', "import math", "",
           "from .c_math import c_cos, c_div, c_floor, c_fmax, c_fmin, c_pow, c_sin", ""]
    printer = _Python()
    for f in FORMULAS:
        subs, results = _statements(f)
        out += ["", f"def {f.name}({', '.join(map(str, f.arguments))}):", f'    """{f.doc}"""']
        out += [f"    {s} = {printer.doprint(e)}" for s, e in (*f.definitions, *subs)]
        out.append(f"    return ({', '.join(printer.doprint(e) for e in results)},)")
        out.append("")
    return "\n".join(out).replace("\n\n\n\n", "\n\n\n").rstrip() + "\n"


_C_BANNER = "/* Generated by dipole_fmu.packaging.codegen from dipole_fmu/packaging/codegen.py (do not edit). */"


def _c_signature(f):
    return f"void {f.name}({', '.join(f'double {a}' for a in f.arguments)}, double *out)"


@functools.lru_cache(maxsize=None)
def c_header():
    """C99 declarations of the formulas (``formulas.h``): one ``out`` element per result."""
    out = [_C_BANNER, "#ifndef DIPOLE_FORMULAS_H", "#define DIPOLE_FORMULAS_H", ""]
    for f in FORMULAS:
        out += [f"/* {f.doc} ({len(f.results)} results) */", f"{_c_signature(f)};", ""]
    return "\n".join(out + ["#endif", ""])


@functools.lru_cache(maxsize=None)
def c_source():
    """C99 definitions of the formulas (``formulas.c``): ``void name(double args..., double *out)``."""
    out = [_C_BANNER, "#include <math.h>", ""]
    printer = _C()
    for f in FORMULAS:
        subs, results = _statements(f)
        out += [f"/* {f.doc} */", f"{_c_signature(f)} {{"]
        used = set().union(*(sp.sympify(e).free_symbols for _, e in (*f.definitions, *subs)),
                           *(sp.sympify(e).free_symbols for e in results))
        out += [f"    (void){a};" for a in f.arguments if a not in used]  # (a Jacobian's constant rows)
        out += [f"    const double {s} = {printer.doprint(e)};" for s, e in (*f.definitions, *subs)]
        out += [f"    out[{i}] = {printer.doprint(e)};" for i, e in enumerate(results)]
        out += ["}", ""]
    return "\n".join(out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--check", action="store_true", help="exit 1 if the committed module differs")
    args = ap.parse_args(argv)
    text = python_source()
    if args.check:
        if GENERATED_PY.read_text() != text:
            print(f"{GENERATED_PY}: stale: run python -m dipole_fmu.packaging.codegen", file=sys.stderr)
            return 1
        return 0
    GENERATED_PY.write_text(text)
    print(f"wrote {GENERATED_PY}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
