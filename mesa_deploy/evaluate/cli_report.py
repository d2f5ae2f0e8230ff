"""``mesa-deploy report``: regenerate ``docs/benchmark.md`` and ``docs/figures/*.png``.

For grouped-10, grouped-15 and circle-crossing it reuses the saved results in ``--results`` when they still
match (same seeds, methods, checkpoint contents and result code), otherwise evaluates every method that can run (the
non-learned ones and each learned one with a model in ``--models``) and saves the results; then it renders
the tables (ours beside the published numbers), statistics and figures.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ..crowd.presets import TEST_SEED_BASE
from .cli import add_backend_arguments, command_line, resolve_methods
from .report import REPORT_SCENARIOS, ensure_results, one_episode, write_report


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--episodes", type=int, default=500, help="test episodes per method and scenario")
    p.add_argument("--seed-base", type=int, default=TEST_SEED_BASE, help="first test seed")
    p.add_argument("--scenarios", default=",".join(REPORT_SCENARIOS), help="comma-separated scenarios")
    p.add_argument("--results", type=Path, default=Path("runs/eval"), help="saved results folder")
    p.add_argument("--docs", type=Path, default=Path("docs"), help="where benchmark.md and figures/ go")
    p.add_argument("--rerun", action="store_true", help="evaluate again even when saved results match")
    p.add_argument(
        "--panel-seed", type=int, default=None, help="test seed of the trajectory panel (default: first)"
    )
    add_backend_arguments(p)


def run(args: argparse.Namespace) -> int:
    scenarios = [s.strip() for s in args.scenarios.split(",") if s.strip()]
    backend = {
        "backend": args.backend,
        "workers": args.workers,
        "chunk_size": args.chunk_size,
        "address": args.address,
    }
    results = [
        ensure_results(
            s,
            models=args.models,
            episodes=args.episodes,
            seed_base=args.seed_base,
            results_dir=args.results,
            rerun=args.rerun,
            command=command_line(),
            **backend,
        )
        for s in scenarios
    ]
    panel_scenario = scenarios[0]
    seed = args.seed_base if args.panel_seed is None else args.panel_seed
    specs, _ = resolve_methods(None, panel_scenario, args.models, {})
    panel = one_episode(panel_scenario, seed, specs)
    empty_specs, _ = resolve_methods(None, "empty", args.models, {})  # learned: the grouped-10 models
    empty = one_episode("empty", 0, empty_specs)
    path = write_report(
        results,
        docs=args.docs,
        models=args.models,
        results_dir=args.results,
        command=command_line(),
        panel=panel,
        empty=empty,
        panel_seed=seed,
        panel_scenario=panel_scenario,
    )
    for r in results:
        print(f"{r.name}: {'reused' if r.reused else 'evaluated'} {len(r.columns)} methods")
    print(f"wrote {path} and {args.docs / 'figures'}")
    return 0
