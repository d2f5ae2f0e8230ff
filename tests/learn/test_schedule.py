"""The paper's training schedule preset (paper §IV-A) and the collection backends' seed-determinism."""

import argparse
import dataclasses
import json
import os
from pathlib import Path

import numpy as np
import pytest
import torch

from mesa_deploy.errors import ConfigError
from mesa_deploy.learn import cli
from mesa_deploy.learn.config import TrainConfig
from mesa_deploy.learn.parallel import RAY_LOOPBACK_ENV, round_chunks
from mesa_deploy.learn.schedules import schedule
from mesa_deploy.learn.trainer import Trainer

os.environ.setdefault(*RAY_LOOPBACK_ENV)  # before any test imports ray: its local cluster stays on loopback


def _args(**kw) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    cli.add_arguments(p)
    argv = []
    for k, v in kw.items():
        argv += [f"--{k.replace('_', '-')}", str(v)]
    return p.parse_args(argv)


def test_paper_schedule_has_the_papers_numbers():
    cfg = cli.build_config(_args(schedule="paper"))
    # "3,000 demonstration episodes utilizing ORCA ... 400 epochs ... (learning rate: 0.01)"
    assert (cfg.il_episodes, cfg.il_epochs, cfg.il_lr) == (3000, 400, 0.01)
    # "10,000 episodes with a learning rate of 0.001"
    assert (cfg.rl_episodes, cfg.rl_lr) == (10_000, 0.001)
    # "a discount factor γ of 0.9", applied per step as γ^(Δt·v_pref)
    assert cfg.world.gamma == 0.9
    assert cfg.world.step_discount == pytest.approx(0.9 ** (cfg.world.dt_s * cfg.world.robot.v_pref_mps))
    assert cfg.world.step_discount == pytest.approx(0.9**0.25)  # Δt 0.25 s, v_pref 1 m/s
    # "reduces linearly from 0.5 to 0.1 in the first 4,000 episodes, after which it stays constant"
    assert (cfg.epsilon_start, cfg.epsilon_end, cfg.epsilon_decay_episodes) == (0.5, 0.1, 4000)
    assert cfg.epsilon(0) == 0.5 and cfg.epsilon(2000) == pytest.approx(0.3) and cfg.epsilon(4000) == 0.1
    assert cfg.epsilon(9999) == 0.1 and cfg.explore_top_k == 0
    # "Subsequent to the initial 1,000 episodes, mini-batches, each consisting of 100 samples"
    assert (cfg.rl_warmup_episodes, cfg.rl_batch_size, cfg.il_batch_size) == (1000, 100, 100)
    # TD(0) against a target network (eq. 3), from a fresh network, RL batches from RL experience only
    assert cfg.rl_n_step == 1 and cfg.rl_demo_fraction == 0.0 and cfg.init_checkpoint is None
    assert cfg.target_update_episodes > 0
    # gradient descent; the paper's reward (collision -0.25, eq. 8)
    assert cfg.optimizer == "sgd" and cfg.world.reward.collision_penalty == -0.25
    assert cfg.policy == "mesa" and cfg.scenario.name == "grouped-10"


def test_schedule_is_applied_before_the_config_file_and_flags(tmp_path):
    f = tmp_path / "c.yaml"
    f.write_text("il_epochs: 7\n")
    cfg = cli.build_config(_args(schedule="paper", config=f, seed=3))
    assert cfg.il_epochs == 7 and cfg.il_episodes == 3000 and cfg.seed == 3
    assert cli.build_config(_args()).il_epochs == TrainConfig().il_epochs  # no schedule: the defaults
    with pytest.raises(ConfigError, match="unknown schedule"):
        schedule("nope")


def test_shipped_training_configs_are_self_contained():
    """Every config under configs/train builds without a checkpoint chain through the git-ignored runs/."""
    root = Path(__file__).resolve().parents[2]
    for f in sorted((root / "configs" / "train").glob("*.yaml")):
        cfg = cli.build_config(_args(config=f))
        assert cfg.init_checkpoint is None, f"{f.name} starts from {cfg.init_checkpoint}"


def test_round_chunks_cover_the_round_in_order():
    assert round_chunks(40, 10, 4) == [(40, 4), (44, 4), (48, 2)]
    assert round_chunks(0, 3, 16) == [(0, 3)]
    with pytest.raises(ConfigError, match="collect_chunk_episodes"):
        round_chunks(0, 3, 0)


