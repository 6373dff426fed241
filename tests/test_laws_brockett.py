"""Brockett law (17): derivation, closed form, decay rates, gain conditions, latched band."""
import math

import numpy as np
import pytest
import sympy as sp
from hypothesis import given, settings, strategies as st
from scipy.integrate import solve_ivp

from dipole_fmu.core.brockett import (PUSH_OFF, REGULAR, UNSET, BrockettGains, brockett_gain_problems,
                                      brockett_law, check_brockett_gains,
                                      regular_closed_loop)
from dipole_fmu.core.problems import ParameterError
from printed_laws import printed_u2_eq17b
from dipole_fmu.core.plants import brockett_rhs, brockett_step

FIG7_START = (1.0, 1.0, 1.0)


def test_eq17b_gives_dh_dt_equal_minus_k_h_symbolically():
    x1, x2, x3, k, u1 = sp.symbols("x1 x2 x3 k u1", real=True)
    u2 = -k * x3 / x1 - (x3 - x2 * x1) / x1**2 * u1
    xdot = (u1, u2, x1 * u2 - x2 * u1)  # (14)
    h = x1 * x3
    hdot = sum(sp.diff(h, v) * d for v, d in zip((x1, x2, x3), xdot))
    assert sp.simplify(hdot + k * h) == 0


@given(st.floats(-10, 10), st.floats(-10, 10), st.floats(-10, 10))
def test_simplified_u2_equals_printed_eq17b(x1, x2, x3):
    if abs(x1) < 1e-3:
        return
    g = BrockettGains(k=3.0, k1=1.0, band=1e-6)
    c = brockett_law(x1, x2, x3, g, REGULAR)
    assert c.u1 == -g.k1 * x1
    assert math.isclose(c.u2, printed_u2_eq17b(x1, x2, x3, g.k, c.u1), rel_tol=1e-9, abs_tol=1e-9)


def _closed_loop(g, x0, T, n=101):
    ts = np.linspace(0, T, n)
    sol = solve_ivp(lambda t, x: brockett_rhs(t, x, brockett_law(*x, g, REGULAR)[:2]),
                    (0, T), x0, t_eval=ts, rtol=1e-11, atol=1e-13)
    return ts, sol.y


@pytest.mark.parametrize("gains", [BrockettGains(3.0, 1.0), BrockettGains(5.0, 1.0), BrockettGains(3.0, 0.5),
                                   BrockettGains(3.0, 1.0, band=1e-9)])
def test_closed_form_matches_solve_ivp(gains):
    ts, y = _closed_loop(gains, FIG7_START, 6.0)
    exact = np.array([regular_closed_loop(t, FIG7_START, gains) for t in ts]).T
    assert np.allclose(y, exact, rtol=1e-7, atol=1e-9)


def test_x3_decays_at_rate_k_minus_k1_and_x1_at_k1():
    g = BrockettGains(k=4.0, k1=1.0)
    ts, y = _closed_loop(g, FIG7_START, 5.0)
    rate3 = -np.polyfit(ts, np.log(np.abs(y[2])), 1)[0]
    rate1 = -np.polyfit(ts, np.log(np.abs(y[0])), 1)[0]
    assert math.isclose(rate3, g.k - g.k1, rel_tol=1e-6)
    assert math.isclose(rate1, g.k1, rel_tol=1e-6)
    h = y[0] * y[2]
    assert np.allclose(h, h[0] * np.exp(-g.k * ts), rtol=1e-6)


def test_k_must_exceed_2_k1_for_bounded_u2():
    x0 = FIG7_START
    for k, grows in [(1.5, True), (2.0, False), (3.0, False)]:
        g = BrockettGains(k=k, k1=1.0)
        x1, x2, x3 = regular_closed_loop(20.0, x0, g)
        u2 = brockett_law(x1, x2, x3, g, REGULAR).u2
        assert (abs(u2) > 1e3) == grows
    # at k = 2 k1, x2 tends to -x3(0)/x1(0) instead of 0
    x2_inf = regular_closed_loop(40.0, (2.0, 0.5, 1.0), BrockettGains(k=2.0, k1=1.0))[1]
    assert math.isclose(x2_inf, -0.5, rel_tol=1e-6)
    assert brockett_gain_problems(BrockettGains(k=2.0, k1=1.0))
    assert not brockett_gain_problems(BrockettGains(k=2.01, k1=1.0))


