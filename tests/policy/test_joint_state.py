"""Joint state (paper eq. 1-2): closed-form values, ordering and padding, vectorised vs a per-element loop."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mesa_deploy.policy.joint_state import joint_state


def test_closed_form_in_the_goal_frame() -> None:
    # robot at the origin, goal straight "up" (+y): the frame's x axis is +y, its y axis is -x
    js = joint_state(
        robot_pos=np.array([[0.0, 0.0]]), robot_vel=np.array([[0.0, 0.5]]), robot_theta=np.array([math.pi]),
        robot_goal=np.array([[0.0, 5.0]]), robot_radius=0.3, v_pref=1.0,
        human_pos=np.array([[[1.0, 0.0], [0.0, 3.0]]]), human_vel=np.array([[[0.0, -1.0], [1.0, 0.0]]]),
        human_radius=np.array([[0.2, 0.4]]), human_active=np.array([[True, True]]), kinematics="unicycle",
    )  # fmt: skip
    np.testing.assert_allclose(js.robot[0], [5.0, 0.5, 0.0, 0.3, 1.0, math.pi / 2], atol=1e-6)
    # farthest first: the human 3 m ahead, then the one 1 m to the right
    np.testing.assert_allclose(js.humans[0, 0], [3.0, 0.0, 0.0, -1.0, 0.4, 3.0, 0.7], atol=1e-6)
    np.testing.assert_allclose(js.humans[0, 1], [0.0, -1.0, -1.0, 0.0, 0.2, 1.0, 0.5], atol=1e-6)
    assert js.mask.tolist() == [[True, True]]


def _reference(rp, rv, th, goal, rr, vp, hp, hv, hrad, act, kin):
    """One joint state at a time, straight from the equations."""
    d = goal - rp
    rot = math.atan2(d[1], d[0])
    c, s = math.cos(rot), math.sin(rot)
    robot = [math.hypot(d[0], d[1]), rv[0] * c + rv[1] * s, -rv[0] * s + rv[1] * c, rr, vp]
    if kin == "unicycle":
        robot.append((th - rot + math.pi) % (2 * math.pi) - math.pi)
    rows = []
    for (x, y), (vx, vy), r, a in zip(hp, hv, hrad, act):
        ex, ey = x - rp[0], y - rp[1]
        px, py = ex * c + ey * s, -ex * s + ey * c
        dist = math.hypot(px, py)
        rows.append((a, -dist, [px, py, vx * c + vy * s, -vx * s + vy * c, r, dist, r + rr]))
    real = sorted([r for r in rows if r[0]], key=lambda r: r[1])  # stable: farthest first
    humans = [r[2] for r in real] + [[0.0] * 7] * (len(rows) - len(real))
    mask = [True] * len(real) + [False] * (len(rows) - len(real))
    return np.array(robot), np.array(humans).reshape(len(rows), 7), np.array(mask, bool)


@pytest.mark.parametrize("kinematics", ["holonomic", "unicycle"])
def test_vectorised_equals_the_loop_over_broadcast_candidates(kinematics: str) -> None:
    """The lookahead's shapes: (B, A) candidate robot states against (B, 1) crowds with padding."""
    rng = np.random.default_rng(7)
    B, A, N = 3, 5, 6
    rp, rv, th = rng.normal(size=(B, A, 2)) * 3, rng.normal(size=(B, A, 2)), rng.normal(size=(B, A)) * 3
    goal = rng.normal(size=(B, 1, 2)) * 3
    hp, hv = rng.normal(size=(B, 1, N, 2)) * 3, rng.normal(size=(B, 1, N, 2))
    hr, act = rng.uniform(0.2, 0.5, (B, 1, N)), rng.random((B, 1, N)) < 0.6
    js = joint_state(rp, rv, th, goal, 0.3, 1.0, hp, hv, hr, act, kinematics)
    assert js.robot.dtype == js.humans.dtype == np.float32 and js.mask.dtype == bool
    assert js.robot.shape == (B, A, 6 if kinematics == "unicycle" else 5) and js.humans.shape == (B, A, N, 7)
    for b in range(B):
        for a in range(A):
            robot, humans, mask = _reference(rp[b, a], rv[b, a], th[b, a], goal[b, 0], 0.3, 1.0, hp[b, 0], hv[b, 0],
                                             hr[b, 0], act[b, 0], kinematics)  # fmt: skip
            np.testing.assert_allclose(js.robot[b, a], robot, rtol=1e-6, atol=1e-6)
            np.testing.assert_allclose(js.humans[b, a], humans, rtol=1e-6, atol=1e-6)
            assert js.mask[b, a].tolist() == mask.tolist()


def test_no_humans_and_no_rows() -> None:
    z = np.zeros
    js = joint_state(z((2, 2)), z((2, 2)), z(2), np.ones((2, 2)), 0.3, 1.0, z((2, 0, 2)), z((2, 0, 2)), z((2, 0)),
                     z((2, 0), bool))  # fmt: skip
    assert js.robot.shape == (2, 5) and js.humans.shape == (2, 0, 7) and js.mask.shape == (2, 0)
