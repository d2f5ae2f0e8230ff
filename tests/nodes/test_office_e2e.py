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


def test_a_give_up_ends_the_episode_with_its_reason(tmp_path):
    """Real processes, short corridor: a progress checker that cannot be satisfied (3 m in 2 s) and no
    recovery allowed → the policy node's behaviour gives up, the sim ends the episode ('aborted') at
    once, and the summary prints the reason."""
    from pathlib import Path

    from mesa_deploy.nodes.stack import EXIT_EPISODE_FAILED, StackConfig

    scenario = Path(__file__).with_name("short_corridor.yaml")
    extra = {
        "policy": [
            "--movement-time-allowance",
            "2",
            "--required-movement-radius",
            "3",
            "--max-recoveries",
            "0",
        ]
    }
    lines: list[str] = []
    run = StackRun(StackConfig(map="corridor", scenario=str(scenario), episodes=1, seed=3, record=None,
                               checkpoint="straight-line", run_dir=tmp_path / "run", extra_args=extra),
                   log=lines.append)  # fmt: skip
    code = run.run()
    summary = "\n".join(lines)
    assert code == EXIT_EPISODE_FAILED, summary
    (r,) = run.results
    assert r.outcome == "aborted" and r.time_s == pytest.approx(2.0, abs=0.25), summary
    assert r.reason.startswith("gave up: no progress: moved < 3 m in 2 s"), r.reason
    assert "failure: episode 0 (seed 3) aborted: gave up: no progress" in summary
    log = (tmp_path / "run" / "logs" / "policy.log").read_text()
    assert "behaviour t=2.0 s FOLLOW -> GIVE_UP: no progress" in log
