"""The exact Jacobians of the laws and plants (generated from the sympy formulas,
:func:`dipole_fmu.packaging.codegen.jacobians`), the library's and the native FMUs' directional
derivatives (FMI 2.0's fmi2GetDirectionalDerivative, one call per known): against sympy's own
derivatives of the closed forms evaluated in mpmath at 50 digits (not through the generated code),
and against central finite differences of the library's laws and plants, on 10,000 random points
per model and branch away from r = 0, the band D = 0, x1 = 0, the wraps and the wheel plant's
kinks (MARGIN)."""
import ctypes
import math

import mpmath
import numpy as np
import pytest
import sympy as sp

from conftest import fmu_path
from dipole_fmu.core import brockett, plants, polar, unicycle
from dipole_fmu.packaging.codegen import closed_forms
from dipole_fmu.sim.instance import MODEL_EXCHANGE, FmuInstance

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


def _check(j, reference, numeric, fmu=None):
    """The library's Jacobian (and the FMU's) within 1e-10 of sympy's in mpmath, relative to its norm,
    and within 1e-6 of central differences."""
    assert _error(j, reference) <= 1e-10
    assert np.linalg.norm(np.array(j) - numeric) <= 1e-6 * max(np.linalg.norm(numeric), 1.0)
    if fmu is not None:
        assert _error(fmu, reference) <= 1e-10, (fmu, reference)


class FmuJacobian:
    """A native FMU's Jacobian d unknowns / d knowns by fmi2GetDirectionalDerivative, column by
    column (unit seeds). Model Exchange (``states``: the plant's state outputs are the knowns too):
    initialized, in continuous-time mode, the states set with fmi2SetContinuousStates."""

    def __init__(self, path, unknowns, knowns, start=(), interface=None):
        self.inst = FmuInstance(path, "jacobian", **({"interface": interface} if interface else {}))
        self.inst.initialize(0.0, 1.0, **dict(start))
        if interface == MODEL_EXCHANGE:
            self.inst.update_discrete_states()
            self.inst.model_exchange("continuous-time mode")
        vr = lambda names: (ctypes.c_uint * len(names))(*[self.inst.vr(n) for n in names])  # noqa: E731
        self.unknowns, self.knowns = vr(unknowns), vr(knowns)
        self.nu, self.nk = len(unknowns), len(knowns)
        self.out = (ctypes.c_double * self.nu)()
        self.seeds = [(ctypes.c_double * self.nk)(*[float(i == j) for i in range(self.nk)]) for j in range(self.nk)]

    def __call__(self, **values):
        reals = {n: v for n, v in values.items() if self.inst.variable(n).type == "Real"}
        if len(reals) < len(values):
            self.inst.set(**{n: v for n, v in values.items() if n not in reals})
        # the Real values in one fmi2SetReal
        vrs = (ctypes.c_uint * len(reals))(*[self.inst.vr(n) for n in reals])
        self.inst.call("fmi2SetReal", vrs, len(reals), (ctypes.c_double * len(reals))(*reals.values()))
        return self.at()

    def at(self):
        columns = []
        for seed in self.seeds:
            self.inst.call("fmi2GetDirectionalDerivative", self.unknowns, self.nu, self.knowns, self.nk, seed, self.out)
            columns.append(list(self.out))
        return np.array(columns).T

    def free(self):
        self.inst.free()


@pytest.fixture(scope="module")
def controllers(fmu_dir):
    """The native controllers' Jacobians (co-simulation: the branch of the decision at the inputs)."""
    made = {"unicycle": FmuJacobian(fmu_path(fmu_dir, "DipoleUnicycleController", "native"), ("u1", "u2", "h", "d"),
                                    ("x", "y", "theta")),
            "unicycle-turn": FmuJacobian(fmu_path(fmu_dir, "DipoleUnicycleController", "native"), ("u1", "u2", "h", "d"),
                                         ("x", "y", "theta"), {"heading_mode": 1}),
            "brockett": FmuJacobian(fmu_path(fmu_dir, "DipoleBrockettController", "native"), ("u1", "u2", "h"),
                                    ("x1", "x2", "x3")),
            "polar": FmuJacobian(fmu_path(fmu_dir, "PolarUnicycleController", "native"), ("u1", "u2"),
                                 ("x", "y", "theta"))}
    yield made
    for f in made.values():
        f.free()


