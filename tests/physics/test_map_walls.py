"""Walls of any map_server map: ragged SLAM walls and unknown cells are solid, few boxes, culled bodies."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from physics_helpers import RES, room_map, room_sim
from scipy import ndimage

from mesa_deploy.nav.map_file import OccupancyMap, load_map
from mesa_deploy.physics import world as world_mod
from mesa_deploy.physics.walls import blocked_cells, boundary_boxes, merge_cells, rasterize_boxes
from mesa_deploy.physics.world import PhysicsWorld, wall_boxes


def slam_like(seed: int = 0, n: int = 240) -> OccupancyMap:
    """A ragged room: noisy walls 1-4 cells thick, unknown outside and in patches, speckles."""
    rng = np.random.default_rng(seed)
    free = np.zeros((n, n), dtype=bool)
    free[20:-20, 20:-20] = True
    free[100:140, 60:180] = False  # a block in the middle
    jag = ndimage.binary_dilation(~free, iterations=2) & (rng.random((n, n)) < 0.35)
    free &= ~jag
    data = np.full((n, n), -1, dtype=np.int8)
    data[free] = 0
    wall = ndimage.binary_dilation(free, iterations=int(rng.integers(1, 4))) & ~free
    data[wall] = 100
    data[free & (rng.random((n, n)) < 0.002)] = 100  # speckles
    data[free & (rng.random((n, n)) < 0.002)] = -1  # grey cells
    return OccupancyMap(data, RES, (-3.7, 12.2, 0.0), "<slam-like>")


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_ragged_map_with_unknown_cells_is_covered_exactly_by_few_boxes(seed: int) -> None:
    m = slam_like(seed)
    blocked = blocked_cells(m)
    assert (m.data == -1).sum() > 1000 and (m.data == 100).sum() > 1000
    cover, built = wall_boxes(m)
    # every occupied and every unknown cell is in exactly one box, no free cell in any
    count = np.zeros(m.shape, dtype=np.int64)
    for r0, c0, r1, c1 in cover:
        count[r0:r1, c0:c1] += 1
    assert (count[blocked] == 1).all() and (count[~blocked] == 0).all()
    assert len(cover) < blocked.sum() / 10  # far fewer boxes than cells
    # the built boxes hold every blocked cell that touches a passable one (all a robot can meet)
    touching = blocked & ndimage.binary_dilation(~blocked, structure=np.ones((3, 3), bool))
    inner = built[
        (built[:, 0] >= 0) & (built[:, 1] >= 0) & (built[:, 2] <= m.shape[0]) & (built[:, 3] <= m.shape[1])
    ]
    assert rasterize_boxes(inner, m.shape)[touching].all()


def test_boundary_boxes_drop_only_enclosed_boxes() -> None:
    mask = np.ones((9, 9), dtype=bool)
    mask[0:3, 0:3] = False  # passable corner
    boxes = np.array([[0, 3, 9, 9], [3, 0, 9, 3]])  # both touch the corner
    assert boundary_boxes(boxes, mask).all()
    inner = np.array([[6, 6, 9, 9]])  # two cells away from the passable corner
    assert not boundary_boxes(inner, mask).any()


def test_merge_beats_one_box_per_row_run_on_a_ragged_wall() -> None:
    rng = np.random.default_rng(4)
    mask = np.zeros((60, 400), dtype=bool)
    top = 20 + rng.integers(-2, 3, size=400)  # a 400-cell wall with a ragged face
    for c, t in enumerate(top):
        mask[t:40, c] = True
    boxes = merge_cells(mask)
    np.testing.assert_array_equal(rasterize_boxes(boxes, mask.shape), mask)
    row_runs = sum(
        int(np.count_nonzero(np.diff(np.concatenate(([0], r, [0])))) // 2) for r in mask.astype(int)
    )
    assert len(boxes) < 0.7 * row_runs  # fewer than one box per row run (the stacking merge's floor)


def test_shipped_slam_maps_have_unknown_and_ragged_walls() -> None:
    for name in ("pillars", "clutter"):
        m = load_map(f"maps/{name}.yaml")
        free = m.data == 0
        assert (m.data == -1).sum() > free.sum() / 10  # unknown outside and inside obstacles
        # grey cells next to free space and a ragged face: the wall profile is not a few straight lines
        edge = ~free & ndimage.binary_dilation(free)
        assert (m.data[edge] == -1).sum() > 50
        assert len(wall_boxes(m)[0]) > 200


def _drive(world: PhysicsWorld, cmd: tuple[float, float], steps: int) -> tuple[list[float], bool]:
    xs, contact = [], False
    world.reset(0)
    for _ in range(steps):
        res = world.step(cmd)
        xs.append(res.robot.x_m)
        contact |= res.wall_contact
    return xs, contact


@pytest.mark.parametrize("culled", [False, True])
def test_robot_stops_at_unknown_cells_as_at_a_wall(monkeypatch: pytest.MonkeyPatch, culled: bool) -> None:
    """The east wall of a room replaced by unknown cells: the robot still cannot drive through it,
    with every box built and with only the boxes near the robot built."""
    m = room_map(width_m=4.0, height_m=3.0)
    data = m.data.copy()
    data[:, -4:] = -1  # the east wall is unknown space
    m = dataclasses.replace(m, data=data)
    if culled:
        monkeypatch.setattr(world_mod, "ALL_BOXES_UP_TO", 0)
    with PhysicsWorld(room_sim(start=(2.5, 1.5, 0.0), goal=(1.0, 1.5)), m) as world:
        xs, contact = _drive(world, (0.22, 0.0), 120)
        assert contact
        assert max(xs) < 4.0 - 0.03  # the room ends at x = 4.0; base_footprint stays behind the bumper
        assert max(xs[-20:]) - min(xs[-20:]) < 0.01  # held there, not creeping through
        if culled:
            assert len(world.wall_bodies) < len(world.solid_boxes)


def test_free_cells_on_the_grid_edge_get_a_frame() -> None:
    data = np.zeros((60, 80), dtype=np.int8)  # all free: nothing but the frame stops the robot
    m = OccupancyMap(data, RES, (0.0, 0.0, 0.0), "<open>")
    cover, built = wall_boxes(m)
    assert len(cover) == 0 and len(built) == 4
    with PhysicsWorld(room_sim(start=(3.0, 1.5, 0.0), goal=(1.0, 1.5)), m) as world:
        xs, contact = _drive(world, (0.22, 0.0), 120)
        assert contact and max(xs) < 4.0 - 0.03 and max(xs[-20:]) - min(xs[-20:]) < 0.01


def test_map_server_files_of_every_mode_give_their_solid_cells(tmp_path) -> None:
    """trinary with 205 unknown, scale with grey levels, negate: blocked = occupied (>= 50) or unknown."""
    grey = np.array([[0, 205, 254, 128], [100, 230, 255, 20]], dtype=np.uint8)  # top row first
    pgm = tmp_path / "m.pgm"
    pgm.write_bytes(b"P5\n4 2\n255\n" + grey.tobytes())
    cases = {
        # 205 (p = 0.196, not below free_thresh) and 128 are unknown, 100 (p = 0.61) too: solid
        "mode: trinary\nnegate: 0": [[True, True, False, True], [True, False, False, True]],
        # scale: 205 -> 1, 128 -> 67, 100 -> 91: the cells >= 50 are solid
        "mode: scale\nnegate: 0": [[True, False, False, True], [True, False, False, True]],
        "mode: trinary\nnegate: 1": [[False, True, True, True], [True, True, True, False]],
    }
    for head, rows_top_first in cases.items():
        (tmp_path / "m.yaml").write_text(f"image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n{head}\n")
        m = load_map(tmp_path / "m.yaml")
        np.testing.assert_array_equal(blocked_cells(m), np.array(rows_top_first)[::-1], err_msg=head)
        cover, _ = wall_boxes(m)
        np.testing.assert_array_equal(rasterize_boxes(cover, m.shape), blocked_cells(m), err_msg=head)
