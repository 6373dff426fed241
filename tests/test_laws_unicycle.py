"""Unicycle law (12)/(13): identities, the corrected u2, Lyapunov-style decay of h, switching."""
import math

import numpy as np
import pytest
import sympy as sp
from hypothesis import given, settings, strategies as st
from scipy.integrate import solve_ivp

from dipole_fmu.core.fields import point_dipole_field
from dipole_fmu.core.problems import ParameterError
from dipole_fmu.core.unicycle import (AT_GOAL, BAND, EXACT_HEADING, REGULAR, TURN, UNSET, UnicycleGains,
                                      check_unicycle_gains, dipole_denominator, dipole_output,
                                      regular_u2,
                                      to_goal_frame, unicycle_gain_problems, unicycle_law)
from dipole_fmu.core.plants import unicycle_rhs, unicycle_step
from printed_laws import printed_u2_eq12, printed_u2_eq13

FIG3_START = (0.1, 0.5, -math.pi / 2)
poses = st.tuples(st.floats(-5, 5), st.floats(-5, 5), st.floats(-7, 7))
wide_poses = st.tuples(st.floats(-1e3, 1e3), st.floats(-1e3, 1e3), st.floats(-50, 50))


@given(poses)
def test_output_identities(q):
    x, y, theta = q
    if math.hypot(x, y) < 1e-9:
        return
    fx, fy = point_dipole_field(x, y)
    a = (math.sin(theta), -math.cos(theta))
    g1 = (math.cos(theta), math.sin(theta))
    h, d = dipole_output(x, y, theta), dipole_denominator(x, y, theta)
    assert math.isclose(h, -(a[0] * fx + a[1] * fy), abs_tol=1e-12)          # h = -a^T F
    assert math.isclose(d, 2 * (g1[0] * fx + g1[1] * fy), abs_tol=1e-12)     # D = 2 <g1, F>
    assert math.isclose(h * h + d * d / 4, fx * fx + fy * fy, rel_tol=1e-12)  # = |F|^2
    assert 1 - 1e-12 <= fx * fx + fy * fy <= 4 + 1e-12


def _dh_dt_residual_symbolic(u2_expr_builder):
    """dh/dt + k h along (9) for a u2 built from sympy symbols, simplified."""
    r, phi, th, k, u1 = sp.symbols("r phi theta k u1", real=True)
    x, y = r * sp.cos(phi), r * sp.sin(phi)
    h = sp.Rational(1, 2) * (3 * sp.sin(2 * phi - th) - sp.sin(th))
    d = 3 * sp.cos(2 * phi - th) + sp.cos(th)
    xdot, ydot = u1 * sp.cos(th), u1 * sp.sin(th)
    phidot = (x * ydot - y * xdot) / r**2
    u2 = u2_expr_builder(x, y, r, phi, th, k, u1, h, d)
    hdot = sp.diff(h, phi) * phidot + sp.diff(h, th) * u2
    return sp.simplify(sp.expand_trig(hdot + k * h)), (r, phi, th, k, u1)


def test_corrected_u2_gives_dh_dt_equal_minus_k_h_symbolically():
    res, _ = _dh_dt_residual_symbolic(
        lambda x, y, r, phi, th, k, u1, h, d:
        (2 * k * h + 6 * u1 * (x * sp.sin(th) - y * sp.cos(th)) * sp.cos(2 * phi - th) / r**2) / d)
    assert res == 0


def test_printed_eq12_and_eq13_do_not_regulate_h():
    # At a generic point the printed laws leave dh/dt + k h far from zero; ours gives zero.
    x, y, th, k = 0.4, 0.9, 0.3, 1.0
    u1 = math.tanh(math.hypot(x, y))
    phi = math.atan2(y, x)
    dphi = u1 * (x * math.sin(th) - y * math.cos(th)) / (x * x + y * y)

    def residual(u2):
        hdot = 3 * math.cos(2 * phi - th) * dphi - dipole_denominator(x, y, th) / 2 * u2
        return hdot + k * dipole_output(x, y, th)

    ours = regular_u2(x, y, th, k)
    assert abs(residual(ours)) < 1e-12
    assert abs(residual(printed_u2_eq12(x, y, th, k, u1))) > 0.1
    assert abs(residual(printed_u2_eq13(x, y, th, k, u1))) > 0.1


