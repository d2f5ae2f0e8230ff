"""PhysicsWorld end to end: diff drive, odometry vs ground truth, determinism, humans, contacts."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from physics_helpers import room_sim, with_flow

from mesa_deploy.physics.robot import BURGER, clamp_cmd, wheel_rates
from mesa_deploy.physics.scenario import HumansConfig
from mesa_deploy.physics.world import PhysicsWorld


def _odom_in_map(start, odom) -> tuple[float, float, float]:
    x0, y0, th0 = start
    c, s = math.cos(th0), math.sin(th0)
    return x0 + c * odom.x_m - s * odom.y_m, y0 + s * odom.x_m + c * odom.y_m, th0 + odom.yaw_rad


def _wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


@pytest.mark.parametrize(
    ("model", "v", "w"), [("burger", 0.15, 0.6), ("burger", 0.22, 0.0), ("waffle_pi", 0.2, -0.8)]
)
def test_commanded_twist_reached_in_steady_state(room, model: str, v: float, w: float) -> None:
    with PhysicsWorld(room_sim(model=model, start=(3.0, 2.0, 0.0)), room) as world:
        world.reset(0)
        for _ in range(15):
            world.step((v, w))
        vs, ws = [], []
        for _ in range(10):
            res = world.step((v, w))
            vs.append(res.robot.v_mps)
            ws.append(res.robot.omega_radps)
        assert np.mean(vs) == pytest.approx(v, rel=0.05)
        assert np.mean(ws) == pytest.approx(w, rel=0.05, abs=0.01)
        assert res.robot.cmd_v_mps == v and res.odom.v_mps == pytest.approx(v, rel=0.05)


def test_cmd_is_clamped_to_model_limits(room) -> None:
    assert clamp_cmd(BURGER, 1.0, -10.0) == (0.22, -2.84)
    assert clamp_cmd(BURGER, float("nan"), float("inf")) == (0.0, 0.0)
    wl, wr = wheel_rates(BURGER, 0.1, 1.0)
    assert (wl, wr) == pytest.approx(((0.1 - 0.08) / 0.033, (0.1 + 0.08) / 0.033))
    with PhysicsWorld(room_sim(start=(1.0, 2.0, 0.0)), room) as world:
        world.reset(0)
        for _ in range(20):
            res = world.step((5.0, 0.0))
        assert res.robot.cmd_v_mps == 0.22
        assert res.robot.v_mps == pytest.approx(0.22, rel=0.05)


def test_zero_noise_odometry_equals_ground_truth(room) -> None:
    with PhysicsWorld(room_sim(start=(1.5, 1.0, 0.3)), room) as world:
        res0 = world.reset(0)
        start = (res0.robot.x_m, res0.robot.y_m, res0.robot.yaw_rad)
        assert (res0.odom.x_m, res0.odom.y_m, res0.odom.yaw_rad) == (0.0, 0.0, 0.0)
        worst_xy, worst_yaw = 0.0, 0.0
        for k in range(120):  # 12 s: curve left, straight, curve right, turn in place
            cmd = (0.15, 0.4) if k < 40 else (0.2, 0.0) if k < 70 else (0.12, -0.6) if k < 100 else (0.0, 1.5)
            res = world.step(cmd)
            x, y, th = _odom_in_map(start, res.odom)
            worst_xy = max(worst_xy, math.hypot(x - res.robot.x_m, y - res.robot.y_m))
            worst_yaw = max(worst_yaw, abs(_wrap(th - res.robot.yaw_rad)))
        assert worst_xy < 0.01 and worst_yaw < 0.01, (worst_xy, worst_yaw)
        assert res.odom.stamp_ns == res.robot.stamp_ns == 12 * 10**9


def test_odometry_error_drifts_from_ground_truth(room) -> None:
    sim = room_sim(start=(1.0, 2.0, 0.0))
    sim = dataclasses.replace(
        sim,
        robot=dataclasses.replace(
            sim.robot,
            odometry=dataclasses.replace(sim.robot.odometry, radius_error_left=0.03, radius_error_right=0.03),
        ),
    )
    with PhysicsWorld(sim, room) as world:
        res0 = world.reset(0)
        for _ in range(50):
            res = world.step((0.2, 0.0))
        moved = res.robot.x_m - res0.robot.x_m
        assert res.odom.x_m == pytest.approx(1.03 * moved, rel=0.01)


def _run(world: PhysicsWorld, seed: int, steps: int, prepare: bool = False) -> list:
    out = [world.reset(seed)]
    for k in range(steps):
        if prepare:
            world.prepare_step()
        out.append(world.step((0.2, 0.3 * math.sin(0.1 * k))))
    return out


def _crowded(room):
    sim = dataclasses.replace(
        with_flow(room_sim(start=(2.5, 2.0, 0.0)), initial_groups=2, groups_per_min=20.0),
        robot=dataclasses.replace(room_sim().robot, start=(2.5, 2.0, 0.0)),
    )
    return sim


def test_prepare_step_changes_nothing(room) -> None:
    """The sim node runs the crowd update ahead of the command (prepare_step): same run, bit for bit,
    with humans spawning and walking around a robot they see."""
    sim = _crowded(room)
    with PhysicsWorld(sim, room) as a, PhysicsWorld(sim, room) as b:
        ra, rb = _run(a, 3, 40), _run(b, 3, 40, prepare=True)
        b.prepare_step()
        b.prepare_step()  # repeated calls before one step run the due update once
        rb_extra = b.step((0.1, 0.0))
        ra_extra = a.step((0.1, 0.0))
    assert max(len(r.humans.ids) for r in ra) > 0
    for x, y in zip([*ra, ra_extra], [*rb, rb_extra]):
        np.testing.assert_array_equal(x.scan.ranges, y.scan.ranges)
        assert x.odom == y.odom and x.robot == y.robot and x.collisions == y.collisions
        np.testing.assert_array_equal(x.humans.positions, y.humans.positions)
        np.testing.assert_array_equal(x.humans.velocities, y.humans.velocities)
        np.testing.assert_array_equal(x.humans.ids, y.humans.ids)
    with pytest.raises(RuntimeError, match="before reset"):
        PhysicsWorld(sim, room).prepare_step()


def test_same_seed_same_run(room) -> None:
    sim = dataclasses.replace(
        with_flow(room_sim(start=(2.5, 2.0, 0.0)), initial_groups=2, groups_per_min=20.0),
        robot=dataclasses.replace(room_sim().robot, start=(2.5, 2.0, 0.0)),
    )
    sim = dataclasses.replace(
        sim,
        robot=dataclasses.replace(
            sim.robot, odometry=dataclasses.replace(sim.robot.odometry, noise_k_sqrt_m=0.01)
        ),
    )
    with PhysicsWorld(sim, room) as a, PhysicsWorld(sim, room) as b:  # two worlds in one process
        ra, rb = _run(a, 7, 30), _run(b, 7, 30)
        rc = _run(a, 8, 30)
    for x, y in zip(ra, rb):
        np.testing.assert_array_equal(x.scan.ranges, y.scan.ranges)
        assert x.odom == y.odom and x.robot == y.robot and x.collisions == y.collisions
        np.testing.assert_array_equal(x.humans.positions, y.humans.positions)
        np.testing.assert_array_equal(x.humans.ids, y.humans.ids)
    assert ra[-1].humans.ids.size > 0
    assert not np.array_equal(ra[-1].scan.ranges, rc[-1].scan.ranges)


def test_human_contact_is_recorded(room) -> None:
    # robot parked in the middle of a flow it cannot see; humans do not see the robot either
    sim = with_flow(
        room_sim(start=(3.0, 2.0, 0.0)),
        spawn=(0.3, 1.9, 0.6, 2.1),
        goal=(5.5, 1.9, 5.8, 2.1),
        group_size=(1, 1),
        groups_per_min=0.0,
        initial_groups=0,
    )
    sim = dataclasses.replace(sim, humans=dataclasses.replace(sim.humans, robot_visible=False))
    with PhysicsWorld(sim, room) as world:
        world.reset(0)
        assert world.crowd._try_spawn_group(sim.humans.flows[0], [], along=None)
        world._add_human(int(np.flatnonzero(world.crowd.active)[0]))
        hid = int(world.crowd.ids[world.crowd.active][0])
        hits = []
        for _ in range(100):
            res = world.step((0.0, 0.0))
            hits += res.collisions
        assert hid in hits
        assert res.robot.x_m > 3.05  # pushed along by the walking human: the contact is physical


@pytest.mark.slow
def test_humans_never_inside_walls_in_corridor() -> None:
    with PhysicsWorld.from_file("corridor") as world:
        res = world.reset(seed=0)
        occ = world.map
        seen = 0
        for _ in range(600):  # 60 s of two-way flow
            res = world.step((0.22, 0.0))
            seen = max(seen, len(res.humans.ids))
            for (x, y), r in zip(res.humans.positions, res.humans.radii):
                # every cell whose centre lies inside the disc (shrunk by half a cell) is free
                xs = np.arange(x - r, x + r + 1e-9, occ.resolution_m / 2)
                gx, gy = np.meshgrid(xs, np.arange(y - r, y + r + 1e-9, occ.resolution_m / 2))
                inside = np.hypot(gx - x, gy - y) < r - occ.resolution_m
                rc = occ.world_to_cell(np.stack([gx[inside], gy[inside]], axis=-1))
                assert (occ.data[rc[:, 0], rc[:, 1]] == 0).all(), (x, y, r)
        assert seen >= 8


def test_step_before_reset_and_bad_model(room) -> None:
    world = PhysicsWorld(room_sim(), room)
    with pytest.raises(RuntimeError, match="before reset"):
        world.step((0.0, 0.0))
    world.close()
    with pytest.raises(ValueError, match="'robot.model' = 'kobuki'"):
        dataclasses.replace(room_sim().robot, model="kobuki")
    assert HumansConfig().max_humans == 15


def test_bullet_computes_contacts_only_with_the_robot() -> None:
    """Ground, walls and humans never touch each other in Bullet (no contact manifolds to solve);
    the robot still stands on the ground and rays still see walls and humans (test_lidar.py)."""
    import pybullet as p

    with PhysicsWorld.from_file("corridor") as world:
        world.reset(seed=0)
        for _ in range(5):
            world.step((0.2, 0.0))
        contacts = p.getContactPoints(physicsClientId=world.client)
        assert contacts, "the robot's wheels touch the ground"
        assert all(world.robot.body in (cp[1], cp[2]) for cp in contacts)
        assert world.robot.links == {"base_footprint": -1, "wheel_left_link": 0, "wheel_right_link": 1}
        np.testing.assert_allclose(world.robot.scan_offset, [-0.032, 0.0, 0.182])  # base_link 0.010 + 0.172
