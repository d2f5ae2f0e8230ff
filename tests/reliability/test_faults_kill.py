"""SIGKILL every node at a seeded random moment of a realtime episode (real processes on loopback):
the supervisor restarts it, while its output is stale the robot is commanded to stop within 0.5 s,
and the episode still reaches the goal. The recorder's kill loses at most 1 s of the killed file's tail,
``mesa-deploy recover`` makes that file whole (both ROS readers read every message), and the warm
standby recorder takes over with what it held: no sample heard around the kill is missing from both files.

Measured on the listener's clock (see conftest): last sample of the killed node's output → first zero
``cmd_vel``. For the policy itself there is nobody left to publish a stop: the sim's robot-side
watchdog (``robot_side/mesa_cmd_watchdog``, modelled by the sim: no command for 0.3 s of sim time →
zero; the TurtleBot3 firmware alone keeps the last command) stops the robot, checked from
the sim's own episode report. The map node's output is latched (every consumer holds the map), so
its death makes nothing stale: it is only restarted.
"""

from __future__ import annotations

import os
import warnings

import pytest
from rosbags.highlevel import AnyReader

from mesa_deploy.bus.codec import get_codec
from mesa_deploy.bus.mcap_tools import inspect, iter_valid_records
from mesa_deploy.cli import main as cli_main
from mesa_deploy.nodes.stack import EXIT_OK, StackRun
from mesa_deploy.physics.robot import DriveConfig

from .conftest import (
    STOP_BOUND_S,
    STOP_SLACK_S,
    V_MAX_MPS,
    W_MAX_RADPS,
    Killer,
    Listener,
    realtime_config,
    recorder_loss,
    sim_episode_end,
    stamp_at,
    stamps_by_topic,
    stop_gap,
)

with warnings.catch_warnings():
    warnings.simplefilter("ignore", DeprecationWarning)
    from mcap_ros2.reader import read_ros2_messages

pytestmark = [pytest.mark.slow, pytest.mark.timeout(300)]


def run_with_kills(tmp_path, name: str, nodes: list[str], seed: int, scenario):
    run = StackRun(realtime_config(tmp_path, name, scenario, seed=seed), log=lambda s: None)
    with Listener(run.client_settings()) as listener:
        killer = Killer(run, listener, nodes, seed=seed)
        thread = killer.start()
        code = run.run()
        thread.join(5)
    return run, listener, killer, code


def assert_restarted_and_succeeded(run: StackRun, killer: Killer, code: int) -> None:
    assert not killer.error, killer.error
    assert [k.name for k in killer.kills] == killer.names
    for k in killer.kills:
        st = run.sup.nodes[k.name]
        assert st.restarts == 1 and st.exits[0] == -9, (k.name, st.exits)
    # no other node was restarted (the supervisor's hang check hears every node, the standby recorder too)
    others = {n: st.exits for n, st in run.sup.nodes.items() if n not in killer.names and st.restarts}
    assert not others, others
    assert code == EXIT_OK, run.node_status
    (res,) = run.results
    assert res.success and res.collisions == 0, res


def test_killing_each_pipeline_node_stops_the_robot_and_the_episode_completes(
    tmp_path, fault_scenario, report
):
    run, listener, killer, code = run_with_kills(
        tmp_path, "pipe", ["detector", "planner", "localization", "map"], 11, fault_scenario
    )
    assert_restarted_and_succeeded(run, killer, code)
    for k in killer.kills:
        if k.name == "map":  # latched: nothing went stale, the robot kept going
            continue
        g = stop_gap(listener, k)
        report.append(f"kill {k.name} at sim {k.sim_stamp_ns / 1e9:.2f} s: last input → first zero cmd_vel "
                      f"{g.gap_s:.3f} s; stale for {g.fresh_t - g.last_input_t:.2f} s; moving while stale {g.moving_while_stale}")  # fmt: skip
        assert g.gap_s <= STOP_BOUND_S + STOP_SLACK_S, g
        assert g.moving_while_stale == 0, g  # every command while the input was stale was a stop
    report.append(
        f"episode: {run.results[0].time_s:.1f} s, loc error max {run.results[0].loc_error_max_m:.3f} m"
    )


MAX_LOSS_S = 1.0  # the recorder flushes every 0.5 s; a SIGKILL must not cost more than 1 s of data
LOSS_TOPICS = ("scan", "odom", "amcl_pose", "humans", "subgoal", "ground_truth/pose", "clock")


