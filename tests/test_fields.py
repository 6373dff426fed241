"""Fields (5), (7), (8) and the flow lines (6)."""
import math

import numpy as np
import pytest

from dipole_fmu.analysis.field_arrays import dipole_like_field, flow_line, point_dipole_polar
from dipole_fmu.core.fields import brockett_field, flow_line_constant, point_dipole_field, point_dipole_heading

ANGLES = np.linspace(-math.pi, math.pi, 37)[:-1] + 0.01


@pytest.mark.parametrize("phi", ANGLES)
def test_planar_field_is_the_point_dipole_direction_of_eq7(phi):
    r = 0.7
    x, y = r * math.cos(phi), r * math.sin(phi)
    p = np.array([1.0, 0.0])
    rhat = np.array([x, y]) / r
    e7 = 3 * (p @ rhat) * rhat - p  # (7) without 1/(4 pi eps0 r^3)
    assert np.allclose(point_dipole_field(x, y), e7, atol=1e-14)
    # (5): the same field in polar components
    er, et = point_dipole_polar(r, phi)
    e5 = (er * rhat + et * np.array([-rhat[1], rhat[0]])) * r**3
    assert np.allclose(e5, e7, atol=1e-12)
    # |F|^2 = 1 + 3 cos^2 phi, in [1, 4]
    assert math.isclose(np.hypot(*point_dipole_field(x, y)) ** 2, 1 + 3 * math.cos(phi) ** 2)


def test_flow_lines_r_equals_R_sin2_phi_are_tangent_to_the_field():
    phi = np.linspace(0.05, math.pi - 0.05, 200)
    x, y = flow_line(2.0, phi)
    tx, ty = np.gradient(x, phi), np.gradient(y, phi)
    for i in range(5, 195, 10):
        fx, fy = point_dipole_field(x[i], y[i])
        cross = (tx[i] * fy - ty[i] * fx) / (math.hypot(tx[i], ty[i]) * math.hypot(fx, fy))
        assert abs(cross) < 1e-3
        assert math.isclose(flow_line_constant(x[i], y[i]), 2.0, rel_tol=1e-12)


def test_flow_line_reaches_origin_parallel_to_the_moment():
    x, y = flow_line(1.0, np.array([1e-3, math.pi - 1e-3]))
    assert np.all(np.abs(y) < 1e-8) and np.all(np.abs(x) < 1e-5)
    # arriving from x < 0 the field points along +x (heading 0)
    assert abs(point_dipole_heading(-1e-6, 1e-9)) < 2e-3


@pytest.mark.parametrize("n", [1, 2, 3, 5, 8])
def test_dipole_like_field_vanishes_at_origin_in_any_dimension(n):
    rng = np.random.default_rng(n)
    p = rng.normal(size=n)
    assert np.allclose(dipole_like_field(np.zeros(n), p, lam=2.0), 0.0)
    q = rng.normal(size=(4, n))
    batch = dipole_like_field(q, p, lam=2.0)
    assert np.allclose(batch, [dipole_like_field(qi, p, lam=2.0) for qi in q])


def test_dipole_like_field_matches_eq8_by_hand():
    q, p, lam = np.array([0.3, -0.2, 0.5]), np.array([1.0, 2.0, 0.0]), 1.5
    expected = lam * (p @ q) * q - p + p * math.exp(-(q @ q))
    assert np.allclose(dipole_like_field(q, p, lam), expected)


def test_brockett_components_and_output_of_section_IVB():
    rng = np.random.default_rng(0)
    for q in rng.normal(size=(20, 3)):
        f = brockett_field(*q)
        assert np.allclose(f, dipole_like_field(q, [1.0, 0.0, 0.0], lam=1.0))
        x1, x2, x3 = q
        h16 = f[0] * x2 - f[1] * x1 + f[2]  # constraint (16) as output
        assert math.isclose(h16, x1 * x3 - x2 * (1 - math.exp(-(q @ q))), abs_tol=1e-12)


def test_dipole_like_field_refuses_bad_arguments():
    with pytest.raises(ValueError, match="dimension"):
        dipole_like_field([1.0, 2.0], [1.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="lambda"):
        dipole_like_field([1.0, 2.0], [1.0, 0.0], lam=0.0)
