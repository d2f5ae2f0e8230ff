"""Learning curves (PNG) from a training log.csv."""

from __future__ import annotations

import csv
from pathlib import Path


def _f(x: str) -> float:
    try:
        return float(x)
    except (TypeError, ValueError):
        return float("nan")


def plot_curves(log_csv: str | Path, out_png: str | Path, title: str = "") -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with open(log_csv, newline="") as f:
        rows = list(csv.DictReader(f))
    il = [r for r in rows if r["phase"] == "il"]
    rl = [r for r in rows if r["phase"] == "rl"]
    val = [r for r in rows if r["val_sr"] not in ("", None)]
    fig, ax = plt.subplots(1, 3, figsize=(14, 4))
    if il:
        ax[0].plot([_f(r["epoch"]) for r in il], [_f(r["value_loss"]) for r in il], label="value MSE")
        ax[0].plot([_f(r["epoch"]) for r in il], [_f(r["policy_loss"]) for r in il], label="policy CE")
        ax[0].set_yscale("log")
    ax[0].set(title="imitation loss", xlabel="epoch")
    ax[0].legend()
    if rl:
        ep = [_f(r["episode"]) for r in rl]
        ax[1].plot(ep, [_f(r["train_sr"]) for r in rl], alpha=0.4, label="train SR (ε-greedy)")
        ax[1].plot(ep, [_f(r["train_cr"]) for r in rl], alpha=0.4, label="train CR")
        ax[2].plot(ep, [_f(r["value_loss"]) for r in rl], label="TD loss")
    if val:
        ep = [_f(r["episode"] or 0) for r in val]
        ax[1].plot(ep, [_f(r["val_sr"]) for r in val], "o-", label="val SR")
        ax[1].plot(ep, [_f(r["val_cr"]) for r in val], "s-", label="val CR")
    ax[1].set(title="outcomes", xlabel="RL episode", ylim=(-0.02, 1.02))
    ax[1].legend()
    ax[2].set(title="RL value loss", xlabel="RL episode")
    ax[2].set_yscale("log")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(out_png, dpi=90)
    plt.close(fig)
    return Path(out_png)
