"""Episode drawing and ``mesa-deploy crowd render``: files written, what is drawn where, user errors."""

import subprocess
import sys

import numpy as np
import pytest
from matplotlib.colors import to_rgb
from PIL import Image

from mesa_deploy.cli import main
from mesa_deploy.crowd.render import EpisodeCanvas, Frame, Scene, group_colour, scene_from_trajectory
from mesa_deploy.crowd.rollout import rollout
from mesa_deploy.crowd.scenarios import ScenarioConfig, make_episode
from mesa_deploy.crowd.warning_zone import WarningZoneConfig
from mesa_deploy.crowd.world import TIMEOUT, RobotConfig, WorldConfig
from mesa_deploy.errors import CheckpointError, ConfigError
from mesa_deploy.policy import cli as crowd_cli
from mesa_deploy.policy.baselines import OrcaRobot
from mesa_deploy.resources import models_dir

SMALL = ["--scenario", "grouped-10", "--n-humans", "4", "--time-limit", "3", "--size", "128", "--no-progress"]


def _render(tmp_path, out, *extra):
    return main(["crowd", "render", *SMALL, *extra, "--out", str(tmp_path / out)])


def _small_rollout(**robot):
    cfg = WorldConfig(robot=RobotConfig(**robot))
    return rollout(
        cfg, [make_episode(ScenarioConfig("grouped-10", n_humans=4, time_limit_s=3.0), 0)], OrcaRobot()
    )


def test_gif_has_one_frame_per_step_and_summary_matches_rollout(tmp_path, capsys):
    assert _render(tmp_path, "a/b/episode.gif") == 0  # nested output directory is created
    traj = _small_rollout()
    out = capsys.readouterr().out
    summary = crowd_cli.episode_summary(traj)
    assert f"outcome: {summary['outcome']}" in out
    assert f"time: {summary['time_s']:.2f} s" in out
    assert f"path length: {summary['path_length_m']:.2f} m" in out
    with Image.open(tmp_path / "a/b/episode.gif") as im:
        assert im.size == (128, 128)
        assert im.n_frames == int(traj.steps[0]) + 1


def test_png_summary_and_mp4(tmp_path):
    imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg")
    assert _render(tmp_path, "summary.png") == 0
    with Image.open(tmp_path / "summary.png") as im:
        assert im.size == (128, 128)
        assert np.asarray(im.convert("RGB")).std() > 10
    assert _render(tmp_path, "episode.mp4", "--fps", "8") == 0
    n_frames, secs = imageio_ffmpeg.count_frames_and_secs(str(tmp_path / "episode.mp4"))
    steps = int(_small_rollout().steps[0])
    assert n_frames == steps + 1
    assert secs == pytest.approx((steps + 1) / 8, abs=0.2)


@pytest.mark.parametrize(
    "args, message",
    [
        (["--scenario", "nope"], "unknown scenario 'nope'"),
        (["--human-radius", "-0.2"], "--human-radius must satisfy 0 < low <= high"),
        (["--human-radius", "0.4", "0.2"], "--human-radius must satisfy"),
        (["--n-humans", "300"], "cannot place 300 humans"),
        (["--n-humans", "-1"], "n_humans"),
        (["--out", "{tmp}/episode.avi"], "unknown extension '.avi'"),
        (["--policy", "mesa"], "valid policies: ['goal_seeker', 'learned', 'orca', 'social_force']"),
        (["--policy", "orca", "--checkpoint", "x.pt"], "takes no --checkpoint"),
        (["--v-pref", "-1"], "v_pref_mps must be > 0"),
        (["--robot-radius", "0"], "--robot-radius): robot.radius_m must be > 0"),
        (["--seed", "-3"], "seed must be a non-negative integer"),
        (["--fps", "0"], "--fps must be a number > 0"),
        (["--time-limit", "-5"], "'time_limit_s' must be > 0"),
    ],
)
def test_bad_input_is_an_error_line_and_exit_2(tmp_path, capsys, args, message):
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    out = tmp_path / "x" / "episode.gif"
    rc = main(["crowd", "render", "--no-progress", "--out", str(out), *args])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.startswith("error: ") and "Traceback" not in err
    assert message in err
    assert not out.exists()


def test_policy_registry_is_the_extension_point(tmp_path, capsys, monkeypatch):
    with pytest.raises(
        ConfigError, match=r"valid policies: \['goal_seeker', 'learned', 'orca', 'social_force'\]"
    ):
        crowd_cli.make_policy("nope", WorldConfig())

    def stand_still(req):
        assert req.checkpoint is not None and req.checkpoint.name == "w.pt"
        return lambda cfg, state: np.zeros((state.batch_size, 2))

    registry = dict(crowd_cli.POLICIES)
    registry["still"] = crowd_cli.PolicyEntry(stand_still, "never moves (test)", needs_checkpoint=True)
    monkeypatch.setattr(crowd_cli, "POLICIES", registry)
    with pytest.raises(ConfigError, match="needs --checkpoint"):
        crowd_cli.make_policy("still", WorldConfig())
    capsys.readouterr()
    rc = main(
        [
            "crowd",
            "render",
            *SMALL,
            "--policy",
            "still",
            "--checkpoint",
            "w.pt",
            "--human-radius",
            "0.2",
            "--out",
            str(tmp_path / "s.png"),
        ]
    )
    out = capsys.readouterr().out
    assert rc == 0
    assert "path length: 0.00 m" in out and "time: 3.00 s" in out