def _tiny(**kw) -> TrainConfig:
    base = {
        "il_episodes": 6,
        "il_epochs": 1,
        "il_batch_size": 50,
        "rl_episodes": 8,
        "parallel_episodes": 8,
        "collect_chunk_episodes": 2,
        "rl_warmup_episodes": 0,
        "updates_per_episode": 1.0,
        "rl_batch_size": 32,
        "val_episodes": 2,
        "val_interval_episodes": 8,
        "checkpoint_interval_episodes": 8,
        "seed": 5,
    }
    return TrainConfig(**(base | kw))


def _run(tmp: Path, backend: str, workers: int) -> tuple[dict[str, torch.Tensor], list[dict]]:
    t = Trainer(_tiny(), tmp / f"{backend}{workers}", backend=backend, workers=workers)
    t.run()
    import csv

    rows = list(csv.DictReader((t.out / "log.csv").open()))
    keep = ("phase", "episode", "epoch", "loss", "train_sr", "train_cr", "val_sr", "val_return", "memory")
    return t.net.state_dict(), [{k: r[k] for k in keep} for r in rows]


@pytest.mark.slow
def test_ray_collection_equals_the_serial_run(tmp_path):
    """Same run seed -> same transitions, losses and weights on Ray workers as in this process."""
    ray = pytest.importorskip("ray", reason="Ray is the optional extra mesa-deploy[ray]; not installed")
    w0, log0 = _run(tmp_path, "serial", 1)
    # 3 Ray workers for 4 chunks a round: chunks land on workers unevenly, results still in episode order.
    # (The process pool runs the same chunk function; evaluate's tests cover its pool against serial.)
    w, log = _run(tmp_path, "ray", 3)
    assert log == log0
    for k in w0:
        assert torch.equal(w[k], w0[k]), k
    assert not ray.is_initialized()  # the collector shut down the local cluster it started
    phases = json.loads((tmp_path / "ray3" / "phases.json").read_text())
    assert phases["collect_backend"] == "ray" and phases["phases"]["reinforcement"]["done"] == 8
    # a different run seed gives different exploration, hence different RL rows
    t = Trainer(dataclasses.replace(_tiny(), seed=6), tmp_path / "seed6", backend="serial", workers=1)
    t.run()
    assert not all(torch.equal(t.net.state_dict()[k], w0[k]) for k in w0)


@pytest.mark.slow
def test_wall_budget_stops_imitation_cleanly_and_resumes(tmp_path):
    cfg = _tiny(il_epochs=3, rl_episodes=0, il_checkpoint_epochs=1)
    t = Trainer(cfg, tmp_path / "r", backend="serial", workers=1)
    t.run(max_wall_s=1e-9)  # out of time after the first epoch
    assert t.stopped == "imitation stopped after epoch 1 of 3" and t.il_epoch == 1 and not t.il_done
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert summary["stopped"] == t.stopped and (tmp_path / "r" / "last.pt").exists()
    phases = json.loads((tmp_path / "r" / "phases.json").read_text())
    assert phases["phases"]["imitation"]["done"] == 1 and phases["phases"]["imitation"]["total"] == 3
    assert np.isfinite(phases["phases"]["imitation"]["load1_mean"])
    t2 = Trainer(cfg, tmp_path / "r", backend="serial", workers=1)
    t2.run(resume=True)
    assert t2.stopped is None and t2.il_epoch == 3 and t2.il_done
    # the resumed run equals an uninterrupted one
    t3 = Trainer(cfg, tmp_path / "whole", backend="serial", workers=1)
    t3.run()
    for k, v in t3.net.state_dict().items():
        assert torch.equal(t2.net.state_dict()[k], v), k


def test_mesa_paper_config_file_is_the_paper_schedule():
    """configs/train/mesa-paper.yaml, every field written out, is `--schedule paper` for MeSA on grouped-10."""
    from mesa_deploy.config import to_dict
    from mesa_deploy.learn.model_card import reproduces

    root = Path(__file__).resolve().parents[2]
    want = to_dict(cli.build_config(_args(policy="mesa", scenario="grouped-10", schedule="paper", threads=1)))
    assert reproduces(root / "configs" / "train" / "mesa-paper.yaml", want)
    assert not reproduces(root / "configs" / "train" / "mesa.yaml", want)
