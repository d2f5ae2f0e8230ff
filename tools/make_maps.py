"""Generate the shipped maps (maps/NAME.yaml + NAME.pgm) from the readable descriptions below.

    .venv/bin/python tools/make_maps.py            # all maps into maps/
    .venv/bin/python tools/make_maps.py corridor --out /tmp/maps

A description lists rectangles in metres in the map frame:

- ``free``: walkable area (corridors, rooms, door openings, alcoves);
- ``solid``: obstacles placed inside free space (pillars, wall columns); ``circle``: round pillars.

The walls are every cell within ``wall_m`` of the free area that is not free (so two free
rectangles ``wall_m`` apart get a wall between them, and a ``free`` rectangle bridging the gap is a
door); everything further away is unknown (-1), as in a SLAM-built map. Solid cells are occupied.

A description with a ``slam`` entry is made to look like the output of a 2D LiDAR SLAM run
(slam_toolbox / gmapping saved by ``map_saver``), from a fixed seed:

- walls of varying thickness (``wall_cells``: a smooth random field between the two values) whose
  free-side edge is ragged: ``ragged`` is the share of free cells along a wall that turn occupied,
  in spatially correlated clumps of one to two cells;
- obstacles in free space are seen only from outside: their ``shell_cells`` thick outline is
  occupied, their inside unknown (a LiDAR never sees it);
- ``grey`` is the share of free cells along walls and obstacles that stay unknown (cells too few
  beams swept to decide);
- ``speckles`` isolated occupied cells (1–3 cells: a chair leg, a bag, a person who stood still)
  scattered over free space, none within ``keep_clear_m`` of the ``keep_clear`` points (the
  operator's start and goal);
- beyond the walls everything is unknown; the map's ``origin`` is an arbitrary SLAM frame.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from scipy import ndimage

from mesa_deploy.nav.map_file import FREE, OCCUPIED, UNKNOWN, OccupancyMap, save_map

# ------------------------------------------------------------------------------- descriptions
MAPS: dict[str, dict] = {
    # The paper's real experiment (§VI): a straight corridor with two-way human flow. 16 m x 3 m,
    # closed ends, two alcoves and a wall column on the corridor walls, three side rooms behind
    # doors, so the wall profile varies along x and a LiDAR can localise along the corridor.
    "corridor": {
        "size_m": (18.0, 10.0),
        "origin": (-1.0, -5.0),
        "resolution_m": 0.05,
        "wall_m": 0.15,
        "free": [
            (0.0, -1.5, 16.0, 1.5),  # the corridor
            (3.0, -2.1, 4.2, -1.5),  # south alcove 1 (0.6 m deep)
            (9.5, -2.1, 10.5, -1.5),  # south alcove 2
            (6.0, 1.5, 7.0, 2.0),  # north alcove
            (1.0, 1.65, 4.5, 4.5),  # north room A
            (2.0, 1.5, 3.0, 1.65),  # door of room A (1.0 m)
            (10.0, 1.65, 14.0, 4.5),  # north room B
            (12.0, 1.5, 13.0, 1.65),  # door of room B
            (5.5, -4.5, 8.5, -1.65),  # south room C
            (7.0, -1.65, 8.0, -1.5),  # door of room C
        ],
        "solid": [
            (8.7, 1.2, 9.0, 1.5),  # wall column sticking 0.3 m into the corridor
        ],
        "circle": [],
    },
    # Open hall with a grid of square pillars and two round ones.
    "hall": {
        "size_m": (15.0, 11.0),
        "origin": (-0.5, -0.5),
        "resolution_m": 0.05,
        "wall_m": 0.15,
        "free": [(0.0, 0.0, 14.0, 10.0)],
        "solid": [(x - 0.25, y - 0.25, x + 0.25, y + 0.25) for x in (3.5, 7.0, 10.5) for y in (3.3, 6.7)],
        "circle": [(5.25, 8.6, 0.3), (8.75, 1.4, 0.3)],
    },
    # Office: a 2 m corridor along x with four rooms on each side, each behind a 1 m door.
    "office": {
        "size_m": (17.0, 13.0),
        "origin": (-0.5, -0.5),
        "resolution_m": 0.05,
        "wall_m": 0.15,
        "free": [(0.0, 5.0, 16.0, 7.0)]
        + [(x0, 7.15, x1, 12.0) for x0, x1 in ((0.0, 3.9), (4.05, 7.9), (8.05, 11.9), (12.05, 16.0))]
        + [(x0, 0.0, x1, 4.85) for x0, x1 in ((0.0, 3.9), (4.05, 7.9), (8.05, 11.9), (12.05, 16.0))]
        + [(xc - 0.5, 7.0, xc + 0.5, 7.15) for xc in (2.0, 6.0, 10.0, 14.0)]
        + [(xc - 0.5, 4.85, xc + 0.5, 5.0) for xc in (2.0, 6.0, 10.0, 14.0)],
        "solid": [(6.6, 9.0, 7.4, 10.6), (10.2, 1.0, 11.4, 1.8)],  # a desk in two rooms
        "circle": [],
    },
    # SLAM-like: an open atrium (14 m x 10 m) with twelve round pillars of 0.2-0.35 m radius on a
    # jittered 2.8 m grid and two square wall columns; the robot crosses it diagonally.
    "pillars": {
        "size_m": (18.0, 14.0),
        "origin": (-2.35, -1.8),
        "resolution_m": 0.05,
        "wall_m": 0.15,
        "free": [(0.0, 0.0, 14.0, 10.0), (14.0, 3.9, 15.2, 5.6)],  # the atrium and an exit niche
        "solid": [(6.6, 9.6, 7.2, 10.0), (0.0, 4.7, 0.4, 5.3)],  # wall columns
        "circle": [
            (2.9, 2.1, 0.25),
            (5.5, 2.4, 0.3),
            (8.5, 2.0, 0.2),
            (11.1, 2.3, 0.35),
            (2.6, 5.1, 0.3),
            (5.8, 4.8, 0.2),
            (8.3, 5.2, 0.35),
            (11.4, 4.9, 0.25),
            (3.0, 7.9, 0.2),
            (5.6, 7.6, 0.35),
            (8.6, 7.9, 0.25),
            (11.2, 7.7, 0.3),
        ],
        "slam": {
            "seed": 7,
            "wall_cells": (1.5, 3.5),
            "shell_cells": 1.5,
            "ragged": 0.25,
            "grey": 0.04,
            "speckles": 8,
            "keep_clear": [(1.2, 1.2), (12.8, 8.6)],
            "keep_clear_m": 0.8,
        },
    },
    # SLAM-like: a cluttered store room (12 m x 8 m) with shelves, tables, boxes and bins, doors to a
    # corridor on the west and on the east; passages between the furniture are 0.8-1.5 m wide.
    "clutter": {
        "size_m": (17.0, 11.0),
        "origin": (-2.15, -1.45),
        "resolution_m": 0.05,
        "wall_m": 0.15,
        "free": [
            (0.0, 0.0, 12.0, 8.0),  # the room
            (-1.7, 2.2, -0.3, 6.6),  # west corridor
            (-0.35, 3.5, 0.05, 4.5),  # west door (1.0 m)
            (12.3, 0.6, 13.7, 7.2),  # east corridor
            (11.95, 1.1, 12.35, 2.0),  # east door (0.9 m)
        ],
        "solid": [
            (1.0, 7.55, 3.6, 8.0),
            (4.4, 7.55, 7.0, 8.0),  # shelves on the north wall (0.45 m deep)
            (6.0, 0.0, 9.0, 0.45),  # shelf on the south wall
            (3.0, 3.0, 3.45, 6.2),  # free-standing shelf
            (4.6, 3.1, 6.2, 3.9),  # table
            (8.0, 5.0, 9.6, 5.8),  # table
            (1.7, 1.6, 2.2, 2.1),
            (7.1, 1.5, 7.7, 2.1),  # boxes
            (9.9, 2.7, 10.4, 3.2),
            (9.0, 3.4, 9.4, 3.8),
            (5.2, 5.6, 5.8, 6.2),
            (11.2, 3.8, 12.0, 6.0),  # desk at the east wall
        ],
        "circle": [(4.2, 1.2, 0.2), (10.8, 7.2, 0.25), (6.9, 4.8, 0.18)],  # bins, a plant
        "slam": {
            "seed": 11,
            "wall_cells": (1.5, 3.5),
            "shell_cells": 1.5,
            "ragged": 0.25,
            "grey": 0.04,
            "speckles": 6,
            "keep_clear": [(0.8, 4.0), (10.6, 6.5)],
            "keep_clear_m": 0.8,
        },
    },
}


def _centres(desc: dict) -> tuple[np.ndarray, np.ndarray, int, int]:
    w_m, h_m = desc["size_m"]
    res = desc["resolution_m"]
    ox, oy = desc["origin"]
    w, h = round(w_m / res), round(h_m / res)
    xs = ox + (np.arange(w) + 0.5) * res
    ys = oy + (np.arange(h) + 0.5) * res
    X, Y = np.meshgrid(xs, ys)  # (H, W): row = y
    return X, Y, h, w


def rasterize(desc: dict) -> OccupancyMap:
    """Description → occupancy grid (row 0 = bottom, ROS convention)."""
    X, Y, h, w = _centres(desc)
    res = desc["resolution_m"]
    free = np.zeros((h, w), dtype=bool)
    for x0, y0, x1, y1 in desc["free"]:
        free |= (X > x0) & (X < x1) & (Y > y0) & (Y < y1)
    solid = np.zeros((h, w), dtype=bool)
    for x0, y0, x1, y1 in desc["solid"]:
        solid |= (X > x0) & (X < x1) & (Y > y0) & (Y < y1)
    for cx, cy, r in desc["circle"]:
        solid |= (X - cx) ** 2 + (Y - cy) ** 2 < r * r
    k = round(desc["wall_m"] / res)
    near = np.zeros_like(free)
    padded = np.pad(free, k)
    for dr in range(-k, k + 1):
        for dc in range(-k, k + 1):
            near |= padded[k + dr : k + dr + h, k + dc : k + dc + w]
    data = np.full((h, w), UNKNOWN, dtype=np.int8)
    data[free] = 0
    data[near & ~free] = OCCUPIED
    data[solid] = OCCUPIED
    if "slam" in desc:
        data = _slam_like(desc, free, solid, X, Y)
    return OccupancyMap(data, res, (desc["origin"][0], desc["origin"][1], 0.0), "<make_maps>")


def _smooth_noise(rng: np.random.Generator, shape: tuple[int, int], sigma_cells: float) -> np.ndarray:
    """Spatially correlated noise in [0, 1] (Gaussian-filtered white noise, rank-normalised)."""
    field = ndimage.gaussian_filter(rng.standard_normal(shape), sigma_cells, mode="wrap")
    ranks = np.argsort(np.argsort(field.ravel())).reshape(shape)
    return ranks / max(field.size - 1, 1)


def _slam_like(desc: dict, free: np.ndarray, solid: np.ndarray, X: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """The SLAM look of the module doc, from ``desc["slam"]``'s seed and parameters."""
    cfg = desc["slam"]
    rng = np.random.default_rng(cfg["seed"])
    h, w = free.shape
    room = free & ~solid  # where the robot and people walk
    # walls: every non-room cell within a locally varying thickness of the room's outer free area
    lo, hi = cfg["wall_cells"]
    thick = lo + (hi - lo) * _smooth_noise(rng, (h, w), 6.0)
    dist_out = ndimage.distance_transform_edt(~free)
    data = np.full((h, w), UNKNOWN, dtype=np.int8)
    data[room] = FREE
    data[(dist_out > 0) & (dist_out <= thick)] = OCCUPIED
    # obstacles seen from outside: a shell of occupied cells, unknown inside
    inside = ndimage.distance_transform_edt(solid)
    data[solid & (inside <= cfg["shell_cells"])] = OCCUPIED
    data[solid & (inside > cfg["shell_cells"])] = UNKNOWN
    # ragged free-side edges: clumps of occupied cells growing out of walls and obstacle shells
    blocked = data != FREE
    edge = room & ndimage.binary_dilation(blocked, structure=np.ones((3, 3), bool))
    clumps = _smooth_noise(rng, (h, w), 1.2) < cfg["ragged"]
    grow = edge & clumps
    data[grow] = OCCUPIED
    second = room & ~grow & ndimage.binary_dilation(grow) & (rng.random((h, w)) < 0.3)
    data[second] = OCCUPIED
    # grey cells left unknown along the boundaries
    edge = (data == FREE) & ndimage.binary_dilation(data != FREE, structure=np.ones((3, 3), bool))
    data[edge & (rng.random((h, w)) < cfg["grey"])] = UNKNOWN
    # speckles in open free space, away from the operator's start and goal
    res = desc["resolution_m"]
    open_free = (data == FREE) & (ndimage.distance_transform_edt(data == FREE) * res > 0.4)
    for px, py in cfg.get("keep_clear", ()):
        open_free &= np.hypot(X - px, Y - py) > cfg["keep_clear_m"]
    cand = np.argwhere(open_free)
    for r, c in cand[rng.choice(len(cand), size=min(cfg["speckles"], len(cand)), replace=False)]:
        n = int(rng.integers(1, 4))
        data[r, c] = OCCUPIED
        for _ in range(n - 1):
            dr, dc = rng.integers(-1, 2, size=2)
            data[np.clip(r + dr, 0, h - 1), np.clip(c + dc, 0, w - 1)] = OCCUPIED
    return data


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "names", nargs="*", default=sorted(MAPS), help=f"maps to build (default all: {sorted(MAPS)})"
    )
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parents[1] / "maps")
    args = parser.parse_args(argv)
    for name in args.names:
        if name not in MAPS:
            parser.error(f"unknown map {name!r}; known: {sorted(MAPS)}")
        m = rasterize(MAPS[name])
        pgm = save_map(m, args.out / f"{name}.yaml")
        print(f"{name}: {m.shape[1]}x{m.shape[0]} cells, {m.width_m:.1f}x{m.height_m:.1f} m -> {pgm}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
