"""SE(2) helpers: wrap is exact in range and agrees with the IEEE remainder; compose/inverse form a group."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from mesa_deploy.se2 import TWO_PI, between, compose, inverse, wrap

angles = st.floats(min_value=-50.0, max_value=50.0, allow_nan=False)
poses = st.tuples(st.floats(-20, 20), st.floats(-20, 20), st.floats(-10, 10)).map(np.array)


@settings(deadline=None, derandomize=True, max_examples=300)
@given(angles)
def test_wrap_is_the_ieee_remainder_and_in_range(a: float) -> None:
    w = wrap(a)
    assert -math.pi <= w <= math.pi
    assert w == math.remainder(a, TWO_PI)  # the scalar path
    assert float(wrap(np.array([a]))[0]) == math.remainder(a, TWO_PI)  # the array path agrees bit for bit
    k = (a - w) / TWO_PI
    assert abs(k - round(k)) < 1e-9  # differs by a whole number of turns


@settings(deadline=None, derandomize=True, max_examples=200)
@given(st.floats(min_value=-math.pi, max_value=math.pi))
def test_wrap_leaves_an_angle_in_range_unchanged(a: float) -> None:
    assert wrap(a) == a
    assert wrap(np.array(a)) == a


def test_wrap_closed_form_values() -> None:
    assert wrap(3 * math.pi / 2) == -math.pi / 2
    assert wrap(-3 * math.pi / 2) == math.pi / 2
    np.testing.assert_allclose(wrap(np.array([7.0, -7.0, 0.0])), [7.0 - TWO_PI, TWO_PI - 7.0, 0.0], atol=0)


def test_compose_closed_form() -> None:
    # a robot at (1, 2) facing +y; a point 1 m ahead and 0.5 m to its left is at (0.5, 3)
    p = compose(np.array([1.0, 2.0, math.pi / 2]), np.array([1.0, 0.5, math.pi]))
    np.testing.assert_allclose(p, [0.5, 3.0, -math.pi / 2], atol=1e-12)


@settings(deadline=None, derandomize=True, max_examples=200)
@given(poses, poses, poses)
def test_group_laws(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> None:
    zero = np.zeros(3)
    np.testing.assert_allclose(compose(a, inverse(a)), zero, atol=1e-9)
    np.testing.assert_allclose(compose(inverse(a), a), zero, atol=1e-9)
    lhs, rhs = compose(compose(a, b), c), compose(a, compose(b, c))
    np.testing.assert_allclose(lhs[:2], rhs[:2], atol=1e-9)
    assert abs(wrap(float(lhs[2] - rhs[2]))) < 1e-9
    np.testing.assert_allclose(compose(a, between(a, b))[:2], b[:2], atol=1e-9)


def test_broadcasts_over_leading_dimensions() -> None:
    rng = np.random.default_rng(0)
    a = rng.normal(size=(4, 5, 3))
    b = rng.normal(size=(3,))
    out = compose(a, b)
    assert out.shape == (4, 5, 3)
    np.testing.assert_allclose(out[2, 3], compose(a[2, 3], b))
    assert inverse(a).shape == (4, 5, 3)
