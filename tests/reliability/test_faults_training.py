"""A ``mesa-deploy train`` process SIGKILLed mid-run (after a checkpoint) and resumed with ``--resume``
ends with the same results as an uninterrupted run with the same seed: weights bit for bit, and the
CSV log row for row (wall-clock column excluded).

The kill lands one RL round after the last checkpoint (``train_state.pt`` at RL episode 12, killed as
soon as the row of episode 16 is in ``log.csv``; the next checkpoint is two rounds later), i.e. the
common case of a crash between checkpoints: the rounds after the checkpoint are lost and redone."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
import yaml

from mesa_deploy.policy.checkpoint import load_checkpoint

pytestmark = [pytest.mark.slow, pytest.mark.timeout(300)]

# tiny budget (as tests/learn/test_learn.py): 4 episodes per round, checkpoints every 3 rounds
TINY = {"il_episodes": 6, "il_epochs": 2, "il_batch_size": 50, "rl_episodes": 24, "rl_warmup_episodes": 0,
        "updates_per_episode": 1, "parallel_episodes": 4, "val_episodes": 3, "val_interval_episodes": 4,
        "checkpoint_interval_episodes": 12, "target_update_episodes": 4, "memory_capacity": 5000, "threads": 1,
        "scenario": {"name": "circle-crossing", "n_humans": 3}}  # fmt: skip
KILL_AFTER_ROW = 16  # RL episode whose log row triggers the kill (last checkpoint: 12)
MESA_DEPLOY = [sys.executable, "-m", "mesa_deploy.cli"]


def train(cfg: Path, out: Path, *extra: str) -> subprocess.Popen:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONUNBUFFERED": "1"}
    log = open(out.with_suffix(".log"), "ab")  # noqa: SIM115 - closed with the process
    return subprocess.Popen([*MESA_DEPLOY, "train", "--config", str(cfg), "--out", str(out), "--seed", "2", *extra],
                            stdout=log, stderr=subprocess.STDOUT, env=env)  # fmt: skip


def rl_rows(out: Path) -> list[dict[str, str]]:
    path = out / "log.csv"
    if not path.exists():
        return []
    with path.open() as f:
        return list(csv.DictReader(f))


def log_rows(out: Path) -> list[dict[str, str]]:
    """The log without the wall-clock and load-average columns."""
    return [{k: v for k, v in r.items() if k not in ("wall_s", "load1")} for r in rl_rows(out)]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("train")
    cfg = tmp / "tiny.yaml"
    cfg.write_text(yaml.safe_dump(TINY))
    a_dir, b_dir = tmp / "a", tmp / "b"
    a = train(cfg, a_dir)  # the uninterrupted run, alongside the one that gets killed
    b = train(cfg, b_dir)
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and b.poll() is None:
        rows = [r for r in rl_rows(b_dir) if r["phase"] == "rl" and int(r["episode"]) >= KILL_AFTER_ROW]
        if rows and (b_dir / "train_state.pt").exists():
            os.kill(b.pid, signal.SIGKILL)
            break
        time.sleep(0.01)
    b.wait()
    killed_rc = b.returncode
    state = torch.load(b_dir / "train_state.pt", weights_only=True)
    rows_at_kill = len(rl_rows(b_dir))
    c = train(cfg, b_dir, "--resume")
    assert c.wait(240) == 0, (b_dir.with_suffix(".log")).read_text()[-2000:]
    assert a.wait(240) == 0, (a_dir.with_suffix(".log")).read_text()[-2000:]
    return {"a": a_dir, "b": b_dir, "killed_rc": killed_rc, "ckpt_episode": int(state["rl_episode"]),
            "rows_at_kill": rows_at_kill}  # fmt: skip


def test_sigkilled_training_resumes_to_the_same_weights(runs):
    assert runs["killed_rc"] == -signal.SIGKILL  # killed, not finished
    assert runs["ckpt_episode"] == 12  # it had a checkpoint, and work after it was lost
    for name in ("last.pt", "best.pt"):
        na, _ = load_checkpoint(runs["a"] / name)
        nb, _ = load_checkpoint(runs["b"] / name)
        sa, sb = na.state_dict(), nb.state_dict()
        assert sa.keys() == sb.keys()
        for k in sa:
            assert torch.equal(sa[k], sb[k]), (name, k)
    sa = torch.load(runs["a"] / "train_state.pt", weights_only=True)
    sb = torch.load(runs["b"] / "train_state.pt", weights_only=True)
    for part in ("net", "target"):
        for k in sa[part]:
            assert torch.equal(sa[part][k], sb[part][k]), (part, k)
    assert sa["rng"] == sb["rng"] and torch.equal(sa["torch_rng"], sb["torch_rng"])


def test_sigkilled_training_resumes_to_the_same_log(runs):
    a, b = log_rows(runs["a"]), log_rows(runs["b"])
    assert [(r["phase"], r["episode"]) for r in b] == [(r["phase"], r["episode"]) for r in a]
    assert b == a
