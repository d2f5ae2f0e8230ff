"""The behaviour layer (:mod:`mesa_deploy.nav.behavior`) in the deployment stack: where it runs and how it talks.

Where: in the **policy node**. It is the one node that already holds every input of the machine for
the same scan stamp (pose, tracked humans, sub-goal, scan, the policy's command and the safety
filter's verdict) and that makes the command a recovery must override, so the machine adds no join
and no extra hop on the scan → ``cmd_vel`` path. What it needs from elsewhere arrives on
``/diagnostics``, which every node already publishes:

* status ``localization``, value ``health`` (``OK`` / ``DEGRADED`` / ``LOST``): ``LOST`` is
  "localisation unhealthy" for the machine;
* status ``planner``, value ``plan_error`` (``''`` or e.g. ``goal in an obstacle``): the planner's
  current failure, published at once when it changes.

What it sends, also on ``/diagnostics``, one :class:`~mesa_deploy.bus.messages.DiagnosticArray` per
transition (before the ``cmd_vel`` of that step), status ``policy/behavior``: message
``t=… s FROM -> TO: why``, values ``stamp_ns`` (the scan stamp it answers), ``from``, ``to``, ``why``,
``replan`` (``clear`` when the planner must clear and replan), ``people`` (``x,y,r;…`` of the tracked
humans, the replan's temporary cost) and ``give_up`` (the reason, in GIVE_UP). The planner node reacts
to ``replan`` at its first pose stamped at least :data:`REPLAN_DELAY_S` after the request (in
lockstep the request has that much sim time to arrive, so the new path starts at the same step in
every run; the behaviour stands still in REPLAN meanwhile), the sim node ends the episode on ``give_up`` and the launcher prints the reason in the
episode summary. No new topic and no new message type: a Nav2 user reads the same transitions in
``rqt_robot_monitor``.

Lockstep: the machine's input is a function of the stamped messages and the stamps themselves
(``t_s`` = scan stamp), so a replay gives the same transitions. The diagnostics it reads
(localisation health, planner error) are state that changes rarely; they are taken as they are when
the step is decided.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from ..bus.messages import DiagnosticArray, DiagnosticStatus
from ..nav.behavior import BehaviorConfig, BehaviorInput, BehaviorMachine, BehaviorOutput, Mode
from ..nav.scan import ScanData, scan_to_points

STATUS_NAME = "policy/behavior"
REPLAN_DELAY_S = 0.5  # the planner applies a replan request at its first pose this much later (sim time) [s]
_LEVEL = {Mode.FOLLOW: DiagnosticStatus.OK, Mode.GIVE_UP: DiagnosticStatus.ERROR}


def people_value(xy: np.ndarray, radius: np.ndarray) -> str:
    """``x,y,r;…`` [m, 3 decimals] of the humans (the ``people`` diagnostics value)."""
    return ";".join(f"{x:.3f},{y:.3f},{r:.3f}" for (x, y), r in zip(np.asarray(xy).reshape(-1, 2), radius))


def parse_people(value: str) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`people_value`: ((N, 2) positions, (N,) radii); malformed entries are skipped."""
    rows = []
    for part in value.split(";"):
        try:
            x, y, r = (float(v) for v in part.split(","))
        except ValueError:
            continue
        if np.isfinite([x, y, r]).all():
            rows.append((x, y, r))
    a = np.array(rows, dtype=np.float64).reshape(-1, 3)
    return a[:, :2], a[:, 2]


def stamp_value(values: dict[str, str]) -> int:
    """The ``stamp_ns`` value of a ``policy/behavior`` status (0 when absent or malformed)."""
    try:
        return int(values.get("stamp_ns", "0") or 0)
    except ValueError:
        return 0


class BehaviorWiring:
    """The machine plus its bus-side state for the policy node (see module doc).

    Args:
        publish_diag: publishes a DiagnosticArray (the node's diagnostics publisher).
        log: writes one line to the node's log.
        sensor_offset_xy_yaw: base_scan in base_footprint (scan → robot-frame points).
    """

    def __init__(self, publish_diag: Callable[[DiagnosticArray], Any], log: Callable[[str], None],
                 sensor_offset_xy_yaw: tuple[float, float, float], config: BehaviorConfig | None = None) -> None:  # fmt: skip
        self.machine = BehaviorMachine(config)
        self.publish_diag = publish_diag
        self.log = log
        self.sensor_offset = sensor_offset_xy_yaw
        self.loc_health = ""
        self.plan_error = ""

    def on_diagnostics(self, d: DiagnosticArray) -> None:
        """Take the localisation health and the planner error from other nodes' statuses."""
        for st in d.statuses:
            if st.name == "localization":
                self.loc_health = dict(st.values).get("health", self.loc_health)
            elif st.name == "planner":
                self.plan_error = dict(st.values).get("plan_error", self.plan_error)

    def reset(self, why: str) -> None:
        if self.machine.mode is not Mode.FOLLOW or self.machine.transitions:
            self.log(f"behaviour reset ({why}); was {self.machine.status()}")
        self.machine.reset()
        self.plan_error = ""

    def step(self, stamp_ns: int, pose_xy_yaw: np.ndarray, subgoal_xy: np.ndarray, policy_vw: tuple[float, float],
             filtered_v_mps: float, filter_reason: str, humans_xy: np.ndarray, humans_radius: np.ndarray,
             scan: ScanData | None) -> BehaviorOutput:  # fmt: skip
        """One step: feed the machine; log and publish a transition (before the caller sends ``cmd_vel``)."""
        pts = np.zeros((0, 2))
        if scan is not None:
            pts = scan_to_points(scan, (0.0, 0.0, 0.0), self.sensor_offset).points_xy
        inp = BehaviorInput(
            t_s=stamp_ns * 1e-9, pose_xy_yaw=np.asarray(pose_xy_yaw, dtype=np.float64), subgoal_xy=subgoal_xy,
            policy_v_mps=float(policy_vw[0]), policy_w_radps=float(policy_vw[1]), filtered_v_mps=float(filtered_v_mps),
            filter_reason=filter_reason, humans_xy=humans_xy, humans_radius=humans_radius, scan_xy=pts,
            localization_ok=None if not self.loc_health else self.loc_health != "LOST", plan_error=self.plan_error,
        )  # fmt: skip
        out = self.machine.step(inp)
        tr = out.transition
        if tr is not None:
            self.log(f"behaviour {tr}")
            values = (("stamp_ns", str(int(stamp_ns))), ("from", tr.from_mode.name), ("to", tr.to_mode.name),
                      ("why", tr.why), ("replan", out.replan), ("give_up", out.give_up),
                      ("people", people_value(humans_xy, humans_radius) if out.replan else ""))  # fmt: skip
            level = _LEVEL.get(tr.to_mode, DiagnosticStatus.WARN)
            st = DiagnosticStatus(level, STATUS_NAME, str(tr), "mesa-deploy", values)
            self.publish_diag(DiagnosticArray(stamp_ns=int(stamp_ns), statuses=(st,)))
        return out


__all__ = ["REPLAN_DELAY_S", "STATUS_NAME", "BehaviorWiring", "parse_people", "people_value", "stamp_value"]