def _closed_loop_rhs(g):
    def rhs(t, q):
        c = unicycle_law(*q, g, UNSET)
        return unicycle_rhs(t, q, (c.u1, c.u2))
    return rhs


@pytest.mark.parametrize("k", [0.5, 1.0, 3.0])
def test_h_decays_exactly_exponentially_along_the_closed_loop(k):
    g = UnicycleGains(k=k)
    h0 = dipole_output(*FIG3_START)
    ts = np.linspace(0, 8, 81)
    sol = solve_ivp(_closed_loop_rhs(g), (0, 8), FIG3_START, t_eval=ts, rtol=1e-11, atol=1e-12)
    hs = np.array([dipole_output(*q) for q in sol.y.T])
    branches = {unicycle_law(*q, g).branch for q in sol.y.T}
    assert branches == {REGULAR}
    assert np.allclose(hs, h0 * np.exp(-k * ts), rtol=0, atol=1e-8)
    # and h is a Lyapunov function: |h| strictly decreasing
    assert np.all(np.diff(np.abs(hs)) < 0)


def test_band_is_never_entered_when_abs_h0_below_one():
    g = UnicycleGains(k=1.0, epsilon=0.1)
    rng = np.random.default_rng(3)
    for _ in range(20):
        q0 = rng.uniform([-2, -2, -math.pi], [2, 2, math.pi])
        if abs(dipole_output(*q0)) >= math.sqrt(1 - g.epsilon**2 / 4):
            continue
        q, b = tuple(q0), UNSET
        for _ in range(2000):
            c = unicycle_law(*q, g, b)
            assert c.branch == REGULAR
            b = c.branch
            q = unicycle_step(*q, c.u1, c.u2, 1e-3)


def _switches(q, g, T, dt):
    b, prev, switches = UNSET, None, 0
    for _ in range(int(round(T / dt))):
        c = unicycle_law(*q, g, b)
        switches += prev is not None and c.branch != prev
        prev = b = c.branch
        q = unicycle_step(*q, c.u1, c.u2, dt)
    return switches


def _switches_sampled(q, g, T, dt):
    """Switch count and final heading of the sampled loop, remembering D as the FMU does."""
    b, prev, switches, d_prev = UNSET, None, 0, None
    for _ in range(int(round(T / dt))):
        c = unicycle_law(*q, g, b, previous_d=d_prev)
        switches += prev is not None and c.branch != prev
        prev = b = c.branch
        d_prev = c.d
        q = unicycle_step(*q, c.u1, c.u2, dt)
    return switches, q


def test_band_is_not_stepped_over_at_the_default_epsilon():
    # with epsilon = 1e-3, D jumps across the band between two samples; remembering D's sign
    # makes the sampled law enter the band anyway, at both step sizes alike
    q0 = (1.0, 0.3, math.pi / 2)
    g = UnicycleGains(k=0.2)  # default epsilon = 1e-3, epsilon_exit = 0.5
    (s3, q3), (s4, q4) = (_switches_sampled(q0, g, 5.0, dt) for dt in (1e-3, 1e-4))
    assert s3 == s4 and abs(q3[2] - q4[2]) < 0.02
    assert _switches(q0, g, 5.0, 1e-3) < s3  # without the memory (plain |D| test) it misses the band


def test_hysteresis_bounds_the_switching_rate_independently_of_the_step():
    # small k near the +x axis: the band is a sliding surface (MATH-NOTES)
    q0 = (1.0, 0.3, math.pi / 2)
    latched = UnicycleGains(k=0.2, epsilon=1e-2, epsilon_exit=0.5)
    plain = UnicycleGains(k=0.2, epsilon=1e-2, epsilon_exit=1.0000001e-2)
    s_latched = [_switches(q0, latched, 5.0, dt) for dt in (1e-3, 1e-4)]
    s_plain = [_switches(q0, plain, 5.0, dt) for dt in (1e-3, 1e-4)]
    assert max(s_latched) <= 12 and abs(s_latched[0] - s_latched[1]) <= 2
    assert s_plain[1] > 4 * s_plain[0] > 100  # without hysteresis: chatter at the step rate


