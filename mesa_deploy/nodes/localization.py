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
from ..nav.loc_health import Health, people_xy_r
from ..nav.pose_input import check_pose_input
from ..nav.scan import ScanGuard
from ..robot_description import robot_description
from ..se2 import compose, wrap
from .convert import (
    OdomGuard,
    cov3_from_ros,
    grid_from_record,
    odom_xy_yaw,
    pose_cov_record,
    pose_to_xy_yaw,
    scan_data,
    xy_yaw_to_pose,
)
from .runtime import NodeContext, run_node
from .sync import AnswerCache, StampJoin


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


LOC_STREAM = 0x4C4F43  # mixed into the episode seed: the filter's stream differs from the sim's own


def episode_rng_seed(seed: int) -> np.random.SeedSequence:
    """The filter's generator seed for an episode seed (a function of that seed alone)."""
    return np.random.SeedSequence([int(seed) & 0xFFFFFFFF, LOC_STREAM])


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
    """Node logic (no bus): feed initial poses, scans and odometry; get records to publish.

    Bad input degrades instead of corrupting the filter: a scan that :class:`~mesa_deploy.nav.scan.ScanGuard`
    rejects (bad header, wrong beam count) gets a pose from odometry alone (no sensor update; the motion
    is applied at the next good scan, as AMCL's gating does); a scan or odometry stamped before the last
    one is dropped (no answer); an odometry jump is absorbed by :class:`~.convert.OdomGuard` (that step
    counts as no motion) and the published ``map → odom`` keeps the robot's own ``odom`` frame.
    """

    def __init__(self, pf: ParticleFilter) -> None:
        self.pf = pf
        self.initialised = False
        self.initial_cov = np.diag([0.25**2, 0.25**2, 0.2**2])
        self.updates = 0
        self.predictions = 0  # scans answered before the filter update (Localizer.predicted)
        self.scan_guard = ScanGuard()
        self.odom_guard = OdomGuard()
        self.previous_stamp_ns: int | None = None  # last scan the filter processed (its tracks go to the next)
        self.humans_missing = 0  # lockstep updates run without the previous scan's tracks
        self._init: tuple[int, np.ndarray, np.ndarray] | None = None  # last initialpose (stamp, pose, cov)
        self._seeds: dict[int, int] = {}  # episode seed by the stamp of its start

    def _reset_guards(self) -> None:
        self.scan_guard.reset()
        self.odom_guard.reset()

    def set_pose(self, xy_yaw: np.ndarray, cov3: np.ndarray) -> None:
        self.pf.set_pose(xy_yaw, cov3)
        self.initial_cov = np.asarray(cov3, dtype=np.float64)
        self.initialised = True
        self.previous_stamp_ns = None
        self._reset_guards()

    def initial_pose(self, stamp_ns: int, xy_yaw: np.ndarray, cov3: np.ndarray) -> None:
        """``initialpose``: re-initialise; with the episode seed of the same stamp known, from that seed."""
        self._init = (int(stamp_ns), np.asarray(xy_yaw, dtype=np.float64), np.asarray(cov3, dtype=np.float64))
        if int(stamp_ns) in self._seeds:
            self.pf.reseed(episode_rng_seed(self._seeds[int(stamp_ns)]))
        self.set_pose(self._init[1], self._init[2])

    def episode_seed(self, stamp_ns: int, seed: int) -> None:
        """The sim's episode start (stamp, seed): if its ``initialpose`` already came, draw the cloud
        again from the episode seed (the episode's first scan comes after both)."""
        self._seeds = {k: v for k, v in self._seeds.items() if k >= int(stamp_ns)}
        self._seeds[int(stamp_ns)] = int(seed)
        if self._init is not None and self._init[0] == int(stamp_ns):
            self.pf.reseed(episode_rng_seed(seed))
            self.set_pose(self._init[1], self._init[2])

    def health_values(self) -> dict[str, Any]:
        """Localisation health for diagnostics (node docstring: the keys other nodes read)."""
        pf, last = self.pf, self.pf.monitor.last
        return {"health": pf.health.value, "score": round(last.score, 3), "through": round(last.through, 3),
                "std_xy_m": round(last.std_xy_m, 3), "local_relocalisations": pf.n_local_relocalisations,
                "global_relocalisations": pf.n_relocalisations, "skipped": pf.n_skipped,
                "beams_people": pf.beams_on_people, "beams_unknown": pf.beams_on_unknown,
                "beams_unmapped": pf.beams_unmapped,
                "humans_missing": self.humans_missing}

    def global_localise(self) -> None:
        self.pf.global_localise()
        self.initialised = True
        self._reset_guards()

    def counters(self) -> dict[str, int]:
        """Guard counters for diagnostics (``scan_*`` and ``odom_*``)."""
        out = {f"scan_{k}": v for k, v in self.scan_guard.counts.items()}
        out.update({f"odom_{k}": v for k, v in self.odom_guard.counts.items()})
        return out

    def step(self, scan: LaserScan, odom: Odometry) -> list[tuple[str, Any]]:
        """(topic, record) pairs for one scan: amcl_pose, tf (map→odom), particle_cloud after an update.

        The pose is the one after this scan's filter update (if the update ran). The node itself uses
        :meth:`prepare` / :meth:`predicted` / :meth:`finish` to publish the pose before the update.
        """
        pending = self.prepare(scan, odom)
        return [] if pending is None else self.finish(pending)

    def prepare(self, scan: LaserScan, odom: Odometry) -> _Pending | None:
        """Guard one scan + odometry pair; None when it gets no answer (not initialised, stamps back)."""
        if not self.initialised:
            return None
        data = scan_data(scan)
        verdict = self.scan_guard.check(data)
        if verdict == "stamp_backwards":
            return None
        o = self.odom_guard.check(odom.stamp_ns, odom_xy_yaw(odom))
        if o is None:
            return None
        return _Pending(scan.stamp_ns, data, verdict == "", o)

    def predicted(self, pending: _Pending) -> list[tuple[str, Any]]:
        """amcl_pose + tf *before* the filter update: the last ``map → odom`` with this odometry.

        That is the pose published for every scan that does not pass the update gate anyway; for a
        scan that does, the update's correction reaches the pose one scan later — as with ROS AMCL,
        whose consumers compose the last ``map → odom`` with the newest odometry while the update runs.
        Empty (no prediction) while the filter has no estimate (until the first, forced update after
        ``initialpose`` or global initialisation): then the caller waits for :meth:`finish`. Marks
        ``pending`` as answered.
        """
        if self.pf.estimate is None:
            return []
        pending.answered = True
        self.predictions += 1
        return self._pose_records(pending)

    def people(self, tracks: TrackedHumans | None, stamp_ns: int) -> np.ndarray | None:
        """(K, 3) people (x, y, radius) of ``tracks`` predicted to ``stamp_ns`` (None without tracks)."""
        if tracks is None:
            return None
        return people_xy_r(tracks.positions_m, tracks.velocities_mps, tracks.radii_m,
                           (stamp_ns - tracks.stamp_ns) * 1e-9, self.pf.config.health)

    def finish(self, pending: _Pending, tracks: TrackedHumans | None = None) -> list[tuple[str, Any]]:
        """Run the (gated) filter update (``tracks``: the detector's people, their beams not scored);
        amcl_pose + tf unless :meth:`predicted` already answered, and particle_cloud after an update."""
        people = self.people(tracks, pending.stamp_ns)
        updated = self.pf.update(pending.odom_xy_yaw, pending.data, people) if pending.good_scan else False
        self.previous_stamp_ns = pending.stamp_ns
        self.updates += int(updated)
        out = [] if pending.answered else self._pose_records(pending)
        if updated:
            out.append(("particle_cloud", PoseArray(pending.stamp_ns, "map", particles_to_poses(self.pf.particles))))
        return out

    def _pose_records(self, pending: _Pending) -> list[tuple[str, Any]]:
        est = self.pf.estimate
        cov = est.covariance if est is not None else self.initial_cov
        pose = self.pf.pose_at(pending.odom_xy_yaw)
        stamp = pending.stamp_ns
        # the filter runs in the guarded odom frame (guard output = offset ⊕ raw odom): map → raw odom
        m2o = compose(self.pf.map_to_odom(), self.odom_guard.offset_xy_yaw)
        tf = TFMessage(
            (TransformStamped(stamp, "map", "odom", Vec3(m2o[0], m2o[1], 0.0), Quat.from_yaw(m2o[2])),)
        )
        return [("amcl_pose", pose_cov_record(stamp, pose, cov)), ("tf", tf)]


