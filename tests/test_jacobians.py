"""The exact Jacobians of the laws and plants (generated from the sympy formulas,
:func:`dipole_fmu.packaging.codegen.jacobians`): against sympy's own derivatives of the closed
forms evaluated in mpmath at 50 digits (not through the generated code), and against central
finite differences of the library's laws and plants, on 10,000 random points per model and branch
away from r = 0, the band D = 0 and x1 = 0."""
import math

import mpmath
import numpy as np
import pytest
import sympy as sp

from dipole_fmu.core import brockett, plants, unicycle
from dipole_fmu.packaging.codegen import closed_forms

POINTS = 10_000
#: the distance kept from where a Jacobian does not exist or the branch would switch
MARGIN = 0.05


def _mpmath_jacobian(name, wrt):
    """sympy's derivatives of a closed form, as an mpmath function (50 digits): its arguments -> rows."""
    functions, arguments = closed_forms()[name]
    matrix = sp.Matrix(functions).jacobian(sp.Matrix(arguments[:wrt]))
    f = sp.lambdify(arguments, matrix, modules="mpmath", cse=True)

    def evaluate(*values):
        """The derivatives at ``values``, computed in 50 digits, rounded to doubles (a relative
        error of 1e-16, far below what is checked)."""
        with mpmath.workdps(50):
            return np.array(mpmath.matrix(f(*[mpmath.mpf(v) for v in values])).tolist(), dtype=float)
    return evaluate


def _error(j, reference):
    """The norm of (j - reference) over that of the reference (Frobenius)."""
    norm = np.linalg.norm(reference)
    return np.linalg.norm(np.array(j) - reference) / (norm if norm else 1.0)


def _central(f, point, h=1e-6):
    """Central differences of f (a vector function of a vector) at ``point``."""
    point = np.asarray(point, dtype=float)
    columns = []
    for i in range(len(point)):
        step = h * max(1.0, abs(point[i]))
        up, down = point.copy(), point.copy()
        up[i] += step
        down[i] -= step
        columns.append((np.asarray(f(up)) - np.asarray(f(down))) / (2 * step))
    return np.array(columns).T


def _check(j, reference, numeric):
    assert _error(j, reference) <= 1e-10
    assert np.linalg.norm(np.array(j) - numeric) <= 1e-6 * max(np.linalg.norm(numeric), 1.0)


@pytest.mark.slow  # (70,000 evaluations at 50 digits)
@pytest.mark.parametrize("branch", [unicycle.REGULAR, unicycle.BAND, unicycle.TURN])
def test_unicycle_law_jacobian(branch):
    rng = np.random.default_rng(branch)
    reference = _mpmath_jacobian("unicycle_regular" if branch == unicycle.REGULAR else "unicycle_turn", 3)
    checked = 0
    while checked < POINTS:
        goal = rng.uniform(-2, 2, 3)
        g = unicycle.UnicycleGains(k=float(rng.uniform(0.2, 3)), x_goal=goal[0], y_goal=goal[1], theta_goal=goal[2])
        pose = (goal[0] + rng.uniform(-3, 3), goal[1] + rng.uniform(-3, 3), rng.uniform(-math.pi, math.pi))
        r, phi, th, h, d, misalignment, _ = unicycle.unicycle_geometry(*pose, g)
        if r < MARGIN or (branch == unicycle.REGULAR and abs(d) < MARGIN) or abs(misalignment) > math.pi - MARGIN:
            continue  # (too near r = 0, the band or the wrap of theta_d - theta)
        j = unicycle.law_jacobian(*pose, g, branch)
        xr, yr, thr = unicycle.to_goal_frame(*pose, *goal)
        c, s = math.cos(goal[2]), math.sin(goal[2])
        exact = reference(xr, yr, thr, g.k) @ np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]])  # (the goal frame's rotation)
        if branch == unicycle.TURN:
            exact[0] = 0.0
        numeric = _central(lambda q: unicycle.unicycle_law(*q, g, branch=branch, hold=True)[:2], pose)
        _check(j, exact, numeric)
        checked += 1


@pytest.mark.slow
@pytest.mark.parametrize("branch", [brockett.REGULAR, brockett.PUSH_OFF])
def test_brockett_law_jacobian(branch):
    rng = np.random.default_rng(10 + branch)
    name = "brockett_regular" if branch == brockett.REGULAR else "brockett_push_off"
    reference = _mpmath_jacobian(name, 3)
    for _ in range(POINTS):
        g = brockett.BrockettGains(k=float(rng.uniform(2.5, 5)), k1=float(rng.uniform(0.2, 1.2)),
                                   k2=float(rng.uniform(0.2, 3)), k3=float(rng.uniform(0.2, 3)))
        x = rng.uniform(-3, 3, 3)
        if branch == brockett.REGULAR and abs(x[0]) < MARGIN:
            x[0] = math.copysign(MARGIN + abs(x[0]), x[0])
        j = brockett.law_jacobian(*x, g, branch)
        exact = reference(*x, g.k, g.k1) if branch == brockett.REGULAR else reference(*x, g.k2, g.k3)
        numeric = _central(lambda q: brockett.brockett_law(*q, g, branch=branch, hold=True)[:2], x)
        _check(j, exact, numeric)


@pytest.mark.slow
@pytest.mark.parametrize("plant", ["unicycle", "brockett"])
def test_plant_jacobians(plant):
    rng = np.random.default_rng(20)
    reference = _mpmath_jacobian(plant, 5)
    jacobian, rhs = {"unicycle": (plants.unicycle_jacobian, plants.unicycle_rhs),
                     "brockett": (plants.brockett_jacobian, plants.brockett_rhs)}[plant]
    for _ in range(POINTS):
        q = rng.uniform(-3, 3, 5)
        j = jacobian(q[:3], q[3:])
        numeric = _central(lambda v: rhs(0.0, v[:3], v[3:]), q)
        _check(j, reference(*q), numeric)
