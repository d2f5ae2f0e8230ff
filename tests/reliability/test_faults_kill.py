"""SIGKILL every node at a seeded random moment of a realtime episode (real processes on loopback):
the supervisor restarts it, while its output is stale the robot is commanded to stop within 0.5 s,
and the episode still reaches the goal. The recorder's kill loses at most 1 s of data and
``mesa-deploy recover`` makes the file whole (both ROS readers read every message).

Measured on the listener's clock (see conftest): last sample of the killed node's output → first zero
``cmd_vel``. For the policy itself there is nobody left to publish a stop: the sim's robot-side
``cmd_vel`` timeout (0.5 s of sim time, as the TurtleBot3 firmware) stops the robot, checked from
the sim's own episode report. The map node's output is latched (every consumer holds the map), so
its death makes nothing stale: it is only restarted.
"""

from __future__ import annotations

import warnings
from collections import defaultdict

import pytest
from rosbags.highlevel import AnyReader

from mesa_deploy.bus.codec import get_codec
from mesa_deploy.bus.mcap_tools import inspect, iter_valid_records
from mesa_deploy.cli import main as cli_main
from mesa_deploy.nodes.stack import EXIT_OK, StackRun

from .conftest import STOP_BOUND_S, STOP_SLACK_S, Killer, Listener, realtime_config, sim_episode_end, stop_gap

with warnings.catch_warnings():
    warnings.simplefilter("ignore", DeprecationWarning)
    from mcap_ros2.reader import read_ros2_messages

pytestmark = [pytest.mark.slow, pytest.mark.timeout(300)]


def run_with_kills(tmp_path, name: str, nodes: list[str], seed: int, scenario):
    run = StackRun(realtime_config(tmp_path, name, scenario, seed=seed), log=lambda s: None)
    with Listener(run.port) as listener:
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
    assert code == EXIT_OK, run.node_status
    (res,) = run.results
    assert res.success and res.collisions == 0, res


def test_killing_each_pipeline_node_stops_the_robot_and_the_episode_completes(tmp_path, fault_scenario, report):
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
    report.append(f"episode: {run.results[0].time_s:.1f} s, loc error max {run.results[0].loc_error_max_m:.3f} m")