@pytest.mark.slow  # (70,000 evaluations at 50 digits)
@pytest.mark.parametrize("branch", [unicycle.REGULAR, unicycle.BAND, unicycle.TURN])
def test_unicycle_law_jacobian(branch, controllers):
    rng = np.random.default_rng(branch)
    reference = _mpmath_jacobian("unicycle_regular" if branch == unicycle.REGULAR else "unicycle_turn", 3)
    outputs = _mpmath_jacobian("unicycle_output", 3)
    # the FMU decides the branch from its inputs (co-simulation, before a step): a band wide enough for
    # random poses to fall in it, or the turn in place of heading_mode 1
    fmu = controllers["unicycle-turn" if branch == unicycle.TURN else "unicycle"]
    band = {"epsilon": 1.9, "epsilon_exit": 1.95} if branch == unicycle.BAND else {"epsilon": 1e-3, "epsilon_exit": 0.5}
    checked = 0
    while checked < POINTS:
        goal = rng.uniform(-2, 2, 3)
        g = unicycle.UnicycleGains(k=float(rng.uniform(0.2, 3)), x_goal=goal[0], y_goal=goal[1], theta_goal=goal[2],
                                   heading_mode=int(branch == unicycle.TURN), **band)
        pose = (goal[0] + rng.uniform(-3, 3), goal[1] + rng.uniform(-3, 3), rng.uniform(-math.pi, math.pi))
        r, phi, th, h, d, misalignment, _ = unicycle.unicycle_geometry(*pose, g)
        if r < MARGIN or abs(misalignment) > math.pi - MARGIN or abs(abs(d) - g.epsilon) < MARGIN or (
                abs(abs(misalignment) - g.align_tol) < MARGIN):
            continue  # (too near r = 0, the wrap of theta_d - theta or a switch)
        if unicycle.unicycle_law(*pose, g).branch != branch:
            continue
        j = unicycle.law_jacobian(*pose, g, branch)
        xr, yr, thr = unicycle.to_goal_frame(*pose, *goal)
        c, s = math.cos(goal[2]), math.sin(goal[2])
        rotation = np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]])  # (the goal frame's)
        exact = reference(xr, yr, thr, g.k) @ rotation
        if branch == unicycle.TURN:
            exact[0] = 0.0
        numeric = _central(lambda q: unicycle.unicycle_law(*q, g, branch=branch, hold=True)[:2], pose)
        at = fmu(k=g.k, x_goal=goal[0], y_goal=goal[1], theta_goal=goal[2], **band, x=pose[0], y=pose[1], theta=pose[2])
        assert fmu.inst.get("branch")[0] == branch
        _check(j, exact, numeric, at[:2])
        if branch == unicycle.REGULAR:  # (h and D are the same on every branch)
            exact_hd = outputs(xr, yr, thr) @ rotation
            _check(unicycle.output_jacobian(*pose, g), exact_hd,
                   _central(lambda q: unicycle.unicycle_law(*q, g, branch=branch, hold=True)[2:4], pose), at[2:])
        checked += 1


@pytest.mark.slow
@pytest.mark.parametrize("branch", [brockett.REGULAR, brockett.PUSH_OFF])
def test_brockett_law_jacobian(branch, controllers):
    rng = np.random.default_rng(10 + branch)
    name = "brockett_regular" if branch == brockett.REGULAR else "brockett_push_off"
    reference = _mpmath_jacobian(name, 3)
    fmu = controllers["brockett"]
    checked = 0
    while checked < POINTS:
        g = brockett.BrockettGains(k=float(rng.uniform(2.5, 5)), k1=float(rng.uniform(0.2, 1.2)),
                                   k2=float(rng.uniform(0.2, 3)), k3=float(rng.uniform(0.2, 3)),
                                   band=0.01 if branch == brockett.REGULAR else 3.5)
        x = rng.uniform(-3, 3, 3)
        if branch == brockett.REGULAR and abs(x[0]) < MARGIN:
            x[0] = math.copysign(MARGIN + abs(x[0]), x[0])
        if brockett.next_branch(brockett.UNSET, x[0], x[2], g.band) != branch or (
                branch == brockett.PUSH_OFF and min(g.band - abs(x[0]), abs(x[2]) - g.band * abs(x[0])) < MARGIN):
            continue  # (the FMU decides the branch from its inputs: a band that holds random states, away from its edge)
        j = brockett.law_jacobian(*x, g, branch)
        exact = reference(*x, g.k, g.k1) if branch == brockett.REGULAR else reference(*x, g.k2, g.k3)
        numeric = _central(lambda q: brockett.brockett_law(*q, g, branch=branch, hold=True)[:2], x)
        at = fmu(k=g.k, k1=g.k1, k2=g.k2, k3=g.k3, band=g.band, x1=x[0], x2=x[1], x3=x[2])
        assert fmu.inst.get("branch")[0] == branch
        _check(j, exact, numeric, at[:2])
        assert np.array_equal(at[2], [x[2], 0.0, x[0]])  # h = x1 x3
        checked += 1


