"""Drawing crowd-world episodes: animated GIF / MP4, a static PNG summary, RGB frames for gymnasium.

What is drawn (world frame, metres, equal axes): humans as discs coloured by group, each with its dynamic
warning-zone sector (:func:`~mesa_deploy.crowd.warning_zone.sector_polygon` with
:func:`~.warning_zone.zone_radius` / :func:`~.warning_zone.zone_angle` of its current speed), the robot disc
with a heading tick and the path it has driven, its start (hollow circle) and goal (star), wall segments,
and the time and outcome in the title.

Only matplotlib's object API is used (``Figure`` + ``FigureCanvasAgg``), never ``pyplot``, so importing or
calling this module does not change the process's matplotlib backend. MP4 goes through the ffmpeg binary
that the ``imageio-ffmpeg`` package ships (no system ffmpeg needed).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Polygon

from ..errors import ConfigError
from .rollout import Trajectory
from .warning_zone import WarningZoneConfig, sector_polygon, zone_angle, zone_radius
from .world import OUTCOME_NAMES, CrowdState

OUT_EXTENSIONS = (".gif", ".mp4", ".png")
_GROUP_COLOURS = (
    "#1f77b4",
    "#ff7f0e",
    "#2ca02c",
    "#d62728",
    "#9467bd",
    "#8c564b",
    "#e377c2",
    "#7f7f7f",
    "#bcbd22",
    "#17becf",
)  # fmt: skip  (matplotlib's tab10)
_ROBOT_COLOUR = "#ffd400"


@dataclass(frozen=True)
class RenderConfig:
    size_px: int = 640  # width = height of the image; even, so H.264 (yuv420p) accepts it [px]
    dpi: int = 100  # matplotlib dots per inch (only scales fonts and line widths) [-]
    margin_m: float = 1.0  # free border around everything that moves [m]
    show_zones: bool = True  # draw the humans' warning-zone sectors
    zone_alpha: float = 0.15  # fill opacity of the warning zones [-]

    def __post_init__(self) -> None:
        if self.size_px < 64 or self.size_px % 2:
            raise ConfigError(f"render size_px must be an even number >= 64, got {self.size_px!r}")
        if self.dpi <= 0:
            raise ConfigError(f"render dpi must be > 0, got {self.dpi!r}")
        if self.margin_m < 0:
            raise ConfigError(f"render margin_m must be >= 0, got {self.margin_m!r}")


class Scene(NamedTuple):
    """What does not change during one episode (world frame)."""

    robot_radius_m: float
    robot_start: np.ndarray  # (2,) [m]
    robot_goal: np.ndarray  # (2,) [m]
    human_radius: np.ndarray  # (N,) [m], active humans only
    human_group: np.ndarray  # (N,) int
    walls: np.ndarray  # (W, 4) finite segments [m]
    zone_cfg: WarningZoneConfig
    label: str  # e.g. "grouped-10 seed 0, orca robot"


class Frame(NamedTuple):
    """One instant of one episode."""

    t_s: float
    robot_pos: np.ndarray  # (2,) [m]
    robot_theta: float  # [rad]
    robot_path: np.ndarray  # (k, 2) positions driven so far, including the current one [m]
    human_pos: np.ndarray  # (N, 2) [m]
    human_vel: np.ndarray  # (N, 2) [m/s]
    outcome: str  # "running", "success", "collision", "timeout"


def group_colour(group: int) -> str:
    """Colour of a group id (tab10, cycling)."""
    return _GROUP_COLOURS[int(group) % len(_GROUP_COLOURS)]


def _finite_walls(walls: np.ndarray) -> np.ndarray:
    walls = np.asarray(walls, dtype=float).reshape(-1, 4)
    return walls[np.all(np.isfinite(walls), axis=1)]


def scene_from_trajectory(
    traj: Trajectory, b: int, robot_radius_m: float, zone_cfg: WarningZoneConfig, label: str = ""
) -> tuple[Scene, list[Frame]]:
    """Scene and frames (one per recorded instant up to the end of episode ``b``) of a rollout."""
    act = traj.human_active[b]
    n_steps = int(traj.steps[b])
    scene = Scene(
        robot_radius_m,
        traj.robot_start[b],
        traj.robot_goal[b],
        traj.human_radius[b, act],
        traj.human_group[b, act],
        _finite_walls(traj.walls[b]),
        zone_cfg,
        label,
    )
    frames = []
    final = OUTCOME_NAMES[int(traj.outcome[b])]
    for t in range(n_steps + 1):
        frames.append(
            Frame(
                t_s=t * traj.dt_s,
                robot_pos=traj.robot_pos[t, b],
                robot_theta=float(traj.robot_theta[t, b]),
                robot_path=traj.robot_pos[: t + 1, b],
                human_pos=traj.human_pos[t, b][act],
                human_vel=traj.human_vel[t, b][act],
                outcome=final if t == n_steps else "running",
            )
        )
    return scene, frames


def scene_from_state(
    state: CrowdState,
    b: int,
    robot_radius_m: float,
    zone_cfg: WarningZoneConfig,
    robot_path: np.ndarray,
    label: str = "",
) -> tuple[Scene, Frame]:
    """Scene and current frame of episode ``b`` of a live batch state (the gymnasium adapter's render)."""
    act = state.human_active[b]
    scene = Scene(
        robot_radius_m,
        state.robot_start[b],
        state.robot_goal[b],
        state.human_radius[b, act],
        state.human_group[b, act],
        _finite_walls(state.walls[b]),
        zone_cfg,
        label,
    )
    frame = Frame(
        float(state.t_s[b]),
        state.robot_pos[b],
        float(state.robot_theta[b]),
        robot_path,
        state.human_pos[b][act],
        state.human_vel[b][act],
        OUTCOME_NAMES[int(state.outcome[b])],
    )
    return scene, frame


def arena_extent(scene: Scene, points: list[np.ndarray], margin: float) -> tuple[float, float, float, float]:
    """Square (x_min, x_max, y_min, y_max) [m] holding start, goal, walls and ``points`` (arrays (..., 2))."""
    pts = [scene.robot_start[None], scene.robot_goal[None]] + [p.reshape(-1, 2) for p in points]
    if scene.walls.shape[0]:
        pts.append(scene.walls.reshape(-1, 2))
    xy = np.concatenate(pts)
    xy = xy[np.all(np.abs(xy) < 1e5, axis=1)]  # padding humans live at 1e6
    reach = margin + max(float(scene.human_radius.max(initial=0.0)), scene.robot_radius_m)
    lo, hi = xy.min(axis=0) - reach, xy.max(axis=0) + reach
    centre, half = (lo + hi) / 2, float(np.max(hi - lo)) / 2
    return centre[0] - half, centre[0] + half, centre[1] - half, centre[1] + half


def _title(scene: Scene, frame: Frame, final_outcome: str, final_time_s: float) -> str:
    head = f"{scene.label}\n" if scene.label else ""
    end = f"{final_outcome} at {final_time_s:.2f} s" if final_outcome != "running" else "running"
    return f"{head}t = {frame.t_s:5.2f} s    outcome: {end}"


class EpisodeCanvas:
    """A figure with one artist per object; :meth:`draw` moves them to a frame (no re-layout per frame)."""

    def __init__(
        self, scene: Scene, extent: tuple[float, float, float, float], cfg: RenderConfig = RenderConfig()
    ):
        self.scene, self.cfg = scene, cfg
        inch = cfg.size_px / cfg.dpi
        self.fig = Figure(figsize=(inch, inch), dpi=cfg.dpi)
        self.canvas = FigureCanvasAgg(self.fig)
        ax = self.ax = self.fig.add_axes((0.1, 0.07, 0.86, 0.8))
        ax.set_xlim(extent[0], extent[1])
        ax.set_ylim(extent[2], extent[3])
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.grid(True, lw=0.3, alpha=0.5)
        for x1, y1, x2, y2 in scene.walls:
            ax.plot([x1, x2], [y1, y2], color="k", lw=2.5, solid_capstyle="butt")
        ax.plot(*scene.robot_start, marker="o", ms=9, mfc="none", mec="k", ls="none")
        ax.plot(*scene.robot_goal, marker="*", ms=15, color="#d62728", ls="none")
        n = scene.human_radius.shape[0]
        colours = [group_colour(g) for g in scene.human_group]
        self.zones = []
        if cfg.show_zones:
            for i in range(n):
                poly = Polygon(
                    np.zeros((3, 2)), closed=True, fc=colours[i], ec=colours[i], alpha=cfg.zone_alpha, lw=0.5
                )
                ax.add_patch(poly)
                self.zones.append(poly)
        self.humans = []
        for i in range(n):
            disc = Circle((0.0, 0.0), float(scene.human_radius[i]), fc=colours[i], ec="k", lw=0.6, alpha=0.9)
            ax.add_patch(disc)
            self.humans.append(disc)
        (self.path,) = ax.plot([], [], color="k", lw=1.2, ls="--")
        self.robot = Circle((0.0, 0.0), scene.robot_radius_m, fc=_ROBOT_COLOUR, ec="k", lw=1.2, zorder=5)
        ax.add_patch(self.robot)
        (self.heading,) = ax.plot([], [], color="k", lw=1.5, zorder=6)
        self.title = ax.set_title("", fontsize=9)

    def draw(self, frame: Frame, title: str) -> None:
        """Move every artist to ``frame`` and set the title."""
        speed = np.hypot(frame.human_vel[:, 0], frame.human_vel[:, 1])
        heading = np.arctan2(frame.human_vel[:, 1], frame.human_vel[:, 0])
        r_wz = zone_radius(speed, self.scene.human_radius, self.scene.zone_cfg)
        ang = zone_angle(speed, self.scene.zone_cfg)
        for i, disc in enumerate(self.humans):
            disc.center = (float(frame.human_pos[i, 0]), float(frame.human_pos[i, 1]))
        for i, poly in enumerate(self.zones):
            poly.set_xy(sector_polygon(frame.human_pos[i], float(heading[i]), float(r_wz[i]), float(ang[i])))
        self.robot.center = (float(frame.robot_pos[0]), float(frame.robot_pos[1]))
        tip = frame.robot_pos + self.scene.robot_radius_m * np.array(
            [np.cos(frame.robot_theta), np.sin(frame.robot_theta)]
        )
        self.heading.set_data([frame.robot_pos[0], tip[0]], [frame.robot_pos[1], tip[1]])
        self.path.set_data(frame.robot_path[:, 0], frame.robot_path[:, 1])
        self.title.set_text(title)

    def rgb(self) -> np.ndarray:
        """The current image as (H, W, 3) uint8."""
        self.canvas.draw()
        return np.asarray(self.canvas.buffer_rgba())[..., :3].copy()


def frame_rgb(
    scene: Scene,
    frame: Frame,
    extent: tuple[float, float, float, float] | None = None,
    cfg: RenderConfig = RenderConfig(),
) -> np.ndarray:
    """One frame as an (H, W, 3) uint8 image; ``extent`` defaults to :func:`arena_extent` of this frame."""
    if extent is None:
        extent = arena_extent(scene, [frame.human_pos, frame.robot_path], cfg.margin_m)
    canvas = EpisodeCanvas(scene, extent, cfg)
    canvas.draw(frame, _title(scene, frame, frame.outcome, frame.t_s))
    return canvas.rgb()


def check_out_path(path: str | Path) -> Path:
    """Validate an output path's extension (``.gif``, ``.mp4``, ``.png``); raises :class:`ConfigError`."""
    path = Path(path)
    if path.suffix.lower() not in OUT_EXTENSIONS:
        raise ConfigError(
            f"--out {str(path)!r}: unknown extension {path.suffix!r}; use one of {list(OUT_EXTENSIONS)}"
        )
    return path


def _animate(
    scene: Scene,
    frames: list[Frame],
    path: Path,
    fps: float,
    cfg: RenderConfig,
    progress: Callable[[int], None] | None,
) -> None:
    from matplotlib import animation, rcParams

    extent = arena_extent(
        scene, [np.stack([f.human_pos for f in frames]), frames[-1].robot_path], cfg.margin_m
    )
    canvas = EpisodeCanvas(scene, extent, cfg)
    if path.suffix.lower() == ".mp4":
        import imageio_ffmpeg

        rcParams["animation.ffmpeg_path"] = imageio_ffmpeg.get_ffmpeg_exe()
        writer: animation.AbstractMovieWriter = animation.FFMpegWriter(
            fps=fps, codec="libx264", extra_args=["-pix_fmt", "yuv420p"]
        )
    else:
        writer = animation.PillowWriter(fps=fps)
    final = frames[-1]
    with writer.saving(canvas.fig, str(path), dpi=cfg.dpi):
        for k, frame in enumerate(frames):
            canvas.draw(
                frame, _title(scene, frame, final.outcome if k == len(frames) - 1 else "running", final.t_s)
            )
            writer.grab_frame()
            if progress is not None:
                progress(1)


def _summary(scene: Scene, frames: list[Frame], path: Path, cfg: RenderConfig, path_length_m: float) -> None:
    """Static PNG: every human's track, the robot's path with time marks, the final frame on top."""
    extent = arena_extent(
        scene, [np.stack([f.human_pos for f in frames]), frames[-1].robot_path], cfg.margin_m
    )
    canvas = EpisodeCanvas(scene, extent, cfg)
    ax = canvas.ax
    tracks = np.stack([f.human_pos for f in frames])  # (T, N, 2)
    for i, g in enumerate(scene.human_group):
        ax.plot(tracks[:, i, 0], tracks[:, i, 1], color=group_colour(g), lw=1.0, alpha=0.6)
        ax.add_patch(
            Circle(
                tuple(tracks[0, i]),
                float(scene.human_radius[i]),
                fc="none",
                ec=group_colour(g),
                lw=0.6,
                ls=":",
            )
        )
    every = max(1, round(2.0 / max(frames[1].t_s - frames[0].t_s, 1e-9))) if len(frames) > 1 else 1
    for f in frames[::every]:
        ax.add_patch(
            Circle(tuple(f.robot_pos), scene.robot_radius_m, fc=_ROBOT_COLOUR, ec="k", lw=0.4, alpha=0.35)
        )
        ax.annotate(f"{f.t_s:.0f}", tuple(f.robot_pos), fontsize=6, ha="center", va="center")
    final = frames[-1]
    head = f"{scene.label}\n" if scene.label else ""
    canvas.draw(final, f"{head}outcome: {final.outcome} at {final.t_s:.2f} s, path {path_length_m:.2f} m")
    canvas.fig.savefig(str(path), dpi=cfg.dpi)


def render_episode(
    scene: Scene,
    frames: list[Frame],
    path: str | Path,
    *,
    fps: float,
    path_length_m: float,
    cfg: RenderConfig = RenderConfig(),
    progress: Callable[[int], None] | None = None,
) -> Path:
    """Write an episode to ``path``: ``.gif`` / ``.mp4`` animation (one image per frame at ``fps``) or a
    ``.png`` summary. Creates the parent directory. Raises :class:`ConfigError` for a bad extension or fps."""
    path = check_out_path(path)
    if not fps > 0:
        raise ConfigError(f"--fps must be > 0, got {fps!r}")
    if not frames:
        raise ConfigError("render_episode: no frames to draw")
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix.lower() == ".png":
        _summary(scene, frames, path, cfg, path_length_m)
        if progress is not None:
            progress(len(frames))
    else:
        _animate(scene, frames, path, fps, cfg, progress)
    return path


__all__ = [
    "OUT_EXTENSIONS",
    "EpisodeCanvas",
    "Frame",
    "RenderConfig",
    "Scene",
    "arena_extent",
    "check_out_path",
    "frame_rgb",
    "group_colour",
    "render_episode",
    "scene_from_state",
    "scene_from_trajectory",
]
