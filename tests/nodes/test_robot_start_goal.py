"""mesa-deploy robot refuses a start or goal that cannot work, with one error line, before starting anything."""

from __future__ import annotations

import subprocess
import sys

import pytest

from mesa_deploy.errors import ConfigError
from mesa_deploy.nodes.cli_robot import check_start_goal


@pytest.mark.parametrize(
    "start, goal, match",
    [
        ([float("nan"), 0.0, 0.0], None, "must be finite"),
        ([4.0, 0.0, float("inf")], None, "yaw must be a finite number"),
        ([400.0, 0.0, 0.0], None, "off the map"),
        ([4.0, 0.0, 0.0], [4.0, 50.0], "off the map"),
        ([4.0, 0.0, 0.0], [float("nan"), 1.0], "must be finite"),
    ],
)
def test_bad_start_or_goal_is_a_config_error(start, goal, match):
    with pytest.raises(ConfigError, match=match):
        check_start_goal("corridor", start, goal)


def test_goal_in_a_wall_names_the_goal():
    from mesa_deploy.nav.map_file import load_map
    from mesa_deploy.nodes.map import resolve_map

    m = load_map(resolve_map("corridor"))
    rows, cols = (m.data >= 65).nonzero()
    wall_xy = m.cell_to_world([[rows[0], cols[0]]])[0]
    with pytest.raises(ConfigError, match=r"--goal .* is in an occupied cell"):
        check_start_goal("corridor", [4.0, 0.0, 0.0], [float(wall_xy[0]), float(wall_xy[1])])


def test_a_good_start_and_goal_pass():
    check_start_goal("corridor", [4.0, 0.0, 0.0], [6.5, 0.0])


def test_cli_prints_one_error_line_and_no_traceback(tmp_path):
    out = subprocess.run(
        [sys.executable, "-m", "mesa_deploy.cli", "robot", "--connect", "tcp/127.0.0.1:9", "--map", "corridor",
         "--start", "4", "0", "0", "--goal", "4", "50", "--run-dir", str(tmp_path / "run")],
        check=False, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert out.returncode != 0
    assert "Traceback" not in out.stderr
    assert "error:" in out.stderr and "--goal" in out.stderr and "off the map" in out.stderr, out.stderr
