"""Restart-restore: what a restarted node gets back so the run goes on where it was.

The launcher keeps the newest ``amcl_pose`` and ``goal_pose`` it heard. When the supervisor restarts
``localization``, the node gets that pose back as ``initialpose`` (0.05 m / 0.05 rad standard deviation);
a restarted ``planner`` gets the last goal. Both are published once the node's ready file exists and the
settle time has passed (its subscriptions are then connected). The other restarts need nothing: the
detector's tracks and the policy's behaviour start afresh, the sim resumes with the episodes still to run
(:meth:`.scoring.EpisodeScorer.progress`) and the recorder writes a new part file.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..bus.messages import PoseStamped, PoseWithCovarianceStamped
from .convert import pose_cov_record, pose_to_xy_yaw

RESTORED = ("localization", "planner")  # the nodes a restart gives their state back to


class RestartRestore:
    """Remembers the pose and goal (bus callbacks) and restores them into a restarted node (module doc)."""

    def __init__(
        self, ready_dir: Path, ready_timeout_s: float, settle_s: float, stop: threading.Event
    ) -> None:
        self.ready_dir = ready_dir
        self.ready_timeout_s = ready_timeout_s
        self.settle_s = settle_s
        self.stop = stop
        self.last_pose: PoseWithCovarianceStamped | None = None
        self.last_goal: PoseStamped | None = None
        self.pub_initialpose: Any = None  # set by the launcher once its bus session is open
        self.pub_goal: Any = None

    def attach(self, bus: Any) -> None:
        """Publish through ``bus`` and listen to ``amcl_pose`` and ``goal_pose`` on it."""
        self.pub_initialpose = bus.publisher("initialpose")
        self.pub_goal = bus.publisher("goal_pose")
        bus.subscribe("goal_pose", self.on_goal)

    def on_amcl(self, p: PoseWithCovarianceStamped) -> None:
        self.last_pose = p

    def on_goal(self, g: PoseStamped) -> None:
        self.last_goal = g

    def restarted(self, name: str) -> None:
        """The supervisor restarted ``name``: restore it in the background (if it is one of RESTORED)."""
        if name in RESTORED:
            threading.Thread(target=self.restore, args=(name,), daemon=True).start()

    def restore(self, name: str) -> None:
        ready = self.ready_dir / name
        deadline = time.monotonic() + self.ready_timeout_s
        while not ready.exists() and time.monotonic() < deadline and not self.stop.is_set():
            time.sleep(0.05)
        time.sleep(self.settle_s)
        if name == "localization" and self.last_pose is not None:
            p = self.last_pose
            self.pub_initialpose.publish(
                pose_cov_record(p.stamp_ns, pose_to_xy_yaw(p.pose), np.diag([0.05**2] * 3))
            )
        if name == "planner" and self.last_goal is not None:
            self.pub_goal.publish(self.last_goal)
