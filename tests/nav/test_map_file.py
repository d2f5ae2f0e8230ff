"""map_server map files: semantics, round trips and every validation error."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from mesa_deploy.errors import MapError
from mesa_deploy.nav.map_file import OccupancyMap, grey_to_occupancy, load_map, save_map


def _write(tmp: Path, doc: dict, img: np.ndarray | None = None, name: str = "m") -> Path:
    if img is not None:
        h, w = img.shape
        (tmp / f"{name}.pgm").write_bytes(f"P5\n{w} {h}\n255\n".encode() + img.astype(np.uint8).tobytes())
    p = tmp / f"{name}.yaml"
    p.write_text(yaml.safe_dump(doc))
    return p


BASE = {
    "image": "m.pgm",
    "resolution": 0.05,
    "origin": [-1.0, 2.0, 0.0],
    "negate": 0,
    "occupied_thresh": 0.65,
    "free_thresh": 0.196,
}


def test_trinary_semantics_and_row_flip(tmp_path: Path) -> None:
    # image top row: black (occupied), middle: 205 (unknown), bottom row: white (free)
    img = np.array([[0, 0, 0], [205, 205, 205], [254, 255, 254]], dtype=np.uint8)
    m = load_map(_write(tmp_path, BASE, img))
    assert m.data.dtype == np.int8
    np.testing.assert_array_equal(m.data[0], [0, 0, 0])  # bottom image row = row 0
    np.testing.assert_array_equal(m.data[1], [-1, -1, -1])
    np.testing.assert_array_equal(m.data[2], [100, 100, 100])
    assert m.resolution_m == 0.05 and m.origin_xy_yaw == (-1.0, 2.0, 0.0)
    assert m.width_m == pytest.approx(0.15) and m.height_m == pytest.approx(0.15)
    np.testing.assert_array_equal(m.occupied()[2], [True, True, True])
    assert not m.occupied()[:2].any()
    assert m.source == str(tmp_path / "m.yaml")


def test_negate_inverts(tmp_path: Path) -> None:
    img = np.array([[0, 255]], dtype=np.uint8)
    m = load_map(_write(tmp_path, {**BASE, "negate": 1}, img))
    np.testing.assert_array_equal(m.data, [[0, 100]])


def test_scale_and_raw_modes(tmp_path: Path) -> None:
    # p = (255 - x)/255; with free 0.2, occ 0.8: x=127.5 → p=0.5 → 50
    grey = np.array([255.0, 255 * 0.5, 0.0, 255 * (1 - 0.35)])
    vals = grey_to_occupancy(grey, occupied_thresh=0.8, free_thresh=0.2, mode="scale")
    np.testing.assert_array_equal(vals, [0, 50, 100, 25])
    img = np.array([[0, 37, 100, 101, 255]], dtype=np.uint8)
    m = load_map(_write(tmp_path, {**BASE, "mode": "raw"}, img))
    np.testing.assert_array_equal(m.data, [[0, 37, 100, -1, -1]])


def test_ascii_pgm_with_comments_and_16bit(tmp_path: Path) -> None:
    (tmp_path / "a.pgm").write_text("P2\n# a comment\n2 1\n# another\n255\n0 254\n")
    m = load_map(_write(tmp_path, {**BASE, "image": "a.pgm"}, name="a"))
    np.testing.assert_array_equal(m.data, [[100, 0]])
    body = np.array([0, 65535], dtype=">u2").tobytes()
    (tmp_path / "b.pgm").write_bytes(b"P5\n2 1\n65535\n" + body)
    m = load_map(_write(tmp_path, {**BASE, "image": "b.pgm"}, name="b"))
    np.testing.assert_array_equal(m.data, [[100, 0]])


def test_round_trip_trinary_and_raw(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    data = rng.choice(np.array([-1, 0, 100], dtype=np.int8), size=(7, 11))
    m = OccupancyMap(data, 0.1, (1.5, -2.0, 0.3), "x")
    pgm = save_map(m, tmp_path / "t.yaml")
    assert pgm.read_bytes().startswith(b"P5")
    back = load_map(tmp_path / "t.yaml")
    np.testing.assert_array_equal(back.data, m.data)
    assert back.resolution_m == m.resolution_m and back.origin_xy_yaw == pytest.approx(m.origin_xy_yaw)
    data2 = rng.integers(-1, 101, size=(5, 4)).astype(np.int8)
    save_map(OccupancyMap(data2, 0.2), tmp_path / "r.yaml")
    back2 = load_map(tmp_path / "r.yaml")
    assert yaml.safe_load((tmp_path / "r.yaml").read_text())["mode"] == "raw"
    np.testing.assert_array_equal(back2.data, data2)


def test_data_is_read_only() -> None:
    m = OccupancyMap(np.zeros((2, 2), dtype=np.int8), 1.0)
    with pytest.raises(ValueError):
        m.data[0, 0] = 100


@settings(max_examples=50, deadline=None)
@given(
    ox=st.floats(-10, 10),
    oy=st.floats(-10, 10),
    yaw=st.floats(-math.pi, math.pi),
    res=st.floats(0.01, 1.0),
    r=st.integers(-5, 30),
    c=st.integers(-5, 30),
)
def test_cell_world_round_trip(ox: float, oy: float, yaw: float, res: float, r: int, c: int) -> None:
    m = OccupancyMap(np.zeros((20, 25), dtype=np.int8), res, (ox, oy, yaw))
    xy = m.cell_to_world(np.array([r, c]))
    np.testing.assert_array_equal(m.world_to_cell(xy), [r, c])
    assert bool(m.in_bounds(np.array([r, c]))) == (0 <= r < 20 and 0 <= c < 25)


def test_world_to_cell_closed_form() -> None:
    m = OccupancyMap(np.zeros((4, 4), dtype=np.int8), 0.5, (1.0, 2.0, math.pi / 2))
    # yaw 90°: columns run along +y, rows along -x
    np.testing.assert_array_equal(m.world_to_cell(np.array([0.9, 2.6])), [0, 1])
    np.testing.assert_allclose(m.cell_to_world(np.array([0, 0])), [0.75, 2.25])
    pts = np.zeros((3, 2, 2))
    assert m.world_to_cell(pts).shape == (3, 2, 2)


# ----------------------------------------------------------------------------- validation errors
IMG = np.zeros((2, 2), dtype=np.uint8)


@pytest.mark.parametrize(
    ("change", "pattern"),
    [
        ({"colour": 1}, r"unknown field\(s\) \['colour'\]"),
        ({"resolution": 0.0}, r"'resolution' must be > 0, got 0.0"),
        ({"resolution": -0.1}, r"'resolution' must be > 0, got -0.1"),
        ({"resolution": "fine"}, r"'resolution' must be a finite number, got 'fine'"),
        ({"resolution": True}, r"'resolution' must be a finite number, got True"),
        ({"origin": [0, 0]}, r"'origin' must be 3 numbers \[x, y, yaw\], got \[0, 0\]"),
        ({"origin": "0 0 0"}, r"'origin' must be 3 numbers"),
        ({"origin": [0, "a", 0]}, r"'origin' must be a finite number, got 'a'"),
        ({"occupied_thresh": 1.5}, r"'occupied_thresh' must be in \[0, 1\], got 1.5"),
        ({"free_thresh": -0.1}, r"'free_thresh' must be in \[0, 1\], got -0.1"),
        ({"free_thresh": 0.7}, r"'free_thresh' = 0.7 must be < occupied_thresh = 0.65"),
        ({"free_thresh": 0.65}, r"'free_thresh' = 0.65 must be < occupied_thresh"),
        ({"occupied_thresh": "high"}, r"'occupied_thresh' must be a finite number, got 'high'"),
        ({"negate": 2}, r"'negate' must be 0 or 1, got 2"),
        ({"negate": "yes"}, r"'negate' must be 0 or 1, got 'yes'"),
        ({"mode": "fancy"}, r"'mode' = 'fancy' is not one of"),
        ({"image": 5}, r"'image' must be a file name, got 5"),
        ({"image": "nope.pgm"}, r"'image': file '.*nope.pgm' not found"),
    ],
)
def test_bad_yaml_fields(tmp_path: Path, change: dict, pattern: str) -> None:
    p = _write(tmp_path, {**BASE, **change}, IMG)
    with pytest.raises(MapError, match=pattern) as info:
        load_map(p)
    assert str(p) in str(info.value)


@pytest.mark.parametrize("key", ["image", "resolution", "origin"])
def test_missing_required(tmp_path: Path, key: str) -> None:
    doc = {k: v for k, v in BASE.items() if k != key}
    with pytest.raises(MapError, match=rf"missing required field '{key}'"):
        load_map(_write(tmp_path, doc, IMG))


def test_not_a_mapping_and_bad_yaml(tmp_path: Path) -> None:
    (tmp_path / "l.yaml").write_text("- 1\n- 2\n")
    with pytest.raises(MapError, match="must be a mapping"):
        load_map(tmp_path / "l.yaml")
    (tmp_path / "s.yaml").write_text("image: [unclosed\n")
    with pytest.raises(MapError, match="invalid YAML"):
        load_map(tmp_path / "s.yaml")
    with pytest.raises(MapError, match="cannot read map YAML"):
        load_map(tmp_path / "absent.yaml")


@pytest.mark.parametrize(
    ("content", "pattern"),
    [
        (b"", r"garbled PGM header \(truncated\)"),
        (b"PNG\x89 whatever 1 2 3", r"not a PGM/PPM file"),
        (b"P5\n2 x\n255\n\0\0\0\0", r"garbled PGM header"),
        (b"P5\n2 2\n255\n\0\0\0", r"garbled PGM: 3 data bytes for 2x2 \(need 4\)"),
        (b"P5\n0 2\n255\n", r"bad PGM size/maxval width=0"),
        (b"P5\n2 2\n70000\n\0\0\0\0", r"maxval=70000"),
        (b"P2\n2 1\n255\n0\n", r"garbled PGM: 1 values for 2x1"),
        (b"P2\n2 1\n255\n0 zz\n", r"garbled ASCII PGM data"),
        (b"P2\n2 1\n100\n0 200\n", r"value 200 > maxval 100"),
    ],
)
def test_garbled_pgm(tmp_path: Path, content: bytes, pattern: str) -> None:
    (tmp_path / "m.pgm").write_bytes(content)
    p = _write(tmp_path, BASE)
    with pytest.raises(MapError, match=pattern) as info:
        load_map(p)
    assert "m.pgm" in str(info.value) and "'image'" in str(info.value)


def test_occupancy_map_validation() -> None:
    with pytest.raises(MapError, match=r"'data' must be a non-empty 2D grid, got shape \(3,\)"):
        OccupancyMap(np.zeros(3, dtype=np.int8), 0.1)
    with pytest.raises(MapError, match=r"'data' values must be in \[-1, 100\]"):
        OccupancyMap(np.full((2, 2), 101), 0.1)
    with pytest.raises(MapError, match=r"'data' must be integer"):
        OccupancyMap(np.zeros((2, 2)), 0.1)
    with pytest.raises(MapError, match=r"'resolution' must be a number > 0, got 0"):
        OccupancyMap(np.zeros((2, 2), dtype=np.int8), 0)
    with pytest.raises(MapError, match=r"'origin' must be 3 finite numbers"):
        OccupancyMap(np.zeros((2, 2), dtype=np.int8), 0.1, (0.0, 0.0))  # type: ignore[arg-type]
    with pytest.raises(MapError, match=r"must end in .yaml"):
        save_map(OccupancyMap(np.zeros((2, 2), dtype=np.int8), 0.1), "x.txt")


def test_nav_does_not_import_pybullet() -> None:
    import ast

    import mesa_deploy.nav.map_file as mod

    tree = ast.parse(Path(mod.__file__).read_text())
    names = {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    names |= {(n.module or "").split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    assert not names & {"pybullet", "zenoh", "mcap", "rosbags", "cv2"}