@pytest.mark.slow
@pytest.mark.parametrize("branch", [polar.REGULAR, polar.SATURATED])
def test_polar_law_jacobian(branch, controllers):
    rng = np.random.default_rng(30 + branch)
    reference = _mpmath_jacobian("polar_regular" if branch == polar.REGULAR else "polar_saturated", 3)
    fmu = controllers["polar"]
    checked = 0
    while checked < POINTS:
        goal = rng.uniform(-2, 2, 3)
        g = polar.PolarGains(gamma=float(rng.uniform(0.5, 4)), k=float(rng.uniform(1, 8)), h=float(rng.uniform(0.3, 2)),
                             u_max=float(rng.uniform(0.3, 3)), x_goal=goal[0], y_goal=goal[1], theta_goal=goal[2])
        pose = (goal[0] + rng.uniform(-3, 3), goal[1] + rng.uniform(-3, 3), rng.uniform(-math.pi, math.pi))
        e, bearing, alpha = polar.polar_state(*pose, g)
        free = g.gamma * e * math.cos(alpha)
        if e < MARGIN or abs(abs(bearing) - math.pi) < MARGIN or abs(abs(alpha) - math.pi) < MARGIN or (
                abs(abs(free) - g.u_max) < MARGIN) or polar.polar_law(*pose, g).branch != branch:
            continue  # (too near the goal, a wrap, or the saturation's switch)
        j = polar.law_jacobian(*pose, g, branch)
        xr, yr, thr = unicycle.to_goal_frame(*pose, *goal)
        turns = round((alpha - (math.atan2(-yr, -xr) - thr)) / (2 * math.pi))
        c, s = math.cos(goal[2]), math.sin(goal[2])
        args = (g.gamma, g.k, g.h, turns) if branch == polar.REGULAR else (g.k, g.h, g.u_max, math.copysign(1.0, free), turns)
        exact = reference(xr, yr, thr, *args) @ np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]])
        numeric = _central(lambda q: polar.polar_law(*q, g)[:2], pose)
        at = fmu(gamma=g.gamma, k=g.k, h=g.h, u_max=g.u_max, x_goal=goal[0], y_goal=goal[1], theta_goal=goal[2],
                 x=pose[0], y=pose[1], theta=pose[2])
        _check(j, exact, numeric, at)
        checked += 1


def _plant(fmu_dir, name, saturation=None):
    start = {} if saturation is None else {"saturation": saturation}
    states = ("x1", "x2", "x3") if name == "BrockettPlant" else ("x", "y", "theta")
    unknowns = tuple(f"der({s})" for s in states) + (("v", "omega", "s", "w_R", "w_L") if saturation is not None else ())
    return FmuJacobian(fmu_path(fmu_dir, name, "native"), unknowns, states + ("u1", "u2"), start, MODEL_EXCHANGE)


@pytest.mark.slow
@pytest.mark.parametrize("plant", ["unicycle", "brockett"])
def test_plant_jacobians(plant, fmu_dir):
    rng = np.random.default_rng(20)
    reference = _mpmath_jacobian(plant, 5)
    jacobian, rhs = {"unicycle": (plants.unicycle_jacobian, plants.unicycle_rhs),
                     "brockett": (plants.brockett_jacobian, plants.brockett_rhs)}[plant]
    fmu = _plant(fmu_dir, {"unicycle": "UnicyclePlant", "brockett": "BrockettPlant"}[plant])
    states = (ctypes.c_double * 3)()
    try:
        for _ in range(POINTS):
            q = rng.uniform(-3, 3, 5)
            j = jacobian(q[:3], q[3:])
            numeric = _central(lambda v: rhs(0.0, v[:3], v[3:]), q)
            states[:] = q[:3]
            fmu.inst.model_exchange("set states", states, 3)
            _check(j, reference(*q), numeric, fmu(u1=q[3], u2=q[4]))
    finally:
        fmu.free()