@dataclasses.dataclass
class _Pending:
    """One guarded scan + odometry pair between :meth:`Localizer.prepare` and :meth:`Localizer.finish`."""

    stamp_ns: int
    data: Any  # ScanData
    good_scan: bool  # passed the scan guard (else: pose from odometry only, no sensor update)
    odom_xy_yaw: np.ndarray  # guarded odometry (3,)
    answered: bool = False  # amcl_pose + tf already published by Localizer.predicted


def setup(ctx: NodeContext) -> None:
    a = ctx.args
    grid = grid_from_record(ctx.wait_for_map())
    cfg = AmclConfig(min_particles=a.min_particles, max_particles=a.max_particles,
                     sensor_offset_xy_yaw=robot_description(a.robot).scan_xy_yaw)
    loc = Localizer(ParticleFilter(grid, cfg, seed=a.seed))
    # the numba kernels (see-through check, beam endpoints), once, now: a process's first numba call loads
    # numba's typing registries (~130 ms), which would otherwise delay the first scan's answer
    cast_rays(loc.pf.field, np.zeros((1, 3)), np.zeros(1), 0.0)
    loc.pf.field.warm()
    if a.initial_pose is not None:
        loc.set_pose(np.array(a.initial_pose), loc.initial_cov)
    elif a.global_loc:
        loc.global_localise()
    pubs = {name: ctx.bus.publisher(name) for name in ("amcl_pose", "tf", "particle_cloud")}
    join = StampJoin(("scan", "odom"))
    cache = AnswerCache()
    newest: dict[str, int | None] = {"ns": None}  # newest scan stamp handled (initialpose plausibility)
    odoms: deque[Odometry] = deque(maxlen=64)
    humans: dict[int, TrackedHumans] = {}  # the detector's tracks by stamp (newest few)
    waiting: list[_Pending] = []  # lockstep: a predicted scan whose update waits for the previous tracks
    levels = {Health.OK: DiagnosticStatus.OK, Health.DEGRADED: DiagnosticStatus.WARN,
              Health.LOST: DiagnosticStatus.ERROR}

    def report(stamp_ns: int | None) -> None:
        est = loc.pf.estimate
        before = ctx.health.values.get("health")
        ctx.health.values.update(updates=loc.updates, predicted=loc.predictions, particles=len(loc.pf.particles),
                                 replays=cache.replays,
                                 clusters=est.n_clusters if est is not None else 0, **loc.counters(),
                                 **loc.health_values())  # fmt: skip
        if not loc.initialised:
            ctx.health.warn("waiting for initialpose")
            return
        h = loc.pf.health
        ctx.health.set(levels[h], "tracking" if h == Health.OK else f"localisation {h.value.lower()}")
        if stamp_ns is not None and before is not None and before != h.value:
            ctx.publish_diagnostics(stamp_ns)  # a change of health goes out at once

    def run_update(pending: _Pending, tracks: TrackedHumans | None) -> None:
        for topic, rec in loc.finish(pending, tracks):
            pubs[topic].publish(rec)
        report(pending.stamp_ns)

    def newest_tracks(stamp_ns: int) -> TrackedHumans | None:
        older = [s for s in humans if s <= stamp_ns]
        return humans[max(older)] if older and not a.no_humans else None

    def flush() -> None:
        """Run a waiting update now (its tracks did not come before the next scan)."""
        while waiting:
            pending = waiting.pop(0)
            loc.humans_missing += 1
            run_update(pending, None)

    def process(scan: LaserScan, odom: Odometry) -> None:
        flush()
        answers = []
        pending = loc.prepare(scan, odom)
        if pending is not None:
            # the pose goes out before the filter update (Localizer.predicted), so the detector,
            # planner and policy work while the particle filter runs
            for topic, rec in loc.predicted(pending):
                answers.append((pubs[topic].publish, pubs[topic].publish(rec)))
            need = loc.previous_stamp_ns
            if not pending.answered or a.no_humans or need is None:
                answers += [(pubs[t].publish, pubs[t].publish(r)) for t, r in loc.finish(pending)]
            elif not a.lockstep:
                answers += [(pubs[t].publish, pubs[t].publish(r))
                            for t, r in loc.finish(pending, newest_tracks(pending.stamp_ns))]
            elif need in humans:
                answers += [(pubs[t].publish, pubs[t].publish(r)) for t, r in loc.finish(pending, humans[need])]
            else:
                waiting.append(pending)
        cache.remember(scan.stamp_ns, answers)
        report(scan.stamp_ns)

    def on_scan(scan: LaserScan) -> None:
        state = cache.check(scan.stamp_ns)
        if state == "repeat":
            cache.replay()
        if state != "new":
            return
        if a.lockstep:
            got = join.add("scan", scan.stamp_ns, scan)
            if got:
                process(got["scan"], got["odom"])
        elif odoms:
            process(scan, odom_at(list(odoms), scan.stamp_ns))

    def on_odom(odom: Odometry) -> None:
        odoms.append(odom)
        if a.lockstep and cache.check(odom.stamp_ns) == "new":
            got = join.add("odom", odom.stamp_ns, odom)
            if got:
                process(got["scan"], got["odom"])

    def on_humans(rec: TrackedHumans) -> None:
        if a.no_humans:
            return
        humans[rec.stamp_ns] = rec
        for s in sorted(humans)[:-8]:
            del humans[s]
        if waiting and waiting[0] is not None and loc.previous_stamp_ns == rec.stamp_ns:
            run_update(waiting.pop(0), rec)

    def on_initialpose(p: PoseWithCovarianceStamped) -> None:
        newest["ns"] = max(newest["ns"] or 0, cache.stamp_ns or 0) or None
        why = check_pose_input("initialpose", p.stamp_ns, p.frame_id, *pose_to_xy_yaw(p.pose), newest["ns"], grid)
        if why:  # refused (mesa_deploy.nav.pose_input): counted, said, not applied
            ctx.health.values["refused/initialpose"] = ctx.health.values.get("refused/initialpose", 0) + 1
            ctx.log(f"refused {why}")
            return
        waiting.clear()
        loc.initial_pose(p.stamp_ns, pose_to_xy_yaw(p.pose), cov3_from_ros(p.covariance))
        join.reset()
        cache.reset()
        report(None)

    def on_diagnostics(d: DiagnosticArray) -> None:
        for st in d.statuses:
            if st.name == "sim/episode":
                v = dict(st.values)
                if v.get("event") == "start" and "seed" in v:
                    loc.episode_seed(d.stamp_ns, int(v["seed"]))

    ctx.subscribe("initialpose", on_initialpose)
    ctx.subscribe("diagnostics", on_diagnostics)
    ctx.subscribe("humans", on_humans)
    ctx.subscribe("odom", on_odom)
    ctx.subscribe("scan", on_scan)
    if not loc.initialised:
        ctx.health.warn("waiting for initialpose")


def main(argv: list[str] | None = None) -> int:
    return run_node("localization", argv, add_arguments, setup)


if __name__ == "__main__":
    sys.exit(main())
