"""``mesa-deploy eval``: every method on the same seeded test episodes; per-episode CSV + JSON summary.

``mesa-deploy eval --scenario grouped-10 --policies mesa,sarl,lstm_rl,cadrl,cam_rl,orca,social_force
--episodes 500 [--seed-base S] [--out DIR] [--backend process|ray|serial] [--address A] [--workers N]``

Learned methods use ``--checkpoint NAME=FILE`` or the shipped model (:func:`~.methods.default_checkpoint`).
Without ``--policies`` every method that can run is evaluated (learned ones only when a model exists).
"""

from __future__ import annotations

import argparse
import os
import shlex
import sys
from pathlib import Path

from ..crowd.presets import TEST_SEED_BASE
from ..crowd.scenarios import ScenarioConfig
from ..errors import ConfigError
from ..outputs import writable_dir
from .methods import DEFAULT_MODELS_DIR, LEARNED, METHODS, MethodSpec, default_checkpoint, network_of
from .results import save_results, summary_dict
from .runner import EvalSpec, evaluate
from .tables import results_table


def add_backend_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--backend",
        choices=["process", "ray", "serial"],
        default="process",
        help="process pool (default), a Ray cluster, or this process",
    )
    p.add_argument("--address", default=None, help="Ray cluster address (ray backend; default: local Ray)")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="processes / local Ray CPUs")
    p.add_argument("--chunk-size", type=int, default=25, help="episodes per batched rollout (work unit)")
    p.add_argument("--models", type=Path, default=DEFAULT_MODELS_DIR, help="folder of shipped models")
    p.add_argument(
        "--checkpoint",
        action="append",
        default=[],
        metavar="NAME=FILE",
        help="checkpoint for a learned method (repeatable), e.g. mesa=runs/train/x/best.pt",
    )


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--scenario",
        default="grouped-10",
        help="crowd scenario (grouped-10, grouped-15, circle-crossing, ...)",
    )
    p.add_argument(
        "--policies",
        default=None,
        help=f"comma-separated methods from {','.join(METHODS)} (default: all that can run)",
    )
    p.add_argument("--episodes", type=int, default=500, help="test episodes per method")
    p.add_argument("--seed-base", type=int, default=TEST_SEED_BASE, help="first test seed")
    p.add_argument("--out", type=Path, default=None, help="output folder (default runs/eval/<scenario>)")
    add_backend_arguments(p)


def parse_checkpoints(items: list[str]) -> dict[str, str]:
    out = {}
    for item in items:
        name, sep, path = item.partition("=")
        if not sep or not name or not path:
            raise ConfigError(f"--checkpoint {item!r}: expected NAME=FILE")
        network_of(name)
        out[name] = path
    return out


def resolve_methods(
    names: list[str] | None, scenario: str, models: Path, overrides: dict[str, str]
) -> tuple[list[MethodSpec], list[str]]:
    """MethodSpecs for ``names`` (None: every method that can run). Returns (specs, skipped names).

    Raises:
        ConfigError: an explicitly named learned method has no checkpoint.
    """
    explicit = names is not None
    if names is None:
        names = [*LEARNED[:1], "mesa_head", *LEARNED[1:], "orca", "social_force"]
    specs, skipped = [], []
    for name in names:
        net = network_of(name)
        if net is None:
            specs.append(MethodSpec(name))
            continue
        ckpt = overrides.get(name) or overrides.get(net) or default_checkpoint(name, scenario, models)
        if ckpt is None:
            if explicit:
                raise ConfigError(
                    f"method {name!r}: no checkpoint for scenario {scenario!r} in {models} "
                    f"(expected {net}-{scenario}/best.pt or {net}/best.pt); pass --checkpoint {name}=FILE"
                )
            skipped.append(name)
            continue
        specs.append(MethodSpec(name, str(ckpt)))
    return specs, skipped


def command_line() -> str:
    argv = sys.argv[1:]
    return "mesa-deploy " + " ".join(shlex.quote(a) for a in argv)


def run(args: argparse.Namespace) -> int:
    scenario = ScenarioConfig(name=args.scenario)
    names = None if args.policies is None else [n.strip() for n in args.policies.split(",") if n.strip()]
    specs, skipped = resolve_methods(names, args.scenario, args.models, parse_checkpoints(args.checkpoint))
    if skipped:
        print(f"skipped (no model in {args.models}): {', '.join(skipped)}", file=sys.stderr)
    spec = EvalSpec(scenario=scenario, methods=tuple(specs), episodes=args.episodes, seed_base=args.seed_base)
    out = writable_dir(args.out or Path("runs/eval") / args.scenario, "--out")  # before any episode runs
    result = evaluate(
        spec, backend=args.backend, workers=args.workers, chunk_size=args.chunk_size, address=args.address
    )
    save_results(result, out, command_line())
    print(results_table(summary_dict(result)["methods"]))
    print(
        f"{spec.episodes} episodes x {len(specs)} methods in {result.wall_s:.1f} s "
        f"({args.backend}, {args.workers} workers) -> {out}/episodes.csv, summary.json"
    )
    return 0
