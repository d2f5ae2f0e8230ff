"""Seeded scenario generators: ``make_episode(ScenarioConfig, seed) -> Episode`` is a pure function.

| name             | robot start → goal | humans (default)                                       | time limit |
|------------------|--------------------|--------------------------------------------------------|------------|
| empty            | (0,−8) → (0,8)     | none                                                   | 40 s       |
| circle-crossing  | (0,−4) → (0,4)     | 5 on a radius-4 circle (±0.5 m noise), goal opposite, r 0.3, v 1 (CrowdNav) | 25 s |
| square-crossing  | (0,−4) → (0,4)     | 5, start on one side of a 10 m square, goal on the other (CrowdNav) | 25 s |
| grouped-10 / -15 | (0,−8) → (0,8)     | 10 / 15 in groups of 1–4, group centres on a radius-8 circle, goals opposite, r U[0.2,0.6], v U[0.5,1.8] per group (paper §IV-A) | 40 s |
| corridor         | (0,−8) → (0,8)     | 10 in two opposing flows between walls at x = ±2.5, groups of 1–3 | 40 s |

Humans of a group share one preferred speed and goal centre; each keeps its start offset from the centre at
the goal too, so formations survive the crossing (the world adds a weak cohesion term).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..errors import ScenarioError

Range = tuple[float, float]


@dataclass(frozen=True)
class ScenarioConfig:
    """Which scenario to build and the overrides of its defaults (``None`` = the scenario's default)."""

    name: str = "grouped-10"
    n_humans: int | None = None  # number of humans [-]
    n_humans_min: int | None = (
        None  # if set, each episode draws its count uniformly from [n_humans_min, n] [-]
    )
    human_radius_m: Range | None = None  # uniform range of human radii [m]
    human_speed_mps: Range | None = None  # uniform range of preferred speeds [m/s]
    time_limit_s: float | None = None  # episode time limit [s]
    robot_start: tuple[float, float] | None = None  # [m]
    robot_goal: tuple[float, float] | None = None  # [m]
    robot_radius_m: float = 0.3  # used to keep humans clear of the robot's start and goal [m]

    def __post_init__(self) -> None:
        if self.name not in SCENARIOS:
            raise ScenarioError(f"unknown scenario {self.name!r}; known: {sorted(SCENARIOS)}")
        if self.n_humans is not None and self.n_humans < 0:
            raise ScenarioError(f"scenario field 'n_humans' must be >= 0, got {self.n_humans!r}")
        if self.n_humans_min is not None and self.n_humans_min < 0:
            raise ScenarioError(f"scenario field 'n_humans_min' must be >= 0, got {self.n_humans_min!r}")
        for fname in ("human_radius_m", "human_speed_mps"):
            rng = getattr(self, fname)
            if rng is not None and not (0 < rng[0] <= rng[1]):
                raise ScenarioError(f"scenario field '{fname}' must satisfy 0 < low <= high, got {rng!r}")
        if self.time_limit_s is not None and self.time_limit_s <= 0:
            raise ScenarioError(f"scenario field 'time_limit_s' must be > 0, got {self.time_limit_s!r}")
        if self.robot_radius_m <= 0:
            raise ScenarioError(f"scenario field 'robot_radius_m' must be > 0, got {self.robot_radius_m!r}")


@dataclass(frozen=True)
class Episode:
    """One episode's initial conditions (world frame, metres, seconds)."""

    scenario: str
    seed: int
    robot_start: np.ndarray  # (2,)
    robot_goal: np.ndarray  # (2,)
    time_limit_s: float
    human_pos: np.ndarray  # (N, 2)
    human_goal: np.ndarray  # (N, 2)
    human_radius: np.ndarray  # (N,)
    human_v_pref: np.ndarray  # (N,)
    human_group: np.ndarray  # (N,) int, group id within the episode
    human_offset: np.ndarray  # (N, 2) formation offset from the group centre
    walls: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))  # (W, 4) segments x1,y1,x2,y2

    @property
    def n_humans(self) -> int:
        return int(self.human_pos.shape[0])


# --------------------------------------------------------------------------------------------------
# Placement helpers


