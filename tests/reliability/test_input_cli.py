"""Bad inputs that used to crash or to run in vain: each is an ``error:`` line, exit 2, no traceback.

Non-finite training (config values, losses, weights), the train config's ``policy:`` and an empty
config, non-UTF-8 YAML of every kind, output folders that cannot be written (checked before any
work), and a closed output pipe (``mesa-deploy inspect … | head``).
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from mesa_deploy import cli
from mesa_deploy.errors import CheckpointError, TrainingError
from mesa_deploy.learn.cli import add_arguments as train_arguments
from mesa_deploy.learn.cli import build_config
from mesa_deploy.learn.memory import Batch
from mesa_deploy.learn.trainer import train_step
from mesa_deploy.policy.checkpoint import load_checkpoint, save_checkpoint
from mesa_deploy.policy.networks import make_network

ROOT = Path(__file__).resolve().parents[2]


def _cli_error(capsys, argv: list[str]) -> str:
    code = cli.main(argv)
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert code == 2 and len(lines) == 1 and lines[0].startswith("error: "), (code, err)
    assert "Traceback" not in err
    return lines[0]


def _train_args(*argv: str) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    train_arguments(p)
    return p.parse_args(list(argv))


# ------------------------------------------------------------------ training: non-finite, policy, empty
@pytest.mark.parametrize(
    "line,field",
    [
        ("il_lr: .nan", "il_lr"),
        ("rl_lr: -1", "rl_lr"),
        ("il_lr: .inf", "il_lr"),
        ("rl_lr: 0", "rl_lr"),
        ("updates_per_episode: .nan", "updates_per_episode"),
    ],
)
def test_non_finite_or_negative_rates_are_refused_naming_the_field(tmp_path, capsys, line, field):
    cfg = tmp_path / "t.yaml"
    cfg.write_text(line + "\n")
    msg = _cli_error(capsys, ["train", "--config", str(cfg), "--out", str(tmp_path / "out")])
    assert str(cfg) in msg and f"train.{field}" in msg
    assert not (tmp_path / "out").exists()


def test_the_config_policy_is_not_overridden_by_the_flag_default(tmp_path):
    cfg = tmp_path / "t.yaml"
    cfg.write_text("policy: sarl\nil_episodes: 2\n")
    assert build_config(_train_args("--config", str(cfg))).policy == "sarl"
    assert (
        build_config(_train_args("--config", str(cfg), "--policy", "cadrl")).policy == "cadrl"
    )  # the flag wins
    assert build_config(_train_args()).policy == "mesa"


@pytest.mark.parametrize("text", ["", "# nothing set\n", "{}\n"])
def test_an_empty_train_config_does_not_start_a_paper_size_run(tmp_path, capsys, text):
    cfg = tmp_path / "empty.yaml"
    cfg.write_text(text)
    msg = _cli_error(capsys, ["train", "--config", str(cfg), "--out", str(tmp_path / "out")])
    assert "empty" in msg and "paper-size" in msg and "3000 IL episodes" in msg


def _batch(robot_dim: int, n: int = 4) -> Batch:
    from mesa_deploy.policy.joint_state import HUMAN_DIM, JointState

    rng = np.random.default_rng(0)
    state = JointState(robot=rng.normal(size=(n, robot_dim)).astype(np.float32),
                       humans=rng.normal(size=(n, 3, HUMAN_DIM)).astype(np.float32),
                       mask=np.ones((n, 3), bool))  # fmt: skip
    return Batch(state=state, reward=np.zeros(n, np.float32), next_state=state, terminal=np.ones(n, bool),
                 action=np.full(n, -1, np.int64))  # fmt: skip


def test_a_non_finite_loss_stops_training_and_nan_weights_are_never_saved(tmp_path):
    net = make_network("sarl")
    with torch.no_grad():
        next(iter(net.parameters())).fill_(float("nan"))
    opt = torch.optim.SGD(net.parameters(), lr=0.01)
    with pytest.raises(TrainingError, match="non-finite loss"):
        train_step(net, None, opt, _batch(net.config_dict()["robot_dim"]), 0.9, 0.0)
    with pytest.raises(CheckpointError, match="not saved: non-finite weights"):
        save_checkpoint(tmp_path / "best.pt", net, policy_name="sarl", config={})
    assert not (tmp_path / "best.pt").exists()


def test_a_checkpoint_with_non_finite_weights_refuses_to_load(tmp_path):
    net = make_network("sarl")
    path = tmp_path / "good.pt"
    save_checkpoint(path, net, policy_name="sarl", config={})
    load_checkpoint(path)  # control: loads
    raw = torch.load(path, weights_only=False)
    name = next(k for k, v in raw["weights"].items() if v.is_floating_point())
    raw["weights"][name].view(-1)[0] = float("inf")
    from mesa_deploy.policy.checkpoint import weights_sha256

    raw["weights_sha256"] = weights_sha256(raw["weights"])  # a consistent file: only the values are bad
    torch.save(raw, tmp_path / "inf.pt")
    with pytest.raises(CheckpointError, match="non-finite weights"):
        load_checkpoint(tmp_path / "inf.pt")


# ------------------------------------------------------------------ non-UTF-8 YAML
def test_non_utf8_yaml_of_every_kind_is_an_error(tmp_path, capsys):
    bad = b"\xff\xfe not utf-8\n"
    train = tmp_path / "train.yaml"
    train.write_bytes(b"il_episodes: 2\n# caf\xe9\n")
    msg = _cli_error(capsys, ["train", "--config", str(train), "--out", str(tmp_path / "o")])
    assert "not UTF-8" in msg and "0xe9" in msg and str(train) in msg
    scen = tmp_path / "scen.yaml"
    scen.write_bytes((ROOT / "sim" / "corridor.yaml").read_bytes() + b"# \xff\n")
    msg = _cli_error(capsys, ["sim", "--scenario", str(scen), "--run-dir", str(tmp_path / "r")])
    assert "not UTF-8" in msg and str(scen) in msg
    from mesa_deploy.errors import MapError
    from mesa_deploy.nav.map_file import load_map

    shutil.copy(ROOT / "maps" / "corridor.pgm", tmp_path / "corridor.pgm")
    m = tmp_path / "m.yaml"
    m.write_bytes((ROOT / "maps" / "corridor.yaml").read_bytes() + bad)
    with pytest.raises(MapError, match="not UTF-8"):
        load_map(m)


# ------------------------------------------------------------------ unwritable outputs, checked first
def test_unwritable_output_folders_are_errors_before_any_work(tmp_path, capsys):
    blocker = tmp_path / "a-file"
    blocker.write_text("in the way\n")
    under = blocker / "sub"  # a folder cannot be made under a file (refused also for root)
    msg = _cli_error(capsys, ["eval", "--scenario", "grouped-10", "--policies", "orca", "--episodes", "2",
                              "--backend", "serial", "--out", str(under)])  # fmt: skip
    assert "--out" in msg and str(under) in msg and "not writable" in msg
    msg = _cli_error(capsys, ["train", "--config", str(ROOT / "configs" / "train" / _a_train_config()),
                              "--out", str(under)])  # fmt: skip
    assert "--out" in msg and "not writable" in msg
    msg = _cli_error(capsys, ["crowd", "render", "--policy", "orca", "--out", str(under / "e.gif")])
    assert "--out" in msg and "not writable" in msg
    msg = _cli_error(capsys, ["sim", "--record", str(under / "r.mcap"), "--run-dir", str(tmp_path / "r")])
    assert "--record" in msg and "not writable" in msg
    msg = _cli_error(capsys, ["sim", "--no-record", "--run-dir", str(under)])
    assert "--run-dir" in msg and "not writable" in msg
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a-file"]  # nothing was started or written


def _a_train_config() -> str:
    return min(p.name for p in (ROOT / "configs" / "train").glob("*.yaml"))


# ------------------------------------------------------------------ closed output pipe
def test_inspect_into_a_closed_pipe_ends_quietly(tmp_path):
    from mesa_deploy.bus.messages import CmdVel, encode
    from mesa_deploy.bus.recorder import McapRecorder

    path = tmp_path / "run.mcap"
    with McapRecorder(path) as rec:
        for i in range(5):
            rec.write("/cmd_vel", CmdVel.MSGTYPE, encode(CmdVel(0.1, 0.0)), 1_000_000_000 + i)
    r, w = os.pipe()
    os.close(r)  # the reader is gone before anything is written (as `| head` once it has its lines)
    try:
        proc = subprocess.run([sys.executable, "-m", "mesa_deploy.cli", "inspect", str(path)], stdout=w,
                              stderr=subprocess.PIPE, text=True, timeout=60, check=False)  # fmt: skip
    finally:
        os.close(w)
    assert "Traceback" not in proc.stderr and "BrokenPipe" not in proc.stderr, proc.stderr
    assert proc.returncode == 141
