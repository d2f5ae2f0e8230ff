"""Map → walls: exact box cover (round trip), outline segments, push-out guard."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from physics_helpers import room_map

from mesa_deploy.nav.map_file import OccupancyMap, load_map
from mesa_deploy.physics.walls import (
    boxes_to_world,
    merge_cells,
    outline_segments,
    point_segment_distance,
    push_out_of_walls,
    rasterize_boxes,
)


@settings(max_examples=60, deadline=None)
@given(arrays(bool, st.tuples(st.integers(1, 12), st.integers(1, 12))))
def test_merge_round_trip_random(mask: np.ndarray) -> None:
    boxes = merge_cells(mask)
    np.testing.assert_array_equal(rasterize_boxes(boxes, mask.shape), mask)
    # disjoint: total box area equals the occupied count
    area = np.sum((boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1]))
    assert area == mask.sum()


def test_room_merges_into_few_boxes() -> None:
    m = room_map()
    boxes = merge_cells(m.occupied())
    assert len(boxes) == 4  # bottom band, top band, left and right columns
    np.testing.assert_array_equal(rasterize_boxes(boxes, m.shape), m.occupied())


@pytest.mark.parametrize("name", ["corridor", "hall", "office"])
def test_shipped_maps_round_trip(name: str) -> None:
    m = load_map(f"maps/{name}.yaml")
    boxes = merge_cells(m.occupied())
    np.testing.assert_array_equal(rasterize_boxes(boxes, m.shape), m.occupied())
    assert len(boxes) < 60


def test_boxes_to_world_closed_form() -> None:
    m = OccupancyMap(np.zeros((10, 10), dtype=np.int8), 0.5, (1.0, -2.0, 0.0))
    centres, half, yaw = boxes_to_world(m, np.array([[0, 0, 2, 4]]))
    np.testing.assert_allclose(centres, [[1.0 + 1.0, -2.0 + 0.5]])
    np.testing.assert_allclose(half, [[1.0, 0.5]])
    assert yaw == 0.0


def test_outline_of_a_pillar() -> None:
    data = np.zeros((6, 6), dtype=np.int8)
    data[2:4, 1:4] = 100  # 2 rows x 3 cols pillar
    m = OccupancyMap(data, 1.0, (0.0, 0.0, 0.0))
    segs = outline_segments(m)
    on_edge = (
        np.all((segs == 0.0) | (segs == 6.0), axis=1)
        | (segs[:, 0] == segs[:, 2]) & np.isin(segs[:, 0], [0.0, 6.0])
        | (segs[:, 1] == segs[:, 3]) & np.isin(segs[:, 1], [0.0, 6.0])
    )
    assert on_edge.sum() == 4  # the grid's edge next to free cells: outside the map is blocked
    segs = segs[~on_edge]
    assert segs.shape == (4, 4)
    lengths = sorted(np.hypot(segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1]))
    assert lengths == [2.0, 2.0, 3.0, 3.0]
    xs, ys = segs[:, [0, 2]], segs[:, [1, 3]]
    assert xs.min() == 1.0 and xs.max() == 4.0 and ys.min() == 2.0 and ys.max() == 4.0
    # counter-clockwise around the obstacle: signed area of the loop is positive
    area = 0.5 * np.sum(segs[:, 0] * segs[:, 3] - segs[:, 2] * segs[:, 1])
    assert area == pytest.approx(6.0)


def test_outline_faces_unknown_and_border_but_not_wall_backs() -> None:
    data = np.full((5, 5), -1, dtype=np.int8)
    data[:, 0] = 100
    data[:, 1:3] = 0
    m = OccupancyMap(data, 1.0, (0.0, 0.0, 0.0))
    segs = outline_segments(m)
    # occupied|free face at x = 1, free|unknown face at x = 3, the grid's bottom and top edge under
    # the free columns; nothing between the wall and the unknown cells or along the wall's back
    key = sorted((round(min(a, c), 6), round(min(b, d), 6), round(max(a, c), 6), round(max(b, d), 6))
                 for a, b, c, d in segs)  # fmt: skip
    assert key == [(1.0, 0.0, 1.0, 5.0), (1.0, 0.0, 3.0, 0.0), (1.0, 5.0, 3.0, 5.0), (3.0, 0.0, 3.0, 5.0)]


def test_point_segment_distance() -> None:
    d, cp = point_segment_distance(np.array([[0.0, 1.0], [3.0, 0.0]]), np.array([[-1.0, 0.0, 1.0, 0.0]]))
    np.testing.assert_allclose(d[:, 0], [1.0, 2.0])
    np.testing.assert_allclose(cp[:, 0], [[0.0, 0.0], [1.0, 0.0]])


@settings(max_examples=50, deadline=None)
@given(st.floats(-0.29, 0.29), st.floats(-2, 2), st.floats(0.1, 0.5))
def test_push_out_leaves_no_overlap(y: float, x: float, r: float) -> None:
    segs = np.array([[-1.0, 0.0, 1.0, 0.0], [1.0, 0.0, 1.0, 2.0]])
    pos, moved = push_out_of_walls(np.array([[x, y]]), np.array([r]), segs, iterations=5)
    d, _ = point_segment_distance(pos, segs)
    assert d.min() >= r - 1e-6
    before, _ = point_segment_distance(np.array([[x, y]]), segs)
    assert moved[0] == (before.min() < r - 1e-9)
