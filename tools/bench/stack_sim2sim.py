"""Sim-to-sim gap: success rate of the full deployment pipeline (pybullet corridor, every node a process,
LiDAR localisation and detection) against the 2D crowd world on a comparable corridor scenario, with the
same policy.

Pipeline: ``sim/corridor.yaml`` (8 m along a 3 m corridor, two-way flows of groups, 0.3–0.8 m/s, humans
seeing the robot as in ``mesa-deploy sim``'s default), lockstep, N episodes. Crowd world: scenario
``corridor`` (5 m wide, walls, groups of 1–3) with the TurtleBot3 world (``tb3_world``, unicycle
0.22 m/s, robot visible to the humans), 8 m from (0, −4) to (0, 4), 10 humans at 0.3–0.8 m/s, radius
0.2–0.28 m, 120 s; perfect perception and the goal itself as the policy's goal. Success = goal reached
without a contact.

    .venv/bin/python tools/bench/stack_sim2sim.py [--episodes 10] [--crowd-episodes 100] [--checkpoint PATH]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from mesa_deploy.crowd.presets import tb3_world
from mesa_deploy.crowd.rollout import rollout
from mesa_deploy.crowd.scenarios import ScenarioConfig, make_episode
from mesa_deploy.crowd.world import COLLISION, SUCCESS, TIMEOUT
from mesa_deploy.nodes.stack import StackConfig, StackRun
from mesa_deploy.policy.stack_policy import load_policy_network
from mesa_deploy.policy.value_policy import ValuePolicy, action_space_for


def crowd_world(checkpoint: str | None, n: int, seed0: int) -> dict[str, float]:
    net, desc = load_policy_network(checkpoint)
    world = tb3_world()
    world = dataclasses.replace(world, robot=dataclasses.replace(world.robot, visible=True))
    scen = ScenarioConfig(
        name="corridor",
        n_humans=10,
        human_radius_m=(0.2, 0.28),
        human_speed_mps=(0.3, 0.8),
        time_limit_s=120.0,
        robot_start=(0.0, -4.0),
        robot_goal=(0.0, 4.0),
        robot_radius_m=0.2,
    )
    eps = [make_episode(scen, seed0 + i) for i in range(n)]
    traj = rollout(world, eps, ValuePolicy(net, action_space_for(world)))
    ok = traj.outcome == SUCCESS
    return {"policy": desc, "n": n, "success": float(ok.mean()), "collision": float((traj.outcome == COLLISION).mean()),
            "timeout": float((traj.outcome == TIMEOUT).mean()),
            "time_s": float(traj.time_s[ok].mean()) if ok.any() else float("nan")}  # fmt: skip


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--crowd-episodes", type=int, default=100)
    p.add_argument("--checkpoint", default=None, help="default mesa-tb3; 'straight-line' needs no network")
    p.add_argument("--seed", type=int, default=1000)
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        cfg = StackConfig(map="corridor", scenario="corridor", episodes=args.episodes, seed=args.seed,
                          checkpoint=args.checkpoint, run_dir=Path(tmp) / "run",
                          extra_args={"sim": ["--humans-see-robot"]})  # fmt: skip
        run = StackRun(cfg, log=print)
        code = run.run()
    res = run.results
    crowd = crowd_world(args.checkpoint, args.crowd_episodes, args.seed)
    succ = [r for r in res if r.success]
    print(f"\npolicy: {crowd['policy']}")
    print(
        f"crowd world  ({crowd['n']} episodes): success {crowd['success']:.1%}, collision {crowd['collision']:.1%}, "
        f"timeout {crowd['timeout']:.1%}, time of successes {crowd['time_s']:.1f} s"
    )
    print(
        f"full pipeline ({len(res)} episodes, exit {code}): success {len(succ) / max(len(res), 1):.1%}, "
        f"reached {np.mean([r.reached_goal for r in res]):.1%}, with contact {np.mean([r.collisions > 0 for r in res]):.1%}, "
        f"time of successes {np.mean([r.time_s for r in succ]) if succ else float('nan'):.1f} s"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