@settings(max_examples=300)
@given(st.one_of(poses, wide_poses), st.sampled_from([UNSET, REGULAR, BAND, TURN]), st.sampled_from([0, 1]))
def test_outputs_finite_and_bounded_everywhere(q, branch, mode):
    g = UnicycleGains(k=2.0, epsilon=1e-3, heading_mode=mode)
    if mode == 0 and branch == TURN:
        branch = UNSET
    c = unicycle_law(*q, g, branch)
    assert 0.0 <= c.u1 <= 1.0  # tanh r rounds to 1.0 beyond r ~ 19
    bound = (4 * g.k + 6) / g.epsilon if c.branch == REGULAR else g.k * math.pi
    assert c.branch != AT_GOAL or (c.u1, c.u2) == (0.0, 0.0)
    assert math.isfinite(c.u2) and abs(c.u2) <= bound * (1 + 1e-12)


@pytest.mark.parametrize("q", [
    (0.0, 0.0, 0.0), (0.0, 0.0, 2.0),            # r = 0
    (1.0, 0.0, math.pi / 2),                     # D = 3 cos(-pi/2) + cos(pi/2) = 0
    (0.0, 1.0, math.pi / 2 + math.acos(-1 / 2) - math.pi / 2),
    (1e-300, -1e-300, 1.0), (1e12, -1e12, 1e6),
])
def test_singular_points_give_finite_outputs(q):
    for mode in (0, 1):
        c = unicycle_law(*q, UnicycleGains(heading_mode=mode))
        assert all(math.isfinite(v) for v in (c.u1, c.u2, c.h, c.d))


def _run(q, g, T, dt=1e-3):
    b = UNSET
    for _ in range(int(round(T / dt))):
        c = unicycle_law(*q, g, b)
        b = c.branch
        q = unicycle_step(*q, c.u1, c.u2, dt)
    return q


@pytest.mark.parametrize("q0", [FIG3_START, (-1.0, 0.5, 0.3), (-0.5, -1.0, 2.5), (0.5, 1.0, 0.0)])
def test_paper_mode_final_heading_follows_the_sign_of_D0(q0):
    g = UnicycleGains(k=1.0)
    x, y, th = _run(q0, g, 30.0)
    assert math.hypot(x, y) < 1e-4
    expected = 0.0 if dipole_denominator(*q0) > 0 else math.pi
    err = (th - expected + math.pi) % (2 * math.pi) - math.pi
    assert abs(err) < 0.05


@pytest.mark.parametrize("goal", [(0.0, 0.0, 0.0), (1.0, -2.0, 2.0), (-3.0, 1.0, -1.0)])
def test_exact_heading_mode_reaches_the_goal_heading(goal):
    g = UnicycleGains(k=1.0, x_goal=goal[0], y_goal=goal[1], theta_goal=goal[2], heading_mode=EXACT_HEADING)
    for q0 in [(goal[0] + 0.1, goal[1] + 0.5, -math.pi / 2), (goal[0] - 1.0, goal[1] + 1.0, goal[2] + 3.0)]:
        x, y, th = _run(q0, g, 60.0)
        assert math.hypot(x - goal[0], y - goal[1]) < 1e-4
        assert abs((th - goal[2] + math.pi) % (2 * math.pi) - math.pi) < 0.05


def test_robot_stays_at_the_goal_once_reached():
    g = UnicycleGains(x_goal=-3.0, y_goal=1.0, theta_goal=-1.0, heading_mode=EXACT_HEADING)
    x, y, th = _run((-4.0, 2.0, 2.0), g, 60.0)  # r reaches rounding level near t = 30
    assert math.hypot(x + 3.0, y - 1.0) <= 1e-9
    assert abs((th + 1.0 + math.pi) % (2 * math.pi) - math.pi) < 1e-3
    assert unicycle_law(x, y, th, g).branch == AT_GOAL


