"""localization node: AMCL-like particle filter (mesa_deploy.nav.amcl) on ``scan`` + ``odom``.

Subscribes ``map`` (fetched once at start), ``initialpose`` (re-initialises the filter), ``odom``,
``scan``, ``humans`` (the detector's tracks: beams ending on people are not scored) and
``diagnostics`` (the sim's ``sim/episode`` start: the episode seed). For every scan it publishes
``amcl_pose`` (map frame, stamped with the scan's stamp) and the ``map → odom`` transform on ``tf``;
after a filter update (gated by motion, as AMCL) also ``particle_cloud``. Unlike ROS AMCL, which
publishes only after an update, a pose comes for *every* scan (the last ``map → odom`` composed with
the current odometry) so the pipeline has a pose for each control step.

Pairing: ``--lockstep`` joins scan and odom on equal stamps (the sim publishes both per step);
otherwise the odometry is interpolated to the scan's stamp (:func:`odom_at`; a real robot's stamps
never match).

People: the update for scan k uses the tracks stamped with the previous scan k-1 (the detector needs
``amcl_pose`` of k before it can track k), predicted to scan k's time. In ``--lockstep`` the pose of
scan k goes out first and the filter update waits for those tracks (they are published before the
sim's next step, so this cannot dead-lock; if the next scan comes first the update runs without them
and ``humans_missing`` counts it); in real time the newest tracks are used. ``--no-humans`` turns
this off.

Seeds: every episode is a function of its own seed. ``initialpose`` and the sim's ``sim/episode``
status with ``event = start`` carry the same stamp; when both are in, the filter's generator is
restarted from the episode seed (:func:`episode_rng_seed`) and the cloud drawn again at the initial
pose, whichever of the two came first. Without a sim (a robot), ``--seed`` seeds the filter once.

Health, for other nodes (the behaviour layer gives up with ``localisation lost`` on LOST): the node's
diagnostics status ``localization`` (published at once when the health changes, stamped with the
scan, and with the periodic heartbeat) has level OK / WARN / ERROR for health OK / DEGRADED / LOST
and the values ``health`` (``OK``, ``DEGRADED``, ``LOST``), ``score`` (share of scored beams
ending on the map at the estimate), ``through`` (share of beams passing through mapped walls),
``std_xy_m``, ``local_relocalisations``, ``global_relocalisations``, ``skipped`` (updates without a
measurement), ``beams_people`` / ``beams_unknown`` / ``beams_unmapped`` (beams not scored, totals), ``humans_missing``
(see :mod:`mesa_deploy.nav.loc_health`).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from collections import deque
from typing import Any

import numpy as np

from ..bus.messages import (
    DiagnosticArray,
    DiagnosticStatus,
    LaserScan,
    Odometry,
    PoseArray,
    PoseWithCovarianceStamped,
    Quat,
    TFMessage,
    TrackedHumans,
    TransformStamped,
    Vec3,
)
from ..nav.amcl import AmclConfig, ParticleFilter
from ..nav.global_loc import cast_rays
from ..nav.loc_health import Health
from ..nav.localizer import Localizer as LocalizerCore
from ..nav.localizer import LocEstimate, Pending
from ..nav.pose_input import check_pose_input
from ..robot_description import robot_description
from ..se2 import wrap
from .base import StampedNode
from .convert import (
    cov3_from_ros,
    grid_from_record,
    odom_xy_yaw,
    pose_cov_record,
    pose_to_xy_yaw,
    scan_data,
    xy_yaw_to_pose,
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--seed", type=int, default=0, help="particle filter random seed")
    p.add_argument("--max-particles", type=int, default=AmclConfig.max_particles)
    p.add_argument("--min-particles", type=int, default=AmclConfig.min_particles)
    p.add_argument(
        "--initial-pose",
        type=float,
        nargs=3,
        default=None,
        metavar=("X", "Y", "YAW"),
        help="start pose in the map frame (else wait for 'initialpose'; none: global localisation)",
    )
    p.add_argument("--global", dest="global_loc", action="store_true",
                   help="start with global localisation (unknown pose)")  # fmt: skip
    p.add_argument("--no-humans", action="store_true", help="do not reject beams on the detector's tracks")


def particles_to_poses(particles: np.ndarray) -> np.ndarray:
    """(N, 3) (x, y, yaw) → (N, 7) PoseArray rows."""
    n = len(particles)
    out = np.zeros((n, 7))
    out[:, :2] = particles[:, :2]
    out[:, 5] = np.sin(0.5 * particles[:, 2])
    out[:, 6] = np.cos(0.5 * particles[:, 2])
    return out


def odom_at(odoms: list[Odometry], stamp_ns: int) -> Odometry:
    """Odometry at ``stamp_ns`` from a time-ordered buffer: linear interpolation of (x, y, yaw) between
    the two odometries around it; the nearest one outside the buffer's span. (A scan and the odometry
    of a real robot are never stamped alike, and the newest odometry may already be ahead of the scan.)
    """
    stamps = np.array([o.stamp_ns for o in odoms], dtype=np.int64)
    i = int(np.searchsorted(stamps, stamp_ns))
    if i == 0 or i == len(odoms):
        return odoms[0] if i == 0 else odoms[-1]
    a, b = odoms[i - 1], odoms[i]
    f = (stamp_ns - a.stamp_ns) / max(b.stamp_ns - a.stamp_ns, 1)
    pa, pb = odom_xy_yaw(a), odom_xy_yaw(b)
    yaw = pa[2] + f * wrap(pb[2] - pa[2])
    xy = pa[:2] + f * (pb[:2] - pa[:2])
    return dataclasses.replace(a, stamp_ns=stamp_ns, pose=xy_yaw_to_pose(np.array([xy[0], xy[1], yaw])))


class Localizer:
    """:class:`mesa_deploy.nav.localizer.Localizer` on bus records: scans and odometry in, (topic, record)
    pairs out (``amcl_pose``, ``tf`` map → odom, ``particle_cloud`` after an update). Everything else
    (``pf``, ``odom_guard``, ``set_pose``, ``initial_pose``, ``episode_seed``, counters) is the core's."""

    def __init__(self, pf: ParticleFilter) -> None:
        self.core = LocalizerCore(pf)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.core, name)

    def step(self, scan: LaserScan, odom: Odometry) -> list[tuple[str, Any]]:
        """(topic, record) pairs for one scan, the pose after this scan's filter update (if it ran)."""
        pending = self.prepare(scan, odom)
        return [] if pending is None else self.finish(pending)

    def prepare(self, scan: LaserScan, odom: Odometry) -> Pending | None:
        if not self.core.initialised:
            return None
        return self.core.prepare(scan_data(scan), odom.stamp_ns, odom_xy_yaw(odom))

    def predicted(self, pending: Pending) -> list[tuple[str, Any]]:
        """amcl_pose + tf before the filter update (:meth:`LocalizerCore.predicted`; [] without an estimate)."""
        est = self.core.predicted(pending)
        return [] if est is None else pose_records(est)

    def people(self, tracks: TrackedHumans | None, stamp_ns: int) -> np.ndarray | None:
        if tracks is None:
            return None
        return self.core.people(
            tracks.positions_m, tracks.velocities_mps, tracks.radii_m, tracks.stamp_ns, stamp_ns
        )

    def finish(self, pending: Pending, tracks: TrackedHumans | None = None) -> list[tuple[str, Any]]:
        est, particles = self.core.finish(pending, self.people(tracks, pending.stamp_ns))
        out = [] if est is None else pose_records(est)
        if particles is not None:
            out.append(("particle_cloud", PoseArray(pending.stamp_ns, "map", particles_to_poses(particles))))
        return out