def _pixel(canvas, xy):
    """RGB in [0, 1] of world point ``xy`` in the canvas's image."""
    img = canvas.rgb()
    x, y = canvas.ax.transData.transform(xy)
    return img[round(img.shape[0] - y), round(x)] / 255.0


def test_learned_policy_loads_a_shipped_model_and_refuses_a_mismatch():
    holonomic = WorldConfig()
    with pytest.raises(ConfigError, match="needs --checkpoint"):
        crowd_cli.make_policy("learned", holonomic)
    with pytest.raises(CheckpointError, match="robot_dim 6 does not fit the holonomic robot"):
        crowd_cli.make_policy("learned", holonomic, models_dir() / "mesa-tb3" / "best.pt")  # a unicycle model
    policy = crowd_cli.make_policy("learned", holonomic, models_dir() / "mesa" / "best.pt")
    state_episode = make_episode(ScenarioConfig("grouped-10", n_humans=2, time_limit_s=1.0), 0)
    traj = rollout(holonomic, [state_episode], policy)
    assert traj.outcome[0] == TIMEOUT and np.all(np.isfinite(traj.robot_pos))  # 1 s is too short for 16 m


def test_discs_zones_and_robot_are_drawn_where_they_are():
    zones = WarningZoneConfig()
    scene = Scene(
        0.3,
        np.array([0.0, -4.0]),
        np.array([0.0, 4.0]),
        np.array([0.4, 0.3]),
        np.array([0, 3]),
        np.zeros((0, 4)),
        zones,
        "test",
    )
    # human 0 walks +x fast (narrow zone ahead, 1.8 m long), human 1 stands (full circle of radius 0.3 m)
    frame = Frame(
        1.0,
        np.array([0.0, -2.0]),
        np.pi / 2,
        np.array([[0.0, -4.0], [0.0, -2.0]]),
        np.array([[-2.0, 1.0], [3.0, 1.0]]),
        np.array([[1.5, 0.0], [0.0, 0.0]]),
        "running",
    )
    canvas = EpisodeCanvas(scene, (-5.0, 5.0, -5.0, 5.0))
    canvas.draw(frame, "t")
    white = np.ones(3)
    palette = {f"group {g}": to_rgb(group_colour(g)) for g in range(10)} | {
        "robot": to_rgb("#ffd400"),
        "white": white,
    }

    def nearest(xy):
        rgb = _pixel(canvas, xy)
        return min(palette, key=lambda k: np.sum((np.asarray(palette[k]) - rgb) ** 2))

    assert nearest((-2.0, 1.0)) == "group 0"  # disc in its group colour
    assert nearest((3.0, 1.0)) == "group 3"
    assert nearest((0.15, -2.1)) == "robot"  # (its centre has the heading tick and the path line)
    assert nearest((4.5, 4.5)) == "white"  # empty arena
    ahead, behind = _pixel(canvas, (-0.6, 1.0)), _pixel(canvas, (-3.0, 1.0))
    assert not np.allclose(ahead, white, atol=0.03)  # inside the warning zone: tinted
    assert np.allclose(behind, white, atol=0.03)  # behind a fast walker: no zone
    assert canvas.title.get_text() == "t"


def test_scene_from_trajectory_drops_padding_and_ends_with_the_outcome():
    cfg = WorldConfig()
    eps = [make_episode("grouped-15", 0), make_episode("grouped-10", 1)]
    traj = rollout(cfg, eps, OrcaRobot())
    scene, frames = scene_from_trajectory(traj, 1, 0.3, cfg.warning_zone)
    assert scene.human_radius.shape == (10,) and frames[0].human_pos.shape == (10, 2)
    assert len(frames) == int(traj.steps[1]) + 1
    assert frames[-1].outcome in ("success", "collision", "timeout")
    assert all(f.outcome == "running" for f in frames[:-1])
    np.testing.assert_array_equal(frames[-1].robot_path, traj.robot_pos[: len(frames), 1])


@pytest.mark.slow
def test_make_crowd_demo_command(tmp_path):
    # exactly what `make crowd-demo` runs (output path aside), as a separate process
    out = tmp_path / "runs" / "episode.gif"
    exe = [sys.executable, "-m", "mesa_deploy.cli"]
    proc = subprocess.run(
        [
            *exe,
            "crowd",
            "render",
            "--scenario",
            "grouped-10",
            "--policy",
            "orca",
            "--seed",
            "0",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert "outcome: " in proc.stdout and "path length: " in proc.stdout
    with Image.open(out) as im:
        assert im.n_frames > 10