def test_turn_in_place_phase_does_not_translate():
    g = UnicycleGains(heading_mode=EXACT_HEADING)
    c = unicycle_law(0.1, 0.5, -math.pi / 2, g)
    assert c.branch == TURN and c.u1 == 0.0 and c.u2 != 0.0


@given(poses, st.tuples(st.floats(-3, 3), st.floats(-3, 3), st.floats(-3, 3)))
def test_goal_pose_law_is_the_origin_law_in_the_goal_frame(q, goal):
    g = UnicycleGains(x_goal=goal[0], y_goal=goal[1], theta_goal=goal[2])
    # the goal frame computed independently: z = (p - p_goal) exp(-i theta_goal)
    z = complex(q[0] - goal[0], q[1] - goal[1]) * complex(math.cos(goal[2]), -math.sin(goal[2]))
    local = (z.real + 0.0, z.imag + 0.0, q[2] - goal[2])
    assert np.allclose(local, to_goal_frame(*q, *goal), atol=1e-12)
    if math.hypot(local[0], local[1]) < 1e-9:
        return  # at the goal itself phi (hence h) depends on rounding
    a, b = unicycle_law(*q, g), unicycle_law(*local, UnicycleGains())
    assert a.branch == b.branch
    assert np.allclose(a[:4], b[:4], rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("field,value", [
    ("k", 0.0), ("k", -1.0), ("k", math.nan), ("epsilon", 0.0), ("epsilon_exit", 2.5),
    ("epsilon_exit", 1e-4), ("x_goal", math.inf), ("heading_mode", 3), ("align_tol", 2.0),
    ("r_stop", -1.0),
])
def test_bad_parameters_are_named(field, value):
    g = UnicycleGains(**{field: value})
    problems = unicycle_gain_problems(g)
    assert problems and field in problems[0]
    with pytest.raises(ParameterError, match=field):
        check_unicycle_gains(g)
    assert unicycle_gain_problems(UnicycleGains()) == []


def test_paper_fig5_switch_comes_from_the_literal_eq13_not_from_the_corrected_law():
    """Fig. 5 shows D crossing zero (negative to positive) near t = 0.04 from the Fig. 3 start.

    The literal upper branch of (13), evaluated with h = a^T F, reproduces that crossing; the
    corrected law never brings D to zero from this start (|h0| < 1), so it does not switch.
    """
    g = UnicycleGains(k=1.0, epsilon=1e-3)

    def literal(t, q):
        x, y, th = q
        u1 = math.tanh(math.hypot(x, y))
        d = dipole_denominator(x, y, th)
        if abs(d) <= g.epsilon:
            fx, fy = point_dipole_field(x, y)
            u2 = g.k * ((math.atan2(fy, fx) - th + math.pi) % (2 * math.pi) - math.pi)
        else:
            u2 = (  # printed (13), upper branch, with h = a^T F = -dipole_output
                2 * g.k * (-dipole_output(x, y, th))
                - 6 * u1 / (x * x + y * y) * (x * math.sin(th) - y * math.cos(th)) * math.cos(2 * math.atan2(y, x) - th)
            ) / ((x * x + y * y) * d)
        return unicycle_rhs(t, q, (u1, u2))

    ts = np.linspace(0, 0.1, 1001)
    sol = solve_ivp(literal, (0, 0.1), FIG3_START, t_eval=ts, max_step=1e-4)
    d = np.array([dipole_denominator(*q) for q in sol.y.T])
    first = ts[np.argmax(d > 0)]
    assert d[0] < 0 and np.any(d > 0) and 0.02 < first < 0.08
    sol = solve_ivp(_closed_loop_rhs(g), (0, 8), FIG3_START, t_eval=np.linspace(0, 8, 801), rtol=1e-10, atol=1e-12)
    assert all(dipole_denominator(*q) < -1.0 for q in sol.y.T)