def _applied_closed_form(saturation):
    """d (v, omega, s, w_R, w_L) / d (u1, u2) of the wheel limit as sympy's derivatives of its closed
    form (Max, Abs, Min: exact where differentiable), an mpmath function of (u1, u2, r, b, w_max)."""
    u1, u2, r, b, w_max = sp.symbols("u1 u2 r b w_max", real=True)
    w_r, w_l = (u1 + u2 * b / 2) / r, (u1 - u2 * b / 2) / r
    s = sp.Min(1, w_max / sp.Max(sp.Abs(w_r), sp.Abs(w_l)))
    if saturation == plants.SCALE:
        applied = (s * u1, s * u2, s, s * w_r, s * w_l)
    else:
        clip_r, clip_l = sp.Max(-w_max, sp.Min(w_max, w_r)), sp.Max(-w_max, sp.Min(w_max, w_l))
        applied = (r * (clip_r + clip_l) / 2, r * (clip_r - clip_l) / b, s, clip_r, clip_l)
    matrix = sp.Matrix(applied).jacobian(sp.Matrix([u1, u2]))
    f = sp.lambdify((u1, u2, r, b, w_max), matrix, modules="mpmath", cse=True)

    def evaluate(*values):
        with mpmath.workdps(50):
            return np.array(mpmath.matrix(f(*[mpmath.mpf(v) for v in values])).tolist(), dtype=float)
    return evaluate


@pytest.mark.slow
@pytest.mark.parametrize("saturation", [plants.SCALE, plants.CLIP])
def test_differential_drive_jacobians(saturation, fmu_dir):
    rng = np.random.default_rng(40 + saturation)
    applied_exact = _applied_closed_form(saturation)
    unicycle_exact = _mpmath_jacobian("unicycle", 5)
    params = {"r": 0.05, "b": 0.3, "w_max": 20.0, "saturation": saturation}
    fmu = _plant(fmu_dir, "DifferentialDrivePlant", saturation)
    states = (ctypes.c_double * 3)()
    checked, binding = 0, 0
    try:
        while checked < POINTS:
            q = np.concatenate([rng.uniform(-3, 3, 3), rng.uniform(-1.5, 1.5, 1), rng.uniform(-8, 8, 1)])
            half = q[4] * params["b"] / 2
            w = ((q[3] + half) / params["r"], (q[3] - half) / params["r"])
            if (abs(max(map(abs, w)) - params["w_max"]) < 20 * MARGIN or abs(abs(w[0]) - abs(w[1])) < 20 * MARGIN
                    or min(abs(abs(x) - params["w_max"]) for x in w) < 20 * MARGIN):
                continue  # (near a kink: where the limit starts to bind, |w_R| = |w_L|, a clipped wheel's limit)
            applied = plants.differential_drive_applied(q[3], q[4], *params.values())
            a = applied_exact(q[3], q[4], params["r"], params["b"], params["w_max"])
            f = unicycle_exact(*q[:3], applied[0], applied[1])
            exact = np.hstack([f[:, :3], f[:, 3:] @ a[:2]])  # (the chain rule through the applied speeds)
            j = plants.differential_drive_jacobian(q[:3], q[3:], params)
            numeric = _central(lambda v: plants.differential_drive_rhs(0.0, v[:3], v[3:], params), q)
            states[:] = q[:3]
            fmu.inst.model_exchange("set states", states, 3)
            at = fmu(u1=q[3], u2=q[4])
            _check(j, exact, numeric, at[:3])
            applied_numeric = _central(lambda u: plants.differential_drive_applied(u[0], u[1], *params.values()), q[3:])
            _check(plants.differential_drive_applied_jacobian(q[3], q[4], *params.values()), a, applied_numeric,
                   at[3:, 3:])
            assert not at[3:, :3].any()  # (what it applies does not depend on the state)
            binding += applied[2] < 1.0
            checked += 1
    finally:
        fmu.free()
    assert 0.2 * POINTS < binding < 0.8 * POINTS  # both regimes, each in many points