class _Placer:
    """Keeps placed discs (starts and goals separately) and accepts a new one only if it is clear."""

    def __init__(
        self, robot_start: np.ndarray, robot_goal: np.ndarray, robot_radius: float, robot_margin: float
    ):
        self.starts: list[tuple[np.ndarray, float]] = [(robot_start, robot_radius + robot_margin)]
        self.goals: list[tuple[np.ndarray, float]] = [(robot_goal, robot_radius + robot_margin)]
        # robot start must also stay clear of human goals and vice versa
        self.starts.append((robot_goal, robot_radius + robot_margin))
        self.goals.append((robot_start, robot_radius + robot_margin))

    @staticmethod
    def _clear(discs: list[tuple[np.ndarray, float]], p: np.ndarray, r: float, gap: float) -> bool:
        return all(np.hypot(*(p - q)) >= r + rq + gap for q, rq in discs)

    def fits(self, starts: np.ndarray, goals: np.ndarray, radii: np.ndarray, gap: float) -> bool:
        for s, g, r in zip(starts, goals, radii):
            if not (self._clear(self.starts, s, r, gap) and self._clear(self.goals, g, r, gap)):
                return False
        return True

    def add(self, starts: np.ndarray, goals: np.ndarray, radii: np.ndarray) -> None:
        for s, g, r in zip(starts, goals, radii):
            self.starts.append((s, float(r)))
            self.goals.append((g, float(r)))


def _group_sizes(rng: np.random.Generator, n: int, max_size: int) -> list[int]:
    sizes: list[int] = []
    while sum(sizes) < n:
        sizes.append(int(min(rng.integers(1, max_size + 1), n - sum(sizes))))
    return sizes


def _formation_offsets(rng: np.random.Generator, radii: np.ndarray, spacing: float) -> np.ndarray:
    """Members evenly on a small ring around the group centre, neighbours ``spacing`` apart at the rim."""
    k = len(radii)
    if k == 1:
        return np.zeros((1, 2))
    need = max(radii[i] + radii[(i + 1) % k] for i in range(k)) + spacing
    ring = need / (2.0 * np.sin(np.pi / k))
    phase = rng.uniform(0, 2 * np.pi)
    ang = phase + 2 * np.pi * np.arange(k) / k
    return ring * np.stack([np.cos(ang), np.sin(ang)], axis=-1)


@dataclass(frozen=True)
class _Defaults:
    n_humans: int
    radius: Range
    speed: Range
    time_limit_s: float
    robot_start: tuple[float, float]
    robot_goal: tuple[float, float]


def _resolve(cfg: ScenarioConfig, d: _Defaults):
    n = d.n_humans if cfg.n_humans is None else cfg.n_humans
    radius = d.radius if cfg.human_radius_m is None else cfg.human_radius_m
    speed = d.speed if cfg.human_speed_mps is None else cfg.human_speed_mps
    tl = d.time_limit_s if cfg.time_limit_s is None else cfg.time_limit_s
    start = np.asarray(d.robot_start if cfg.robot_start is None else cfg.robot_start, dtype=float)
    goal = np.asarray(d.robot_goal if cfg.robot_goal is None else cfg.robot_goal, dtype=float)
    return n, radius, speed, tl, start, goal


MAX_TRIES = 500
PLACEMENT_GAP_M = 0.2  # free space kept between humans' starts/goals (CrowdNav's discomfort distance) [m]
ROBOT_MARGIN_M = 0.5  # extra space kept around the robot's start and goal [m]


def _grouped_like(
    cfg: ScenarioConfig,
    seed: int,
    d: _Defaults,
    sample_centre: Callable[[np.random.Generator], tuple[np.ndarray, np.ndarray]],
    max_group: int,
    walls: np.ndarray,
) -> Episode:
    rng = np.random.default_rng(seed)
    n, radius, speed, tl, start, goal = _resolve(cfg, d)
    if cfg.n_humans_min is not None and cfg.n_humans_min < n:
        # drawn from its own stream so the rest of the episode's draws keep their order
        n = int(np.random.default_rng([seed, 1]).integers(cfg.n_humans_min, n + 1))
    placer = _Placer(start, goal, cfg.robot_radius_m, ROBOT_MARGIN_M)
    pos, goals, radii, vpref, group, offsets = [], [], [], [], [], []
    for gid, size in enumerate(_group_sizes(rng, n, max_group)):
        r = rng.uniform(*radius, size=size)
        v = float(rng.uniform(*speed))
        off = _formation_offsets(rng, r, PLACEMENT_GAP_M)
        for _ in range(MAX_TRIES):
            c_start, c_goal = sample_centre(rng)
            s, g = c_start + off, c_goal + off
            if placer.fits(s, g, r, PLACEMENT_GAP_M):
                break
        else:
            raise ScenarioError(
                f"scenario {cfg.name!r} (seed {seed}): cannot place {n} humans without overlap "
                f"(placed {len(pos)}); lower n_humans or human_radius_m"
            )
        placer.add(s, g, r)
        pos.extend(s)
        goals.extend(g)
        radii.extend(r)
        vpref.extend([v] * size)
        group.extend([gid] * size)
        offsets.extend(off)
    return Episode(
        scenario=cfg.name,
        seed=seed,
        robot_start=start,
        robot_goal=goal,
        time_limit_s=tl,
        human_pos=np.asarray(pos, dtype=float).reshape(-1, 2),
        human_goal=np.asarray(goals, dtype=float).reshape(-1, 2),
        human_radius=np.asarray(radii, dtype=float),
        human_v_pref=np.asarray(vpref, dtype=float),
        human_group=np.asarray(group, dtype=np.int64),
        human_offset=np.asarray(offsets, dtype=float).reshape(-1, 2),
        walls=walls,
    )


