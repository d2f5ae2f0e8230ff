"""The one-pass observation kernel against the numpy joint state it replaces, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from mesa_deploy.policy.joint_state import HUMAN_DIM, joint_state, observation

BOUND = 1.0e3


def _reference(args, kinematics, n_slots):
    """What the adapters built before: numpy joint state, padded, clipped, mask as int8."""
    with np.errstate(invalid="ignore"):  # inf features make NaN, as they do in the kernel
        js = joint_state(*args, kinematics)
    B, n = js.mask.shape
    humans = np.zeros((B, n_slots, HUMAN_DIM), np.float32)
    mask = np.zeros((B, n_slots), np.int8)
    humans[:, :n], mask[:, :n] = js.humans, js.mask
    return np.clip(js.robot, -BOUND, BOUND).astype(np.float32), np.clip(humans, -BOUND, BOUND), mask


def _bits(a: np.ndarray) -> np.ndarray:
    return a.view(np.uint32) if a.dtype == np.float32 else a


def _random_args(rng, B, N, scale):
    rp, rv = rng.normal(size=(B, 2)) * scale, rng.normal(size=(B, 2))
    th, goal = rng.normal(size=B) * 4, rng.normal(size=(B, 2)) * scale
    hp, hv = rng.normal(size=(B, N, 2)) * scale, rng.normal(size=(B, N, 2))
    hr, act = rng.uniform(0.2, 0.5, (B, N)), rng.random((B, N)) < 0.7
    if N > 2:  # equal distances: the stable order must keep the index order
        hp[:, 1] = hp[:, 0]
        hr[:, 1] = hr[:, 0] + 0.1
    return (rp, rv, th, goal, 0.3, 1.0, hp, hv, hr, act)


@pytest.mark.parametrize("kinematics", ["holonomic", "unicycle"])
@pytest.mark.parametrize("B", [1, 7])
def test_equals_the_numpy_joint_state_bit_for_bit(kinematics, B):
    rng = np.random.default_rng(3)
    for trial in range(300):
        N = int(rng.integers(0, 12))
        scale = [0.5, 5.0, 2000.0][trial % 3]  # 2000: features beyond the clip bound
        args = _random_args(rng, B, N, scale)
        n_slots = N + int(rng.integers(0, 3))
        robot, humans, mask, rot = observation(*args, kinematics, n_slots, BOUND)
        ref = _reference(args, kinematics, n_slots)
        for got, want in zip((robot, humans, mask), ref):
            assert got.dtype == want.dtype and got.shape == want.shape
            np.testing.assert_array_equal(_bits(got), _bits(want))
        d = args[3] - args[0]
        np.testing.assert_array_equal(rot, np.arctan2(d[:, 1], d[:, 0]))


def test_nan_features_sort_last_like_numpy():
    rng = np.random.default_rng(5)
    args = list(_random_args(rng, 2, 6, 3.0))
    args[6] = args[6].copy()
    args[6][0, 2] = np.nan  # a real human at a NaN position: numpy's argsort puts NaN after the padding
    args[6][1, 4] = np.inf
    got = observation(*args, "holonomic", 8, BOUND)
    ref = _reference(tuple(args), "holonomic", 8)
    for g, w in zip(got[:3], ref):
        np.testing.assert_array_equal(_bits(g), _bits(w))


def test_too_few_slots_is_an_error():
    args = _random_args(np.random.default_rng(0), 1, 4, 1.0)
    with pytest.raises(ValueError, match="n_slots"):
        observation(*args, "holonomic", 3, BOUND)
