"""The launcher's episode scoring: the sim's truth and the pipeline's estimates from the bus, scored by
:class:`mesa_deploy.evaluate.stack_metrics.EpisodeMeter`.

:class:`EpisodeScorer` keeps every truth/estimate sample by stamp (the meter scores in any arrival order);
an episode is the stamp window from the sim's ``sim/episode`` ``start`` status to its ``end`` status, scored
once its last scan's estimates are in (in lockstep the sim ends an episode only after the answer to its
last scan, so they are on their way; waiting for them at most ``score_wait_s``, instead of racing them,
makes a run print the same numbers every time). A failed episode gets its reason: the behaviour layer's
give-up, or at a timeout what the behaviour was doing. :func:`scene_for_scenario` gives the meter the
geometry of a sim scenario (its map and LiDAR beams).
"""

from __future__ import annotations

import threading
import time
from typing import Any

from ..bus.messages import PoseWithCovarianceStamped, TrackedHumans
from ..evaluate.stack_metrics import EpisodeMeter, EpisodeResult, MeterScene, MetricsConfig
from ..nav.map_file import load_map
from ..physics.lidar import lidar_profile
from ..physics.scenario import load_sim
from .convert import humans_arrays, pose_to_xy_yaw

NS_PER_S = 1_000_000_000


def scene_for_scenario(scenario: str) -> MeterScene:
    """The :class:`MeterScene` of a sim scenario file (its map and its LiDAR profile)."""
    sim = load_sim(scenario)
    prof = lidar_profile(sim.physics.lidar, sim.source)
    return MeterScene(load_map(sim.map_path()), prof.angles(), prof.range_max_m)


class EpisodeScorer:
    """Scores the sim's episodes from the bus (module doc). Thread-safe: fed from the zenoh threads,
    :meth:`score_pending` from the launcher's loop."""

    def __init__(self, meter: EpisodeMeter | None, scenario: str | None, score_wait_s: float = 2.0) -> None:
        self.lock = threading.Lock()
        self.enabled = scenario is not None  # robot mode: no truth, nothing to score
        self.meter = meter if meter is not None else EpisodeMeter(
            MetricsConfig(), scene=scene_for_scenario(scenario) if scenario is not None else None)  # fmt: skip
        self.score_wait_s = score_wait_s
        self.results: list[EpisodeResult] = []
        self.episode_events: list[dict[str, str]] = []  # the sim's raw 'sim/episode' status values
        self.episodes_done = 0
        self.last_stamp = 0  # newest ground-truth stamp [ns]
        self._episode_start_ns: int | None = None
        self._pending: list[
            tuple[dict[str, str], int, int, float]
        ] = []  # (end status, first, last ns, deadline)
        self._behavior: list[tuple[int, str]] = []  # (stamp, message) of the behaviour's transitions
        self._time_offset_ns = 0

    # ------------------------------------------------------------------ the sim's progress
    def progress(self) -> tuple[int, int]:
        """(episodes done, the stamp a restarted sim starts after [ns]): it must not go back in time."""
        with self.lock:
            offset = max(self._time_offset_ns, self.last_stamp + 2 * NS_PER_S if self.last_stamp else 0)
            return self.episodes_done, offset

    def sim_restarted(self) -> bool:
        """The sim restarted: True if an episode was in progress (it is lost and run again)."""
        with self.lock:
            aborted = self._episode_start_ns is not None
            self._episode_start_ns = None
        return aborted

    def episode_event(self, v: dict[str, str], stamp_ns: int) -> None:
        with self.lock:
            self.episode_events.append(v)
            if v["event"] == "start":
                self._episode_start_ns = stamp_ns
                return
            if self._episode_start_ns is not None:  # else its start was lost with a restarted sim
                deadline = time.monotonic() + self.score_wait_s
                self._pending.append((v, self._episode_start_ns, stamp_ns, deadline))
            self._episode_start_ns = None
            self.episodes_done += 1
            self._time_offset_ns = self.last_stamp + 2 * NS_PER_S

    def behavior_event(self, stamp_ns: int, message: str) -> None:
        """A transition of the behaviour layer (nodes/behavior_node.py)."""
        with self.lock:
            self._behavior.append((stamp_ns, message))

    @property
    def pending(self) -> bool:
        return bool(self._pending)

    # ------------------------------------------------------------------ scoring
    def score_pending(self, flush: bool = False) -> list[EpisodeResult]:
        """Score the ended episodes whose last scan's estimates have arrived (or whose wait ran out; all of
        them with ``flush``); returns the newly scored ones."""
        done = []
        while True:
            with self.lock:
                if not self._pending:
                    return done
                v, first, last, deadline = self._pending[0]
                last_scan = int(v.get("last_scan_ns", "0"))
                if not (flush or self.meter.has_estimates(last_scan) or time.monotonic() > deadline):
                    return done
                self._pending.pop(0)
                res = self.meter.finish(len(self.results), int(v["seed"]), v["outcome"], float(v["time_s"]),
                                        int(v["collisions"]), int(v["wall_contact_steps"]), window=(first, last))  # fmt: skip
                res.reason = self._failure_reason(v, res.outcome, first, last)
                self.meter.discard_through(last)
                self.results.append(res)
            done.append(res)

    def _failure_reason(self, v: dict[str, str], outcome: str, first: int, last: int) -> str:
        """Why an episode failed: the behaviour's give-up (the sim's ``reason``), at a timeout what the
        behaviour was doing (its last transition in the episode), a contact. '' for a success."""
        seen = [m for s, m in self._behavior if first <= s <= last]
        self._behavior = [(s, m) for s, m in self._behavior if s > last]
        if outcome == "success":
            return ""
        if v.get("reason"):
            return f"gave up: {v['reason']}"
        doing = (
            f"last behaviour transition {seen[-1]}" if seen else "following the path, no recovery triggered"
        )
        if outcome == "timeout":
            return f"timeout after {float(v['time_s']):.0f} s; {doing}"
        if outcome == "collision":
            return f"reached the goal after contact with {v['collisions']} human(s)"
        return f"{outcome}; {doing}"

    # ------------------------------------------------------------------ samples (zenoh threads)
    def _with_meter(self, fn: Any) -> None:
        if not self.enabled:
            return
        with self.lock:
            fn(self.meter)

    def on_truth_pose(self, o: Any) -> None:
        self.last_stamp = max(self.last_stamp, o.stamp_ns)
        self._with_meter(lambda m: m.truth_pose(o.stamp_ns, pose_to_xy_yaw(o.pose)))

    def on_truth_humans(self, h: TrackedHumans) -> None:
        _, pos, vel, rad = humans_arrays(h)
        self._with_meter(lambda m: m.truth_humans(h.stamp_ns, pos, vel, rad))

    def on_amcl(self, p: PoseWithCovarianceStamped) -> None:
        self._with_meter(lambda m: m.estimate_pose(p.stamp_ns, pose_to_xy_yaw(p.pose)))

    def on_humans(self, h: TrackedHumans) -> None:
        _, pos, _, _ = humans_arrays(h)
        self._with_meter(lambda m: m.tracked_humans(h.stamp_ns, pos))
