"""The whole stack through the office (rooms, 0.8 m doors with people walking through them, a 90° turn
behind each door): 2 lockstep episodes as ``mesa-deploy sim --map office --episodes 2 --seed 1000``
runs them must both reach the goal without contact, and every node's log says what it did."""

from __future__ import annotations

import argparse

import pytest

from mesa_deploy.nodes.cli_sim import add_arguments, config_from_args
from mesa_deploy.nodes.stack import EXIT_OK, StackRun

pytestmark = [pytest.mark.slow, pytest.mark.timeout(600)]


def test_two_office_episodes_succeed_and_every_node_logs(tmp_path):
    p = argparse.ArgumentParser()
    add_arguments(p)
    args = p.parse_args(["--map", "office", "--episodes", "2", "--seed", "1000", "--no-record",
                         "--run-dir", str(tmp_path / "run")])  # fmt: skip
    lines: list[str] = []
    run = StackRun(config_from_args(args), log=lines.append)
    code = run.run()
    summary = "\n".join(lines)
    assert len(run.results) == 2, summary
    for r in run.results:
        assert r.success, f"episode {r.episode} (seed {r.seed}) {r.outcome}: {r.reason}\n{summary}"
        assert r.collisions == 0
    assert code == EXIT_OK, summary
    for node in ("map", "localization", "detector", "planner", "policy", "sim"):
        log = (tmp_path / "run" / "logs" / f"{node}.log").read_text()
        assert f"{node}: starting" in log and "set up in" in log, (node, log[:500])
        assert "stopping:" in log, (node, log[-500:])
    policy_log = (tmp_path / "run" / "logs" / "policy.log").read_text()
    assert "first 'scan' received" in policy_log
    assert len(policy_log.splitlines()) < 400  # events, not a line per control step
