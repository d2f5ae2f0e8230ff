"""Benchmark: two code trees' stack figures compared in alternating runs, with a sign test.

This 2-core VM's speed drifts by 15–25 % within minutes (one code version's CPU per step went from
9.7 to 17.8 ms within an hour), more than most changes move the stack, so
"before" and "after" measured one after the other say little. This runs ``stack_rtf.py`` of tree A
and of tree B in turns (A B, B A, A B, ...: each side goes first equally often), each tree's own script
and code (``cwd`` and ``PYTHONPATH`` = the tree, inherited by every node), and prints per run the real-time factor, the
per-episode p50 / p99 scan → ``cmd_vel`` latency and (where both trees' scripts print it) the CPU time of
all processes per control step, then per side the averages and, over the pairs,
how often B was lower than A with the one-sided sign-test p-value (the chance of at least that many
wins if B were no better). With the CPU figure it also compares each run's p99 divided by its CPU per
step: the VM's drift moves both together (p99 ≈ 0.96 × CPU ms per step, docs/stack.md), so the ratio
shows a change that shortens the chain without saving CPU (A/A runs: 0.97 ± 0.04).

    .venv/bin/python tools/bench/stack_ab.py A_TREE B_TREE [--pairs 6] [--mode lockstep] [--record] [--warmup 1]
        [--env-a KEY=VALUE ...] [--env-b KEY=VALUE ...] [--json runs.jsonl]

A tree is any directory with this repository's layout, e.g. ``git worktree add /tmp/base HEAD~3``.
The same tree twice with ``--env-b`` compares a runtime setting instead of code, e.g.
``stack_ab.py . . --env-b 'ZENOH_RUNTIME=(rx: (worker_threads: 1))'`` (every node inherits the
environment). ``--json`` appends one line per timed run (side, tree, environment, figures), which
``tools/bench/stack_speed_plot.py`` draws.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np


def run_once(tree: Path, args: argparse.Namespace, extra_env: dict[str, str] | None = None) -> dict:
    """One run of ``tree``'s own ``stack_rtf.py`` (its code throughout: the launcher and every node)
    with ``extra_env`` added to the environment; the figures parsed from its output (the lines every
    version of the script prints)."""
    cmd = [sys.executable, "tools/bench/stack_rtf.py", "--episodes", str(args.episodes), "--mode", args.mode]
    cmd += ["--record"] if args.record else []
    env = {**os.environ, **(extra_env or {}), "PYTHONPATH": str(tree)}
    proc = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True, timeout=1800, check=False)
    rtf = re.search(r"real-time factor ([0-9.]+)x", proc.stdout)
    lat = re.search(r"latency per episode: p50 \[([^]]*)\] ms, p99 \[([^]]*)\] ms", proc.stdout)
    if not (rtf and lat):
        raise SystemExit(
            f"{tree}: no figures from stack_rtf.py (exit {proc.returncode}):\n{proc.stderr[-2000:]}"
        )
    load = re.search(r"load average ([0-9.]+)", proc.stdout)
    cpu = re.search(r"per control step \([^)]*\) \[ms\]: total ([0-9.]+)", proc.stdout)  # newer scripts only
    return {"exit_code": proc.returncode, "rtf": float(rtf.group(1)),
            "cpu_ms_per_step": float(cpu.group(1)) if cpu else None,
            "latency_p50_ms": [float(x) for x in lat.group(1).split(",")],
            "latency_p99_ms": [float(x) for x in lat.group(2).split(",")],
            "load_average": float(load.group(1)) if load else float("nan")}  # fmt: skip


def parse_env(items: list[str], flag: str) -> dict[str, str]:
    """``["KEY=VALUE", ...]`` → dict; SystemExit naming the flag and the item if one has no ``=``."""
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise SystemExit(f"{flag}: expected KEY=VALUE, got {item!r}")
        out[key] = value
    return out


def sign_test_p(wins: int, n: int) -> float:
    """P(at least ``wins`` of ``n`` fair coin flips): the one-sided sign test."""
    return sum(math.comb(n, k) for k in range(wins, n + 1)) / 2**n


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("a", type=Path, nargs="?", help="tree A (e.g. the base)")
    p.add_argument("b", type=Path, nargs="?", help="tree B (e.g. the change)")
    p.add_argument("--pairs", type=int, default=6)
    p.add_argument("--episodes", type=int, default=2)
    p.add_argument("--mode", choices=("lockstep", "pipelined", "realtime"), default="lockstep")
    p.add_argument("--record", action="store_true", help="run the recorder too")
    p.add_argument(
        "--warmup",
        type=int,
        default=1,
        help="untimed runs per tree first (a fresh tree compiles its numba kernels in its first run)",
    )
    p.add_argument(
        "--env-a", action="append", default=[], metavar="KEY=VALUE", help="environment for A's runs"
    )
    p.add_argument(
        "--env-b", action="append", default=[], metavar="KEY=VALUE", help="environment for B's runs"
    )
    p.add_argument("--json", type=Path, default=None, help="append every timed run to this JSON-lines file")
    args = p.parse_args()
    envs = {"A": parse_env(args.env_a, "--env-a"), "B": parse_env(args.env_b, "--env-b")}
    if args.a is None or args.b is None:  # e.g. under `make bench`, which runs every script bare
        print(
            "stack_ab.py compares two code trees: stack_ab.py A_TREE B_TREE (nothing to compare without them)"
        )
        return 0
    trees = {"A": args.a.resolve(), "B": args.b.resolve()}
    for name, tree in trees.items():
        if not (tree / "tools/bench/stack_rtf.py").exists():
            raise SystemExit(f"tree {name} {tree}: no tools/bench/stack_rtf.py")
    for _ in range(args.warmup):
        for side in "AB":
            run_once(trees[side], args, envs[side])
    runs: dict[str, list[dict]] = {"A": [], "B": []}
    for k in range(args.pairs):
        for side in "AB" if k % 2 == 0 else "BA":
            r = run_once(trees[side], args, envs[side])
            runs[side].append(r)
            if args.json is not None:
                with args.json.open("a") as fh:
                    fh.write(
                        json.dumps(
                            {
                                "side": side,
                                "pair": k,
                                "tree": str(trees[side]),
                                "env": envs[side],
                                "mode": args.mode,
                                "episodes": args.episodes,
                                **r,
                            }
                        )
                        + "\n"
                    )
            cpu = f"  cpu {r['cpu_ms_per_step']:.2f} ms/step" if r["cpu_ms_per_step"] is not None else ""
            print(f"pair {k} {side}: RTF {r['rtf']:5.1f}x  p50 {r['latency_p50_ms']} ms  p99 {r['latency_p99_ms']} ms  "
                  f"exit {r['exit_code']}  load {r['load_average']:.2f}{cpu}", flush=True)  # fmt: skip
    print(
        f"\n{args.pairs} pairs, mode {args.mode}{', recording' if args.record else ''}; A {trees['A']}, B {trees['B']}"
    )
    for side in "AB":
        if envs[side]:
            print(f"  {side} environment: {envs[side]}")
    keys = [("latency_p50_ms", "p50 per episode"), ("latency_p99_ms", "p99 per episode"), ("rtf", "RTF")]
    if all(r["cpu_ms_per_step"] is not None for side in runs.values() for r in side):  # both scripts print it
        for r in (r for side in runs.values() for r in side):  # the VM's drift moves both together
            r["p99_per_cpu"] = float(np.mean(r["latency_p99_ms"])) / r["cpu_ms_per_step"]
        keys += [("cpu_ms_per_step", "CPU ms per step"), ("p99_per_cpu", "p99 / CPU")]
    for key, label in keys:
        per_run = {s: [float(np.mean(r[key])) for r in runs[s]] for s in runs}
        lower_is_better = key != "rtf"
        wins = sum((b < a) if lower_is_better else (b > a) for a, b in zip(per_run["A"], per_run["B"]))
        print(
            f"  {label:16s} A {np.mean(per_run['A']):6.2f}  B {np.mean(per_run['B']):6.2f}  "
            f"B better in {wins} of {args.pairs} pairs (sign test p = {sign_test_p(wins, args.pairs):.3f})"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
