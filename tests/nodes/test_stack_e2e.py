"""The whole stack as real processes on loopback (short corridor episode, lockstep): goal reached without
collision, every topic recorded and decodable by both ROS readers, same seed → same messages, and a
SIGKILLed node / recorder / sim does not stop the run."""

from __future__ import annotations

import os
import signal
import threading
import time
import warnings
from collections import defaultdict
from pathlib import Path

import pytest
from rosbags.highlevel import AnyReader

from mesa_deploy.bus import ZenohSettings
from mesa_deploy.bus.codec import get_codec
from mesa_deploy.bus.mcap_tools import inspect, iter_valid_records, recover
from mesa_deploy.bus.topics import topic_table
from mesa_deploy.nodes.stack import EXIT_OK, StackConfig, StackRun

with warnings.catch_warnings():
    warnings.simplefilter("ignore", DeprecationWarning)
    from mcap_ros2.reader import read_ros2_messages

pytestmark = [pytest.mark.slow, pytest.mark.timeout(300)]

SCENARIO = Path(__file__).with_name("short_corridor.yaml")
# every topic of the table except those nobody publishes in sim mode (user inputs come from the sim)
EXPECTED_TOPICS = {"/" + n for n in topic_table()}


def stack_config(tmp: Path, name: str, **kw) -> StackConfig:
    return StackConfig(
        map="corridor",
        scenario=str(SCENARIO),
        episodes=1,
        seed=3,
        record=tmp / f"{name}.mcap",
        checkpoint="straight-line",
        run_dir=tmp / name,
        zenoh=ZenohSettings(),
        **kw,
    )


def payloads_by_topic(path: Path) -> dict[str, list[bytes]]:
    """Per topic, the sorted list of payloads (diagnostics excluded: they carry wall-clock stamps)."""
    out: dict[str, list[bytes]] = defaultdict(list)
    channels = {}
    for rec in iter_valid_records(path):
        kind = type(rec).__name__
        if kind == "Channel":
            channels[rec.id] = rec.topic
        elif kind == "Message" and channels[rec.channel_id] != "/diagnostics":
            out[channels[rec.channel_id]].append(bytes(rec.data))
    return {k: sorted(v) for k, v in out.items()}


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("stack")
    runs = []
    for name in ("a", "b"):
        run = StackRun(stack_config(tmp, name), log=lambda s: None)
        code = run.run()
        runs.append((code, run))
    return runs


def test_robot_reaches_the_goal_without_collision(two_runs):
    code, run = two_runs[0]
    assert code == EXIT_OK, run.node_status
    (res,) = run.results
    assert res.success and res.reached_goal and res.collisions == 0
    assert 1.5 < res.path_length_m < 3.0  # 2 m to the goal (minus the 0.25 m tolerance, plus the wiggle)
    assert res.time_s < 20.0
    assert res.loc_error_max_m < 0.2
    assert res.det_tp > 0  # the passing human was detected at least once


def test_every_topic_is_recorded_and_decodes_with_both_readers(two_runs):
    _, run = two_runs[0]
    path = run.recordings[0]
    summary = inspect(path)
    assert summary.complete
    assert set(summary.topics) == EXPECTED_TOPICS
    counts_rb: dict[str, int] = defaultdict(int)
    with AnyReader([path], default_typestore=get_codec().typestore) as reader:
        for con, _t, raw in reader.messages():
            reader.deserialize(raw, con.msgtype)  # raises on any undecodable message
            counts_rb[con.topic] += 1
    counts_mc: dict[str, int] = defaultdict(int)
    for m in read_ros2_messages(str(path)):
        assert m.ros_msg is not None
        counts_mc[m.channel.topic] += 1
    expected = {t: s.count for t, s in summary.topics.items()}
    assert dict(counts_rb) == expected and dict(counts_mc) == expected
    # one scan, odom, pose, humans, sub-goal and command per control step
    n = expected["/scan"]
    assert n > 40
    for t in ("/odom", "/amcl_pose", "/humans", "/subgoal", "/cmd_vel", "/clock", "/ground_truth/pose"):
        assert abs(expected[t] - n) <= 1, (t, expected[t], n)


def test_nodes_froze_their_start_up_objects_and_the_recorder_yields_the_cpu(two_runs):
    """run_node moves what setup allocated to the collector's permanent generation (gc.freeze), so no
    full collection during the run walks the imports and the network; each node reports the count.
    The recorder, off the control path, runs at niceness 10 (it reports the value os.nice returned)."""
    from mesa_deploy.bus.messages import DiagnosticArray, decode

    _, run = two_runs[0]
    channels, values = {}, defaultdict(dict)
    for rec in iter_valid_records(run.recordings[0]):
        kind = type(rec).__name__
        if kind == "Channel":
            channels[rec.id] = rec.topic
        elif kind == "Message" and channels[rec.channel_id] == "/diagnostics":
            for st in decode(DiagnosticArray, bytes(rec.data)).statuses:
                values[st.name].update(dict(st.values))
    frozen = {name: int(v["gc_frozen"]) for name, v in values.items() if "gc_frozen" in v}
    assert {"sim", "localization", "detector", "planner", "policy", "recorder"} <= set(frozen), frozen
    assert min(frozen.values()) > 10_000, frozen  # every node holds at least numpy's and zenoh's objects
    recorders = ("recorder", "recorder_standby")  # the active one and the warm standby (its own node name)
    for name in recorders:
        assert int(values[name]["nice"]) == min(19, os.nice(0) + 10), values[name]  # 19: the cap
    assert all("nice" not in v for name, v in values.items() if name not in recorders)


