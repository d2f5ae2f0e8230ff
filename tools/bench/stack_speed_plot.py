"""Plot: the stack's latency tail and real-time factor against how fast the machine ran, from ``stack_ab.py --json``.

Each timed run of ``stack_ab.py --json FILE`` is one line of FILE. The x axis is the run's CPU time of
all processes per control step, which for the same code measures how fast the VM was at the time; the
left panel shows each episode's p99 scan → ``cmd_vel`` latency, the right panel the run's real-time
factor, with the stack's targets (10 ms, 10×) as lines. A least-squares line per panel gives the CPU per
step at which the fit crosses the target. Prints the same figures.

    .venv/bin/python tools/bench/stack_speed_plot.py RUNS.jsonl [MORE.jsonl ...] --out docs/img/stack_speed.png
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

P99_TARGET_MS = 10.0
RTF_TARGET = 10.0


def load_runs(paths: list[Path]) -> list[dict]:
    """Every run with a CPU figure from the JSON-lines files; SystemExit naming a file and line that is not JSON."""
    runs = []
    for path in paths:
        for n, line in enumerate(path.read_text().splitlines(), 1):
            if not line.strip():
                continue
            try:
                run = json.loads(line)
            except json.JSONDecodeError as exc:
                raise SystemExit(f"{path}:{n}: not a JSON line ({exc})") from exc
            if run.get("cpu_ms_per_step") is not None:
                runs.append(run)
    return runs


def crossing(x: np.ndarray, y: np.ndarray, target: float) -> tuple[float, float, float]:
    """Least-squares ``y = a + b x`` and the ``x`` where it reaches ``target`` (nan if flat)."""
    b, a = np.polyfit(x, y, 1)
    return float(a), float(b), float((target - a) / b) if b != 0 else float("nan")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("files", type=Path, nargs="*", help="stack_ab.py --json files")
    p.add_argument("--out", type=Path, default=Path("stack_speed.png"))
    args = p.parse_args()
    if not args.files:  # e.g. under `make bench`, which runs every script bare
        print(
            "stack_speed_plot.py draws stack_ab.py --json files: stack_speed_plot.py RUNS.jsonl --out FIG.png"
        )
        return 0
    runs = load_runs(args.files)
    if len(runs) < 3:
        raise SystemExit(
            f"{', '.join(map(str, args.files))}: {len(runs)} runs with a CPU figure; need at least 3"
        )
    cpu = np.array([r["cpu_ms_per_step"] for r in runs])
    rtf = np.array([r["rtf"] for r in runs])
    ep_cpu = np.concatenate([[r["cpu_ms_per_step"]] * len(r["latency_p99_ms"]) for r in runs])
    ep_p99 = np.concatenate([r["latency_p99_ms"] for r in runs])
    a1, b1, x1 = crossing(ep_cpu, ep_p99, P99_TARGET_MS)
    a2, b2, x2 = crossing(cpu, rtf, RTF_TARGET)
    print(f"{len(runs)} runs, {len(ep_p99)} episodes; CPU per step {cpu.min():.2f}-{cpu.max():.2f} ms")
    print(
        f"  p99 per episode = {a1:.2f} + {b1:.3f} x CPU ms/step; reaches {P99_TARGET_MS:g} ms at {x1:.2f} ms/step; "
        f"{int((ep_p99 <= P99_TARGET_MS).sum())} of {len(ep_p99)} episodes at or below it"
    )
    print(
        f"  RTF = {a2:.2f} + {b2:.3f} x CPU ms/step; reaches {RTF_TARGET:g}x at {x2:.2f} ms/step; "
        f"{int((rtf >= RTF_TARGET).sum())} of {len(rtf)} runs at or above it"
    )

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    groups: dict[str, list[dict]] = {}
    for r in runs:
        label = f"{r['side']}: {Path(r['tree']).name}" + (f" {r['env']}" if r.get("env") else "")
        groups.setdefault(label, []).append(r)
    for label, sel in sorted(groups.items()):
        xs = [r["cpu_ms_per_step"] for r in sel for _ in r["latency_p99_ms"]]
        ax1.scatter(xs, [v for r in sel for v in r["latency_p99_ms"]], s=18, label=label, alpha=0.8)
        ax2.scatter(
            [r["cpu_ms_per_step"] for r in sel], [r["rtf"] for r in sel], s=18, label=label, alpha=0.8
        )
    grid = np.linspace(cpu.min(), cpu.max(), 2)
    ax1.plot(grid, a1 + b1 * grid, "k--", lw=1, label="least squares")
    ax2.plot(grid, a2 + b2 * grid, "k--", lw=1, label="least squares")
    ax1.axhline(P99_TARGET_MS, color="r", lw=1, label=f"target {P99_TARGET_MS:g} ms")
    ax2.axhline(RTF_TARGET, color="r", lw=1, label=f"target {RTF_TARGET:g}x")
    ax1.set(xlabel="CPU of all processes per 0.1 s step [ms]", ylabel="scan → cmd_vel p99 per episode [ms]")
    ax2.set(xlabel="CPU of all processes per 0.1 s step [ms]", ylabel="real-time factor")
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(f"Full stack, lockstep, corridor with 15 humans: {len(runs)} runs", fontsize=10)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
