"""The localization node's logic without the bus: guarded scans and odometry in, pose estimates out.

:class:`Localizer` wraps the particle filter (:class:`~mesa_deploy.nav.amcl.ParticleFilter`) with the input
guards and the episode bookkeeping the node needs: initial poses and episode seeds, a scan guard
(:class:`~mesa_deploy.nav.scan.ScanGuard`) and an odometry guard (:class:`~mesa_deploy.nav.odom_guard.OdomGuard`),
and the split of one scan's work into :meth:`Localizer.prepare` (guard the pair), :meth:`Localizer.predicted`
(the pose before the filter update: the last ``map → odom`` with this odometry) and
:meth:`Localizer.finish` (the gated filter update). Inputs are :class:`~mesa_deploy.nav.scan.ScanData`,
odometry as ``(stamp, (x, y, yaw))`` and people as ``(K, 3)`` arrays; outputs are :class:`LocEstimate`
values that the node turns into ``amcl_pose``, ``tf`` and ``particle_cloud`` records.

Pure numpy; no bus.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from ..se2 import compose
from .amcl import ParticleFilter
from .loc_health import people_xy_r
from .odom_guard import OdomGuard
from .scan import ScanData, ScanGuard

LOC_STREAM = 0x4C4F43  # mixed into the episode seed: the filter's stream differs from the sim's own


def episode_rng_seed(seed: int) -> np.random.SeedSequence:
    """The filter's generator seed for an episode seed (a function of that seed alone)."""
    return np.random.SeedSequence([int(seed) & 0xFFFFFFFF, LOC_STREAM])


@dataclasses.dataclass(frozen=True)
class LocEstimate:
    """One scan's answer: the pose (map frame) with its (3, 3) covariance and ``map → odom`` (the robot's
    own, unguarded odom frame), all at the scan's stamp."""

    stamp_ns: int
    pose_xy_yaw: np.ndarray
    cov3: np.ndarray
    map_to_odom_xy_yaw: np.ndarray


@dataclasses.dataclass
class Pending:
    """One guarded scan + odometry pair between :meth:`Localizer.prepare` and :meth:`Localizer.finish`."""

    stamp_ns: int
    data: ScanData
    good_scan: bool  # passed the scan guard (else: pose from odometry only, no sensor update)
    odom_xy_yaw: np.ndarray  # guarded odometry (3,)
    answered: bool = False  # the pose already went out (Localizer.predicted)


class Localizer:
    """Feed initial poses, scans and odometry; get pose estimates.

    Bad input degrades instead of corrupting the filter: a scan that :class:`ScanGuard` rejects (bad header,
    wrong beam count) gets a pose from odometry alone (no sensor update; the motion is applied at the next
    good scan, as AMCL's gating does); a scan or odometry stamped before the last one is dropped (no
    answer); an odometry jump is absorbed by :class:`OdomGuard` (that step counts as no motion) and the
    estimate's ``map → odom`` keeps the robot's own ``odom`` frame.
    """

    def __init__(self, pf: ParticleFilter) -> None:
        self.pf = pf
        self.initialised = False
        self.initial_cov = np.diag([0.25**2, 0.25**2, 0.2**2])
        self.updates = 0
        self.predictions = 0  # scans answered before the filter update (Localizer.predicted)
        self.scan_guard = ScanGuard()
        self.odom_guard = OdomGuard()
        self.previous_stamp_ns: int | None = (
            None  # last scan the filter processed (its tracks go to the next)
        )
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
        """Localisation health for diagnostics (the keys other nodes read: mesa_deploy.nodes.localization)."""
        pf, last = self.pf, self.pf.monitor.last
        return {"health": pf.health.value, "score": round(last.score, 3), "through": round(last.through, 3),
                "std_xy_m": round(last.std_xy_m, 3), "local_relocalisations": pf.n_local_relocalisations,
                "global_relocalisations": pf.n_relocalisations, "skipped": pf.n_skipped,
                "beams_people": pf.beams_on_people, "beams_unknown": pf.beams_on_unknown,
                "beams_unmapped": pf.beams_unmapped, "coasted": pf.n_coasted,
                "track_resets": pf.recovery.n_track_resets,
                "humans_missing": self.humans_missing}  # fmt: skip

    def global_localise(self) -> None:
        self.pf.global_localise()
        self.initialised = True
        self._reset_guards()

    def counters(self) -> dict[str, int]:
        """Guard counters for diagnostics (``scan_*`` and ``odom_*``)."""
        out = {f"scan_{k}": v for k, v in self.scan_guard.counts.items()}
        out.update({f"odom_{k}": v for k, v in self.odom_guard.counts.items()})
        return out

    def prepare(self, data: ScanData, odom_stamp_ns: int, odom_xy_yaw: np.ndarray) -> Pending | None:
        """Guard one scan + odometry pair; None when it gets no answer (not initialised, stamps back)."""
        if not self.initialised:
            return None
        verdict = self.scan_guard.check(data)
        if verdict == "stamp_backwards":
            return None
        o = self.odom_guard.check(odom_stamp_ns, odom_xy_yaw)
        if o is None:
            return None
        return Pending(int(data.stamp_ns), data, verdict == "", o)

    def predicted(self, pending: Pending) -> LocEstimate | None:
        """The estimate *before* the filter update: the last ``map → odom`` with this odometry.

        That is the pose for every scan that does not pass the update gate anyway; for a scan that does,
        the update's correction reaches the pose one scan later — as with ROS AMCL, whose consumers
        compose the last ``map → odom`` with the newest odometry while the update runs. None while the
        filter has no estimate (until the first, forced update after ``initialpose`` or global
        initialisation): then the caller waits for :meth:`finish`. Marks ``pending`` as answered.
        """
        if self.pf.estimate is None:
            return None
        pending.answered = True
        self.predictions += 1
        return self.estimate(pending)

    def people(self, positions_m: np.ndarray, velocities_mps: np.ndarray | None, radii_m: np.ndarray | None,
               tracks_stamp_ns: int, stamp_ns: int) -> np.ndarray:  # fmt: skip
        """(K, 3) people (x, y, radius) of tracks stamped ``tracks_stamp_ns`` predicted to ``stamp_ns``."""
        return people_xy_r(positions_m, velocities_mps, radii_m, (stamp_ns - tracks_stamp_ns) * 1e-9,
                           self.pf.config.health)  # fmt: skip

    def finish(
        self, pending: Pending, people: np.ndarray | None = None
    ) -> tuple[LocEstimate | None, np.ndarray | None]:
        """Run the (gated) filter update (``people``: (K, 3), their beams not scored). Returns the estimate
        unless :meth:`predicted` already answered, and the (N, 3) particles after an update (else None)."""
        updated = self.pf.update(pending.odom_xy_yaw, pending.data, people) if pending.good_scan else False
        self.previous_stamp_ns = pending.stamp_ns
        self.updates += int(updated)
        est = None if pending.answered else self.estimate(pending)
        return est, (self.pf.particles if updated else None)

    def estimate(self, pending: Pending) -> LocEstimate:
        est = self.pf.estimate
        cov = est.covariance if est is not None else self.initial_cov
        # the filter runs in the guarded odom frame (guard output = offset ⊕ raw odom): map → raw odom
        m2o = compose(self.pf.map_to_odom(), self.odom_guard.offset_xy_yaw)
        return LocEstimate(pending.stamp_ns, self.pf.pose_at(pending.odom_xy_yaw), cov, m2o)
