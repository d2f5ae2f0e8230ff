"""Crowd-world step throughput: env-steps/s and human-steps/s on one core.

For N = 5, 10, 15 humans (grouped-10 scenario with ``n_humans`` overridden) and batch sizes B = 1, 64, 256,
the robot drives straight at its goal at full speed; episodes that finish are reset from a pre-built pool
of initial states (a row copy, timed with the loop) so the batch always stays full. Numba compilation is
excluded (warm-up steps first). Each figure is the median of ``--repeats`` timed runs, measured in this
process's CPU time (``time.process_time``: the development machine is shared, so wall-clock rates swing
with other jobs' load; the wall-clock rate is printed too).

    NUMBA_NUM_THREADS=1 .venv/bin/python tools/bench/crowd_step.py [--quick] [--profile]

``--gym-only`` times just the gymnasium adapter; ``--baseline DIR`` times it side by side with the code in DIR
(e.g. a ``git worktree`` of another commit): one fresh process per timed run, the two versions alternating,
medians and their ratio printed, because the shared machine's speed drifts within minutes.

Reference (measured on the same machine kind): CrowdNav + Python-RVO2, 10 humans: 853 env-steps/s (default build),
2 824 (-O3). Target: >= 40 000 env-steps/s batched and >= 3 000 single at 10 humans.
"""

from __future__ import annotations

import os

for _var in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ[_var] = "1"  # one core, set before numpy/numba load

import argparse
import statistics
import subprocess
import sys
import time

import numpy as np

from mesa_deploy.crowd.scenarios import ScenarioConfig, make_episode
from mesa_deploy.crowd.world import CrowdState, WorldConfig, reset, step


def straight_to_goal(cfg: WorldConfig, state: CrowdState) -> np.ndarray:
    d = state.robot_goal - state.robot_pos
    return d / np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-9)[:, None] * cfg.robot.v_pref_mps


class AutoReset:
    """Replaces finished episodes with fresh ones from a pool of initial states (round robin)."""

    def __init__(self, cfg: WorldConfig, n_humans: int, batch: int, pool_size: int):
        sc = ScenarioConfig("grouped-10", n_humans=n_humans)
        self.pool = reset(cfg, [make_episode(sc, s) for s in range(pool_size)])
        self.next = batch % pool_size
        self.initial = self.pool.take(np.arange(batch) % pool_size)
        self.resets = 0

    def __call__(self, state: CrowdState) -> CrowdState:
        done = np.flatnonzero(state.done)
        if done.size:
            src = (self.next + np.arange(done.size)) % self.pool.batch_size
            self.next = int(src[-1] + 1) % self.pool.batch_size
            for name, value in state.__dict__.items():
                value[done] = getattr(self.pool, name)[src]
            self.resets += done.size
        return state


def measure(cfg: WorldConfig, n_humans: int, batch: int, steps: int, repeats: int) -> dict[str, float]:
    auto = AutoReset(cfg, n_humans, batch, pool_size=max(2 * batch, 64))
    state = auto.initial
    for _ in range(5):  # warm-up: numba compile / cache load, first allocations
        state, _ = step(cfg, state, straight_to_goal(cfg, state))
        state = auto(state)
    cpu_rates, wall_rates, step_rates = [], [], []
    for _ in range(repeats):
        t_step = 0.0
        c0, w0 = time.process_time(), time.perf_counter()
        for _ in range(steps):
            action = straight_to_goal(cfg, state)
            t1 = time.process_time()
            state, _ = step(cfg, state, action)
            t_step += time.process_time() - t1
            state = auto(state)
        cpu_rates.append(batch * steps / (time.process_time() - c0))
        wall_rates.append(batch * steps / (time.perf_counter() - w0))
        step_rates.append(batch * steps / t_step)
    cpu = statistics.median(cpu_rates)
    return {
        "env_steps_s": cpu,
        "human_steps_s": cpu * n_humans,
        "step_only_env_steps_s": statistics.median(step_rates),
        "wall_env_steps_s": statistics.median(wall_rates),
        "resets": auto.resets,
    }


def gym_rate(steps: int) -> float:
    from mesa_deploy.policy.gym_env import CrowdNavEnv

    env = CrowdNavEnv("grouped-10")
    env.reset(seed=0)
    straight = 1 + 4 * 16
    for _ in range(5):
        env.step(straight)
    t0 = time.process_time()
    seed = 1
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(straight)
        if terminated or truncated:
            env.reset(seed=seed)
            seed += 1
    return steps / (time.process_time() - t0)


def vector_rate(num_envs: int, steps: int) -> float:
    """CrowdNavVectorEnv (grouped-10, NEXT_STEP autoreset): env-steps per CPU second, observations included."""
    from mesa_deploy.policy.vector_env import CrowdNavVectorEnv

    env = CrowdNavVectorEnv(num_envs, "grouped-10")
    env.reset(seed=0)
    straight = np.full(num_envs, 1 + 4 * 16, dtype=np.int64)
    for _ in range(5):
        env.step(straight)
    t0 = time.process_time()
    for _ in range(steps):
        env.step(straight)
    return steps * num_envs / (time.process_time() - t0)