def test_killing_sim_policy_and_recorder_stops_the_robot_loses_under_a_second(
    tmp_path, fault_scenario, report
):
    run, listener, killer, code = run_with_kills(
        tmp_path, "spr", ["sim", "policy", "recorder"], 23, fault_scenario
    )
    assert_restarted_and_succeeded(run, killer, code)
    kills = {k.name: k for k in killer.kills}

    # sim: no scans → the policy's watchdog stops the robot; the episode in progress is run again
    g = stop_gap(listener, kills["sim"])
    report.append(
        f"kill sim: last scan → first zero cmd_vel {g.gap_s:.3f} s; moving while stale {g.moving_while_stale}"
    )
    assert g.gap_s <= STOP_BOUND_S + STOP_SLACK_S and g.moving_while_stale == 0, g
    starts = [e for e in run.episode_events if e["event"] == "start"]
    assert len(starts) == 2  # the killed attempt and the rerun (only the rerun is scored)

    # policy: nobody publishes cmd_vel; the robot-side watchdog (modelled by the sim) stops it (sim time)
    end = sim_episode_end(run)
    assert int(end["cmd_timeout_steps"]) > 0, end  # the timeout did stop a moving command
    assert float(end["cmd_age_max_s"]) <= STOP_BOUND_S, end  # no command drove the robot for longer
    k = kills["policy"]
    cmds = listener.get("cmd_vel")
    last_cmd_t = max(s.t for s in cmds if s.t < k.t + 0.3)
    truth = listener.get("ground_truth/pose")
    t0 = stamp_at(truth, last_cmd_t)
    stopped = [s.stamp_ns for s in truth if s.t > last_cmd_t and abs(s.v) < 0.01 and abs(s.w) < 0.05]
    robot_stop_s = (min(stopped) - t0) / 1e9
    report.append(f"kill policy: last cmd_vel → robot standing (ground truth) {robot_stop_s:.2f} s sim; "
                  f"timeout steps {end['cmd_timeout_steps']}, oldest command applied {end['cmd_age_max_s']} s")  # fmt: skip
    # zero command at most 0.5 s after the last one, then braking at the drive's slew limits; + 0.2 s:
    # the 0.1 s control step and the 0.1 s resolution of mapping a receive time to a sim stamp
    drive = DriveConfig()
    braking_s = max(V_MAX_MPS / drive.max_accel_mps2, W_MAX_RADPS / drive.max_alpha_radps2)
    assert robot_stop_s <= STOP_BOUND_S + braking_s + 0.2, (robot_stop_s, braking_s)

    # recorder: the killed file lacks its footer; recover completes it; ≤ 1 s of what it heard is lost
    # run.recordings: the killed file, then the standby's take-over file; the restarted recorder stays the
    # next standby (its file would exist only had it taken over). Every file but the killed one is closed.
    first, second = run.recordings[:2]
    assert second.name == f"{first.stem}.part2.mcap", run.recordings  # the standby's --out
    assert not inspect(first).complete and all(inspect(p).complete for p in run.recordings[1:]), (
        run.recordings
    )
    fixed = tmp_path / "recovered.mcap"
    assert cli_main(["recover", str(first), str(fixed)]) == 0
    s = inspect(fixed)
    assert s.complete and s.message_count > 0
    with AnyReader([fixed], default_typestore=get_codec().typestore) as reader:
        n_rb = 0
        for con, _t, raw in reader.messages():
            reader.deserialize(raw, con.msgtype)
            n_rb += 1
    n_mc = sum(1 for m in read_ros2_messages(str(fixed)) if m.ros_msg is not None)
    assert n_rb == n_mc == s.message_count
    rec = stamps_by_topic(fixed)
    part2 = stamps_by_topic(second)  # the standby's file: it took over from its held samples
    kill = kills["recorder"]
    report.append(f"load average at the end: {os.getloadavg()[0]:.1f}")
    for topic in LOSS_TOPICS:
        loss = recorder_loss(listener, kill, rec, topic)
        overlap = (max(rec["/" + topic]) - min(part2["/" + topic])) / 1e9
        heard = [s.stamp_ns for s in listener.get(topic) if kill.t - 2.0 < s.t < kill.t + 5.0]
        missing = [x for x in heard if x not in rec["/" + topic] | part2["/" + topic]]
        report.append(f"kill recorder, {topic}: killed file's tail lost {len(loss.lost)} ({loss.lost_s:.2f} s); "
                      f"standby file overlaps it by {overlap:.2f} s; heard around the kill {len(heard)}, "
                      f"in neither file {len(missing)}")  # fmt: skip
        assert loss.tail_only and loss.lost_s <= MAX_LOSS_S, loss
        assert heard and not missing, (topic, len(missing), len(heard))
    assert sum(1 for _ in iter_valid_records(fixed)) > 0