def _sampled(x, g, T, dt):
    b, prev, switches, u2max, entry = UNSET, None, 0, 0.0, None
    for _ in range(int(round(T / dt))):
        c = brockett_law(*x, g, b)
        switches += prev is not None and c.branch != prev
        if c.branch == REGULAR and prev != REGULAR:
            entry = x
        prev = b = c.branch
        if c.branch == REGULAR:
            u2max = max(u2max, abs(c.u2))
        x = brockett_step(*x, c.u1, c.u2, dt)
    return x, switches, u2max, entry


@pytest.mark.parametrize("x0", [(0.0, 1.0, 1.0), (0.0, -0.5, 2.0), (1e-4, 1.0, -1.0), (0.0, 1.0, 0.0)])
def test_start_on_x1_zero_converges_with_at_most_one_switch(x0):
    g = BrockettGains(k=3.0, k1=1.0, band=0.05)
    x, switches, u2max, entry = _sampled(x0, g, 30.0, 1e-3)
    assert switches <= 1
    assert np.linalg.norm(x) < 1e-6
    # the documented peak of the regular branch, from the state at its entry:
    # |u2| <= (k - k1) max(|x3|/band, band) + k1 |x2|  (|x3/x1| only decays afterwards)
    if entry is None:  # (0, x2, 0): x1 = x3 = 0 is invariant under push-off, which converges alone
        assert switches == 0
        return
    e1, e2, e3 = entry
    assert u2max <= ((g.k - g.k1) * max(abs(e3) / g.band, g.band) + g.k1 * abs(e2)) * (1 + 1e-9)


def test_unlatched_band_would_chatter():
    # the regular branch drives |x1| back into any band: without latching, switching repeats
    g = BrockettGains(k=3.0, k1=1.0, band=0.05)
    x, b, switches = (0.0, 1.0, 1.0), UNSET, 0
    for _ in range(5000):
        c = brockett_law(*x, g, UNSET)  # no latch: recompute the branch from scratch
        switches += c.branch != b and b != UNSET
        b = c.branch
        x = brockett_step(*x, c.u1, c.u2, 1e-3)
    assert switches > 10


@given(st.floats(-1e6, 1e6), st.floats(-1e6, 1e6), st.floats(-1e6, 1e6),
       st.sampled_from([UNSET, REGULAR, PUSH_OFF]))
def test_outputs_finite_everywhere_including_x1_zero(x1, x2, x3, branch):
    for s in (x1, 0.0, -0.0, 5e-324):
        c = brockett_law(s, x2, x3, BrockettGains(), branch)
        assert math.isfinite(c.u1) and math.isfinite(c.u2)


@pytest.mark.parametrize("field,value", [("k", 0.0), ("k1", -1.0), ("k2", 0.0), ("k3", math.nan),
                                         ("band", 0.0), ("k", 1.5)])
def test_bad_gains_are_named(field, value):
    g = BrockettGains(**{field: value})
    with pytest.raises(ParameterError, match=field):
        check_brockett_gains(g)


@settings(max_examples=2000, deadline=None)
@given(*[st.floats(allow_nan=False, allow_infinity=False)] * 3)
def test_outputs_are_finite_for_every_finite_input(x1, x2, x3):
    # x1 = x3 = 1e200 made h = x1 x3 overflow to inf (6,159 of 60,000 random inputs in a fuzz run)
    for branch in (UNSET, REGULAR, PUSH_OFF):
        out = brockett_law(x1, x2, x3, BrockettGains(), branch)
        assert all(math.isfinite(v) for v in out[:3]), (x1, x2, x3, branch, out)
    assert brockett_law(1e200, 1.0, 1e200, BrockettGains()).h == 1.7976931348623157e308