def compare_gym(baseline: str, steps: int, repeats: int) -> None:
    """Gym adapter rate of this tree against the package in ``baseline``, one process per run, alternating."""
    here = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    cmd = [sys.executable, os.path.abspath(__file__), "--gym-only", "--repeats", "1"]
    if steps < 3000:
        cmd.append("--quick")
    rates: dict[str, list[float]] = {"baseline": [], "this tree": []}
    for _ in range(max(repeats, 1)):
        for label, root in (("baseline", os.path.abspath(baseline)), ("this tree", here)):
            env = {**os.environ, "PYTHONPATH": root}
            out = subprocess.run(cmd, check=False, env=env, cwd=root, capture_output=True, text=True)
            if out.returncode:
                raise SystemExit(f"error: the {label} run failed:\n{out.stderr}")
            rates[label].append(float(out.stdout.split()[-2].replace(",", "")))
    base, new = statistics.median(rates["baseline"]), statistics.median(rates["this tree"])
    print(
        f"gymnasium CrowdNavEnv (grouped-10, B = 1), {len(rates['baseline'])} alternating runs of {steps} steps"
    )
    for label, values in rates.items():
        print(
            f"  {label:>9}: median {statistics.median(values):6,.0f} env-steps/s  runs {[round(v) for v in values]}"
        )
    ratios = [n / b for n, b in zip(rates["this tree"], rates["baseline"])]
    print(
        f"  ratio this tree / baseline: {new / base:.2f} (medians), per pair {[round(r, 2) for r in ratios]}"
    )


def profile(cfg: WorldConfig, batch: int, steps: int) -> None:
    import cProfile
    import pstats

    auto = AutoReset(cfg, 10, batch, pool_size=max(2 * batch, 64))
    state = auto.initial
    for _ in range(5):
        state, _ = step(cfg, state, straight_to_goal(cfg, state))
    prof = cProfile.Profile()
    prof.enable()
    for _ in range(steps):
        state, _ = step(cfg, state, straight_to_goal(cfg, state))
        state = auto(state)
    prof.disable()
    print(f"\n-- cProfile, N = 10, B = {batch}, {steps} steps (tottime, top 14) --")
    pstats.Stats(prof).sort_stats("tottime").print_stats(14)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer steps (smoke run)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--profile", action="store_true", help="also print cProfile tables for B = 1 and 256")
    ap.add_argument("--gym-only", action="store_true", help="time only the gymnasium adapter (B = 1)")
    ap.add_argument(
        "--baseline", metavar="DIR", help="time the adapter against the package in DIR, alternating"
    )
    args = ap.parse_args()
    gym_steps = 500 if args.quick else 3000
    if args.baseline:
        compare_gym(args.baseline, gym_steps, args.repeats)
        return
    if args.gym_only:
        rates = [gym_rate(gym_steps) for _ in range(args.repeats)]
        print(f"gymnasium CrowdNavEnv (grouped-10, B = 1): {statistics.median(rates):,.0f} env-steps/s")
        return
    cfg = WorldConfig()
    budget = 2_000 if args.quick else 40_000  # env-steps per timed run
    print(
        f"crowd world step, one core (NUMBA_NUM_THREADS={os.environ['NUMBA_NUM_THREADS']}), ORCA humans, "
        f"holonomic robot straight to goal, finished episodes reset from a pool"
    )
    print(
        "rates per second of this process's CPU time (the machine is shared; wall-clock rate in the last column)"
    )
    print(
        f"{'N':>3} {'B':>4} {'env-steps/s':>12} {'human-steps/s':>14} {'step() only':>12} {'wall env-st/s':>14} "
        f"{'resets':>7}"
    )
    for n in (5, 10, 15):
        for batch in (1, 64, 256):
            steps = max(10, budget // batch // (4 if batch == 1 else 1))
            r = measure(cfg, n, batch, steps, args.repeats)
            print(
                f"{n:>3} {batch:>4} {r['env_steps_s']:>12,.0f} {r['human_steps_s']:>14,.0f} "
                f"{r['step_only_env_steps_s']:>12,.0f} {r['wall_env_steps_s']:>14,.0f} {r['resets']:>7}"
            )
    print(
        f"gymnasium CrowdNavEnv (grouped-10, B = 1, incl. observation): "
        f"{gym_rate(gym_steps):,.0f} env-steps/s"
    )
    for num_envs in (16, 256):
        print(
            f"gymnasium CrowdNavVectorEnv (grouped-10, num_envs = {num_envs}, incl. observations): "
            f"{vector_rate(num_envs, max(20, (500 if args.quick else 6000) // num_envs)):,.0f} env-steps/s"
        )
    print(
        "reference: CrowdNav + Python-RVO2 at 10 humans: 853 (default build), 2 824 (-O3) env-steps/s; "
        "target >= 3 000 single, >= 40 000 batched"
    )
    if args.profile:
        profile(cfg, 1, 2000)
        profile(cfg, 256, 40)


if __name__ == "__main__":
    main()