def _empty(cfg: ScenarioConfig, seed: int) -> Episode:
    d = _Defaults(0, (0.3, 0.3), (1.0, 1.0), 40.0, (0.0, -8.0), (0.0, 8.0))
    return _grouped_like(cfg, seed, d, lambda rng: (np.zeros(2), np.zeros(2)), 1, np.zeros((0, 4)))


def _circle(cfg: ScenarioConfig, seed: int) -> Episode:
    d = _Defaults(5, (0.3, 0.3), (1.0, 1.0), 25.0, (0.0, -4.0), (0.0, 4.0))
    circle_r = 4.0

    def centre(rng: np.random.Generator):
        a = rng.uniform(0, 2 * np.pi)
        noise = rng.uniform(-0.5, 0.5, size=2)
        p = circle_r * np.array([np.cos(a), np.sin(a)]) + noise
        return p, -p

    return _grouped_like(cfg, seed, d, centre, 1, np.zeros((0, 4)))


def _square(cfg: ScenarioConfig, seed: int) -> Episode:
    d = _Defaults(5, (0.3, 0.3), (1.0, 1.0), 25.0, (0.0, -4.0), (0.0, 4.0))
    width = 10.0

    def centre(rng: np.random.Generator):
        sign = 1.0 if rng.random() > 0.5 else -1.0
        s = np.array([rng.random() * width * 0.5 * sign, (rng.random() - 0.5) * width])
        g = np.array([rng.random() * width * 0.5 * -sign, (rng.random() - 0.5) * width])
        return s, g

    return _grouped_like(cfg, seed, d, centre, 1, np.zeros((0, 4)))


def _grouped(n_default: int):
    def make(cfg: ScenarioConfig, seed: int) -> Episode:
        d = _Defaults(n_default, (0.2, 0.6), (0.5, 1.8), 40.0, (0.0, -8.0), (0.0, 8.0))
        circle_r = 8.0

        def centre(rng: np.random.Generator):
            a = rng.uniform(0, 2 * np.pi)
            p = circle_r * np.array([np.cos(a), np.sin(a)]) + rng.uniform(-0.5, 0.5, size=2)
            return p, -p + rng.uniform(-0.5, 0.5, size=2)

        return _grouped_like(cfg, seed, d, centre, 4, np.zeros((0, 4)))

    return make


CORRIDOR_HALF_WIDTH_M = 2.5
CORRIDOR_HALF_LENGTH_M = 12.0


def _corridor(cfg: ScenarioConfig, seed: int) -> Episode:
    d = _Defaults(10, (0.2, 0.35), (0.5, 1.5), 40.0, (0.0, -8.0), (0.0, 8.0))
    w, L = CORRIDOR_HALF_WIDTH_M, CORRIDOR_HALF_LENGTH_M
    walls = np.array([[-w, -L, -w, L], [w, -L, w, L]], dtype=float)
    lane = w - 0.8  # keep group centres away from the walls [m]

    def centre(rng: np.random.Generator):
        x = rng.uniform(-lane, lane)
        if rng.random() < 0.5:  # walking towards the robot (−y)
            return np.array([x, rng.uniform(-2.0, 9.0)]), np.array(
                [rng.uniform(-lane, lane), rng.uniform(-L + 0.5, -L + 4.0)]
            )
        return np.array([x, rng.uniform(-5.0, 5.0)]), np.array(
            [rng.uniform(-lane, lane), rng.uniform(L - 4.0, L - 0.5)]
        )

    return _grouped_like(cfg, seed, d, centre, 3, walls)


SCENARIOS: dict[str, Callable[[ScenarioConfig, int], Episode]] = {
    "empty": _empty,
    "circle-crossing": _circle,
    "square-crossing": _square,
    "grouped-10": _grouped(10),
    "grouped-15": _grouped(15),
    "corridor": _corridor,
}


def make_episode(cfg: ScenarioConfig | str, seed: int) -> Episode:
    """Build the initial conditions of one episode; the same (cfg, seed) always gives the same episode."""
    if isinstance(cfg, str):
        cfg = ScenarioConfig(name=cfg)
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ScenarioError(f"seed must be a non-negative integer, got {seed!r}")
    return SCENARIOS[cfg.name](cfg, int(seed))