def test_same_seed_gives_the_same_messages(two_runs):
    (ca, a), (cb, b) = two_runs
    assert ca == cb == EXIT_OK
    pa, pb = payloads_by_topic(a.recordings[0]), payloads_by_topic(b.recordings[0])
    assert pa.keys() == pb.keys()
    for topic in pa:
        common = len(set(pa[topic]) & set(pb[topic]))
        assert pa[topic] == pb[topic], (
            f"{topic}: {len(pa[topic])} vs {len(pb[topic])} messages, {common} alike"
        )
    # the printed metrics too: scored by stamp once the last estimates are in, not in arrival order
    assert a.results == b.results


def test_sigkilled_nodes_recorder_and_sim_do_not_stop_the_run(tmp_path):
    run = StackRun(stack_config(tmp_path, "k"), log=lambda s: None)
    killed: dict[str, int] = {}

    def killer() -> None:
        while run._last_stamp < 3_000_000_000:  # 3 s into the ~8 s episode (sim time, from ground truth)
            time.sleep(0.01)
        for name in ("localization", "recorder"):
            pid = run.sup.pid(name)
            os.kill(pid, signal.SIGKILL)
            killed[name] = pid
        # then the sim itself, once the pipeline has recovered and driven on: its episode is run again
        while run._last_stamp < 6_000_000_000:
            time.sleep(0.01)
        killed["sim"] = run.sup.pid("sim")
        os.kill(killed["sim"], signal.SIGKILL)

    t = threading.Thread(target=killer, daemon=True)
    t.start()
    code = run.run()
    t.join(5)
    assert set(killed) == {"localization", "recorder", "sim"}
    for name in killed:
        assert run.sup.nodes[name].restarts == 1 and run.sup.nodes[name].exits[0] == -9, name
    assert code == EXIT_OK and len(run.results) == 1  # the aborted episode is not scored
    assert run.results[0].success and run.results[0].collisions == 0
    # the killed recorder's file lacks its footer; recover makes it complete; the restarted one wrote a new part
    first, second = run.recordings[:2]
    assert second.name == "k.part2.mcap"
    assert not inspect(first).complete
    fixed = tmp_path / "fixed.mcap"
    recover(first, fixed)
    s = inspect(fixed)
    assert s.complete and s.message_count > 0
    with AnyReader([fixed], default_typestore=get_codec().typestore) as reader:
        assert sum(1 for _ in reader.messages()) == s.message_count
    assert inspect(second).complete


# ------------------------------------------------------------------ localization: pose before the update
def test_localization_predicted_pose_is_the_pre_update_pose_and_the_filter_is_unchanged() -> None:
    """The node publishes amcl_pose before the filter update (Localizer.predicted): on scans without an
    update it equals step()'s pose exactly; on update scans it is the last map→odom ⊕ odometry, the
    correction arrives one scan later; the particle filter evolves identically either way."""
    import numpy as np

    from mesa_deploy.bus.messages import LaserScan, Odometry, Pose, Vec3
    from mesa_deploy.nav.amcl import AmclConfig, ParticleFilter
    from mesa_deploy.nav.map_file import OccupancyMap
    from mesa_deploy.nav.raycast import synthetic_scan
    from mesa_deploy.nodes.convert import pose_to_xy_yaw
    from mesa_deploy.nodes.localization import Localizer

    d = np.zeros((80, 200), np.int8)
    d[:2, :] = d[-2:, :] = d[:, :2] = d[:, -2:] = 100
    d[0:20, 60:64] = d[50:80, 120:124] = d[30:36, 150:160] = 100
    grid = OccupancyMap(data=d, resolution_m=0.05, source="room")
    ref, new = (Localizer(ParticleFilter(grid, AmclConfig(), seed=0)) for _ in range(2))
    for loc in (ref, new):
        loc.set_pose(np.array([2.0, 2.0, 0.0]), np.diag([0.05**2, 0.05**2, 0.02**2]))
    n_upd = n_pred = 0
    for k in range(40):
        stamp = (k + 1) * 100_000_000
        truth = np.array([2.0 + 0.03 * k, 2.0 + 0.005 * k, 0.02 * k])
        s = synthetic_scan(grid, truth, stamp_ns=stamp)
        scan = LaserScan(stamp_ns=stamp, angle_min_rad=0.0, angle_max_rad=(len(s.ranges) - 1) * s.angle_increment_rad,
                         angle_increment_rad=s.angle_increment_rad, range_min_m=s.range_min_m,
                         range_max_m=s.range_max_m, ranges_m=s.ranges)  # fmt: skip
        odom = Odometry(stamp_ns=stamp, pose=Pose.from_xy_yaw(*truth), linear_mps=Vec3(0.3, 0.0, 0.0))
        m2o_before = new.pf.map_to_odom()
        had_estimate = new.pf.estimate is not None
        want = dict(ref.step(scan, odom))
        pending = new.prepare(scan, odom)
        early = dict(new.predicted(pending))
        late = dict(new.finish(pending))
        got = {**early, **late}
        assert set(got) == set(want)
        assert ("particle_cloud" in got) == ("particle_cloud" in late)
        updated = "particle_cloud" in want
        n_upd += updated
        if early:
            n_pred += 1
            assert had_estimate and "amcl_pose" not in late
            from mesa_deploy.se2 import compose

            np.testing.assert_allclose(
                pose_to_xy_yaw(early["amcl_pose"].pose), compose(m2o_before, truth), atol=1e-9
            )
        if not updated or not early:
            g, w = got["amcl_pose"], want["amcl_pose"]
            assert g.pose == w.pose and g.stamp_ns == w.stamp_ns
            np.testing.assert_array_equal(g.covariance, w.covariance)
        np.testing.assert_array_equal(new.pf.particles, ref.pf.particles)
    assert n_upd >= 4 and n_pred == 39  # gated updates every ~0.25 m; all but the first scan answered early