def pose_records(est: LocEstimate) -> list[tuple[str, Any]]:
    """``amcl_pose`` and the ``map → odom`` transform of one estimate."""
    m2o = est.map_to_odom_xy_yaw
    tf = TFMessage(
        (TransformStamped(est.stamp_ns, "map", "odom", Vec3(m2o[0], m2o[1], 0.0), Quat.from_yaw(m2o[2])),)
    )
    return [("amcl_pose", pose_cov_record(est.stamp_ns, est.pose_xy_yaw, est.cov3)), ("tf", tf)]


LEVELS = {
    Health.OK: DiagnosticStatus.OK,
    Health.DEGRADED: DiagnosticStatus.WARN,
    Health.LOST: DiagnosticStatus.ERROR,
}


class LocalizationNode(StampedNode):
    name = "localization"
    inputs = ("scan",)  # --lockstep: scan and odom, joined on their equal stamps
    replay_on = ("scan",)
    outputs = ("amcl_pose", "tf", "particle_cloud")
    add_arguments = staticmethod(add_arguments)

    def setup(self) -> None:
        ctx, a = self.ctx, self.args
        self.grid = grid_from_record(ctx.wait_for_map())
        cfg = AmclConfig(min_particles=a.min_particles, max_particles=a.max_particles,
                         sensor_offset_xy_yaw=robot_description(a.robot).scan_xy_yaw)  # fmt: skip
        loc = self.loc = Localizer(ParticleFilter(self.grid, cfg, seed=a.seed))
        # the numba kernels (see-through check, beam endpoints), once, now: a process's first numba call loads
        # numba's typing registries (~130 ms), which would otherwise delay the first scan's answer
        cast_rays(loc.pf.field, np.zeros((1, 3)), np.zeros(1), 0.0)
        loc.pf.field.warm()
        if a.initial_pose is not None:
            loc.set_pose(np.array(a.initial_pose), loc.initial_cov)
        elif a.global_loc:
            loc.global_localise()
        if self.lockstep:
            self.inputs = ("scan", "odom")
        self.newest_ns: int | None = None  # newest scan stamp handled (initialpose plausibility)
        self.odoms: deque[Odometry] = deque(maxlen=64)
        self.humans: dict[int, TrackedHumans] = {}  # the detector's tracks by stamp (newest few)
        self.waiting: list[
            Pending
        ] = []  # lockstep: a predicted scan whose update waits for the previous tracks
        self.subscribe("initialpose", self.on_initialpose)
        self.subscribe("diagnostics", self.on_diagnostics)
        self.subscribe("humans", self.on_humans, stamped=True)
        if not self.lockstep:
            self.subscribe("odom", self.odoms.append, stamped=True)
        if not loc.initialised:
            ctx.health.warn("waiting for initialpose")

    def publish_all(self, records: list[tuple[str, Any]]) -> list:
        return [self.send(self.pub[topic].publish, rec) for topic, rec in records]

    def report(self, stamp_ns: int | None) -> None:
        ctx, loc = self.ctx, self.loc
        est = loc.pf.estimate
        before = ctx.health.values.get("health")
        ctx.health.values.update(updates=loc.updates, predicted=loc.predictions, particles=len(loc.pf.particles),
                                 clusters=est.n_clusters if est is not None else 0, **self.counters(),
                                 **loc.counters(), **loc.health_values())  # fmt: skip
        if not loc.initialised:
            ctx.health.warn("waiting for initialpose")
            return
        h = loc.pf.health
        ctx.health.set(LEVELS[h], "tracking" if h == Health.OK else f"localisation {h.value.lower()}")
        if stamp_ns is not None and before is not None and before != h.value:
            ctx.publish_diagnostics(stamp_ns)  # a change of health goes out at once

    def run_update(self, pending: Pending, tracks: TrackedHumans | None) -> None:
        self.publish_all(self.loc.finish(pending, tracks))
        self.report(pending.stamp_ns)

    def newest_tracks(self, stamp_ns: int) -> TrackedHumans | None:
        older = [s for s in self.humans if s <= stamp_ns]
        return self.humans[max(older)] if older and not self.args.no_humans else None

    def flush(self) -> None:
        """Run a waiting update now (its tracks did not come before the next scan)."""
        while self.waiting:
            pending = self.waiting.pop(0)
            self.loc.core.humans_missing += 1
            self.run_update(pending, None)

    def on_inputs(self, got: dict, stamp_ns: int) -> list | None:
        a, loc = self.args, self.loc
        scan: LaserScan = got["scan"]
        if self.lockstep:
            odom = got["odom"]
        elif self.odoms:
            odom = odom_at(list(self.odoms), scan.stamp_ns)
        else:
            return None
        self.flush()
        answers = []
        pending = loc.prepare(scan, odom)
        if pending is not None:
            # the pose goes out before the filter update (Localizer.predicted), so the detector,
            # planner and policy work while the particle filter runs
            answers += self.publish_all(loc.predicted(pending))
            need = loc.previous_stamp_ns
            if not pending.answered or a.no_humans or need is None:
                answers += self.publish_all(loc.finish(pending))
            elif not self.lockstep:
                answers += self.publish_all(loc.finish(pending, self.newest_tracks(pending.stamp_ns)))
            elif need in self.humans:
                answers += self.publish_all(loc.finish(pending, self.humans[need]))
            else:
                self.waiting.append(pending)
        return answers

    def health_values(self) -> dict:
        self.report(self.gate.cache.stamp_ns if self.gate is not None else None)
        return {}

    def on_humans(self, rec: TrackedHumans) -> None:
        if self.args.no_humans:
            return
        self.humans[rec.stamp_ns] = rec
        for s in sorted(self.humans)[:-8]:
            del self.humans[s]
        if self.waiting and self.loc.previous_stamp_ns == rec.stamp_ns:
            self.run_update(self.waiting.pop(0), rec)

    def on_initialpose(self, p: PoseWithCovarianceStamped) -> None:
        answered = self.gate.cache.stamp_ns if self.gate is not None else None
        self.newest_ns = max(self.newest_ns or 0, answered or 0) or None
        why = check_pose_input("initialpose", p.stamp_ns, p.frame_id, *pose_to_xy_yaw(p.pose), self.newest_ns,
                               self.grid)  # fmt: skip
        if why:  # refused (mesa_deploy.nav.pose_input): counted, said, not applied
            self.ctx.health.values["refused/initialpose"] = (
                self.ctx.health.values.get("refused/initialpose", 0) + 1
            )
            self.ctx.log(f"refused {why}")
            return
        self.waiting.clear()
        self.loc.initial_pose(p.stamp_ns, pose_to_xy_yaw(p.pose), cov3_from_ros(p.covariance))
        self.reset_inputs()
        self.report(None)

    def on_diagnostics(self, d: DiagnosticArray) -> None:
        for st in d.statuses:
            if st.name == "sim/episode":
                v = dict(st.values)
                if v.get("event") == "start" and "seed" in v:
                    self.loc.episode_seed(d.stamp_ns, int(v["seed"]))


setup, main = LocalizationNode.start, LocalizationNode.main  # the node-module contract (nodes/runtime.py)


if __name__ == "__main__":
    sys.exit(main())
