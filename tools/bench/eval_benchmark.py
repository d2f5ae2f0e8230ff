"""Wall time of the benchmark: N episodes x 7 methods x scenarios on a process pool (the target:
500 x 7 x 2 within 20 minutes on 2 cores).

    .venv/bin/python tools/bench/eval_benchmark.py [--episodes 500] [--workers 2] [--scenarios grouped-10,grouped-15]

Methods: mesa, sarl, lstm_rl, cadrl, cam_rl (shipped models when present, else *untrained* fixed-seed
networks, which wander until the time limit more often and so are slower than trained ones), orca,
social_force. Prints, per scenario, the wall time and per method the simulated episode-steps.
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

METHODS = ["mesa", "sarl", "lstm_rl", "cadrl", "cam_rl", "orca", "social_force"]


def cpu_children() -> float:
    """User + system CPU seconds of finished child processes (the pool's workers, once shut down)."""
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def untrained_models(root: Path) -> None:
    import torch

    from mesa_deploy.policy.checkpoint import save_checkpoint
    from mesa_deploy.policy.networks import make_network

    for name in METHODS[:5]:
        torch.manual_seed(0)
        save_checkpoint(root / name / "best.pt", make_network(name, robot_dim=5), policy_name=name, config={})


def main() -> int:
    from mesa_deploy.crowd.scenarios import ScenarioConfig
    from mesa_deploy.evaluate.cli import resolve_methods
    from mesa_deploy.evaluate.methods import DEFAULT_MODELS_DIR
    from mesa_deploy.evaluate.runner import EvalSpec, evaluate

    p = argparse.ArgumentParser()
    p.add_argument("--episodes", type=int, default=500)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--chunk-size", type=int, default=25)
    p.add_argument("--scenarios", default="grouped-10,grouped-15")
    p.add_argument("--models", type=Path, default=DEFAULT_MODELS_DIR)
    args = p.parse_args()
    tmp = None
    models = args.models
    if not all((models / m / "best.pt").is_file() for m in METHODS[:5]):
        tmp = tempfile.TemporaryDirectory()
        models = Path(tmp.name)
        untrained_models(models)
        print(f"no complete set of shipped models in {args.models}: using UNTRAINED fixed-seed networks")
    print(
        f"{args.episodes} episodes x {len(METHODS)} methods, {args.workers} workers, chunks of {args.chunk_size}, "
        f"os.cpu_count() = {os.cpu_count()}, load average {os.getloadavg()[0]:.1f}"
    )
    total = total_cpu = 0.0
    for scen in args.scenarios.split(","):
        specs, _ = resolve_methods(METHODS, scen, models, {})
        spec = EvalSpec(ScenarioConfig(name=scen), tuple(specs), episodes=args.episodes)
        t0 = time.perf_counter()
        c0 = cpu_children()
        r = evaluate(
            spec, backend="process", workers=args.workers, chunk_size=args.chunk_size, progress=False
        )
        wall = time.perf_counter() - t0
        cpu = cpu_children() - c0
        total += wall
        total_cpu += cpu
        print(
            f"{scen}: {wall:.1f} s wall, {cpu:.1f} CPU-s in the workers (/{args.workers} = {cpu / args.workers:.1f} s "
            "on idle cores)"
        )
        for name, cols in r.columns.items():
            print(
                f"  {name:<13} episode-steps {int(cols['steps'].sum()):>7}   SR {cols['success'].mean():.2f}"
            )
    print(
        f"total {total:.1f} s = {total / 60:.1f} min wall; {total_cpu:.1f} CPU-s -> {total_cpu / args.workers / 60:.1f} min "
        f"on {args.workers} idle cores (load average now {os.getloadavg()[0]:.1f})"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
