"""Figures of the benchmark report (matplotlib, Agg): trajectory panel (paper Fig. 4), paths in the empty
scenario and their deviation spread (paper Figs. 2-3), per-episode deviation spread, learning curves.

Every function takes plain data (trajectories of one episode, per-episode columns, CSV logs) and writes one
PNG; none runs a simulation.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from ..crowd.rollout import Trajectory
from ..crowd.world import OUTCOME_NAMES
from .metrics import distance_to_segment


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _episode(tr: Trajectory, b: int = 0) -> tuple[int, np.ndarray]:
    n = int(tr.alive[:, b].sum())
    return n, tr.robot_pos[: n + 1, b]


def trajectory_panel(trajs: dict[str, Trajectory], out_png: str | Path, title: str = "") -> Path:
    """One subplot per method of the same seeded episode (batch index 0 of each trajectory): the robot's
    path coloured by time with a dot every 2 s, the humans' paths in grey with their discs at the start
    (light) and at the robot's final time (dark), start and goal marked."""
    plt = _plt()
    k = len(trajs)
    cols = min(4, k)
    rows = math.ceil(k / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 4.4 * rows), squeeze=False)
    for ax in axes.flat[k:]:
        ax.axis("off")
    for ax, (label, tr) in zip(axes.flat, trajs.items()):
        n, path = _episode(tr)
        hp = tr.human_pos[: n + 1, 0]
        for i in np.flatnonzero(tr.human_active[0]):
            r = tr.human_radius[0, i]
            ax.plot(hp[:, i, 0], hp[:, i, 1], color="0.6", lw=0.8)
            ax.add_patch(plt.Circle(hp[0, i], r, color="0.85", zorder=1))
            ax.add_patch(plt.Circle(hp[-1, i], r, fill=False, color="0.3", lw=1.0, zorder=2))
        t = np.arange(n + 1) * tr.dt_s
        ax.scatter(path[:, 0], path[:, 1], c=t, cmap="viridis", s=6, zorder=3)
        every = max(1, round(2.0 / tr.dt_s))
        ax.plot(path[::every, 0], path[::every, 1], "o", ms=3, color="k", zorder=4)
        ax.add_patch(plt.Circle(path[-1], 0.3, fill=False, color="tab:blue", lw=1.5, zorder=5))
        ax.plot(*tr.robot_start[0], "s", color="tab:green", ms=7)
        ax.plot(*tr.robot_goal[0], "*", color="tab:red", ms=12)
        outcome = OUTCOME_NAMES[int(tr.outcome[0])]
        ax.set_title(f"{label}: {outcome}, {tr.time_s[0]:.2f} s", fontsize=10)
        ax.set_aspect("equal")
        lim = max(9.5, float(np.abs(path).max()) + 0.5)
        ax.set(xlim=(-lim, lim), ylim=(-lim, lim))
        ax.tick_params(labelsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(out_png, dpi=90)
    plt.close(fig)
    return Path(out_png)


def empty_paths(trajs: dict[str, Trajectory], out_png: str | Path) -> Path:
    """Paper Figs. 2-3: each method's path in the obstacle-free scenario (left) and the spread of the
    distance of its sampled positions to the straight start-goal path (right, box plot per method)."""
    plt = _plt()
    fig, (a0, a1) = plt.subplots(1, 2, figsize=(11, 5), gridspec_kw={"width_ratios": [1, 1.4]})
    spreads, labels = [], []
    for label, tr in trajs.items():
        _, path = _episode(tr)
        a0.plot(path[:, 0], path[:, 1], lw=1.5, label=label)
        spreads.append(distance_to_segment(path, tr.robot_start[0], tr.robot_goal[0]))
        labels.append(label)
    first = next(iter(trajs.values()))
    a0.plot(*np.stack([first.robot_start[0], first.robot_goal[0]]).T, "k--", lw=0.8, label="straight path")
    a0.set(title="paths, empty scenario", xlabel="x [m]", ylabel="y [m]")
    a0.legend(fontsize=7)
    a1.boxplot(spreads, showfliers=True)
    a1.set_xticks(range(1, len(labels) + 1), labels, rotation=30, fontsize=8)
    a1.set(title="deviation from the straight path (per sampled position)", ylabel="distance [m]")
    fig.tight_layout()
    fig.savefig(out_png, dpi=90)
    plt.close(fig)
    return Path(out_png)


def deviation_spread(per_scenario: dict[str, dict[str, np.ndarray]], out_png: str | Path) -> Path:
    """Per-episode mean deviation from the straight path over the successful episodes, one box per method,
    one panel per scenario. ``per_scenario``: {scenario: {method label: (n,) deviations}}."""
    plt = _plt()
    k = len(per_scenario)
    fig, axes = plt.subplots(1, k, figsize=(5.5 * k, 4.5), squeeze=False)
    for ax, (scen, data) in zip(axes.flat, per_scenario.items()):
        labels = list(data)
        vals = [np.asarray(v, float)[np.isfinite(v)] for v in data.values()]
        ax.boxplot([v if v.size else [np.nan] for v in vals], showfliers=True)
        ax.set_xticks(
            range(1, len(labels) + 1),
            [f"{lab}\n(n={v.size})" for lab, v in zip(labels, vals)],
            rotation=30,
            fontsize=7,
        )
        ax.set(title=f"{scen}: mean deviation per successful episode", ylabel="deviation [m]")
    fig.tight_layout()
    fig.savefig(out_png, dpi=90)
    plt.close(fig)
    return Path(out_png)


def _float(x: str) -> float:
    try:
        return float(x)
    except (TypeError, ValueError):
        return float("nan")


def learning_curves(logs: dict[str, Path], out_png: str | Path) -> Path | None:
    """Validation success rate and return vs RL episode of every model's ``log.csv`` (trainer format:
    rows with ``val_sr`` filled). None (no file) when no log has a validation row."""
    series = {}
    for name, path in logs.items():
        with open(path, newline="") as f:
            rows = [r for r in csv.DictReader(f) if r.get("val_sr") not in ("", None)]
        if rows:
            ep = np.array([_float(r.get("episode") or "0") for r in rows])
            series[name] = (
                ep,
                np.array([_float(r["val_sr"]) for r in rows]),
                np.array([_float(r.get("val_return", "")) for r in rows]),
            )
    if not series:
        return None
    plt = _plt()
    fig, (a0, a1) = plt.subplots(1, 2, figsize=(11, 4))
    for name, (ep, sr, ret) in series.items():
        a0.plot(ep, sr, "o-", ms=3, label=name)
        a1.plot(ep, ret, "o-", ms=3, label=name)
    a0.set(title="validation success rate", xlabel="RL episode", ylim=(-0.02, 1.02))
    a1.set(title="validation discounted return", xlabel="RL episode")
    a0.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out_png, dpi=90)
    plt.close(fig)
    return Path(out_png)
