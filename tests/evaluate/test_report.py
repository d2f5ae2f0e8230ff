"""Report end-to-end on a few episodes: tables beside published numbers, statistics, figures, reuse; a tiny
trained checkpoint through eval; the pure-core import rule."""

import csv
import subprocess
import sys

import pytest
import torch

from mesa_deploy.cli import main
from mesa_deploy.policy.checkpoint import save_checkpoint
from mesa_deploy.policy.networks import make_network


@pytest.fixture()
def models(tmp_path):
    root = tmp_path / "models"
    for name in ("mesa", "cadrl"):
        torch.manual_seed(5)
        save_checkpoint(
            root / name / "best.pt",
            make_network(name, robot_dim=5),
            policy_name=name,
            config={"train": {"scenario": {"name": "grouped-10"}}, "rl_episode": 0},
        )
    with (root / "mesa" / "log.csv").open("w", newline="") as f:  # trainer log format, two validations
        w = csv.DictWriter(f, fieldnames=["phase", "episode", "val_sr", "val_return"])
        w.writeheader()
        w.writerow({"phase": "il_val", "episode": 0, "val_sr": 0.2, "val_return": 0.1})
        w.writerow({"phase": "rl", "episode": 100, "val_sr": 0.6, "val_return": 0.5})
    return root


@pytest.mark.slow
def test_report_end_to_end_and_reuse(models, tmp_path, capsys):
    args = [
        "report",
        "--episodes",
        "1",
        "--scenarios",
        "circle-crossing,grouped-10",
        "--backend",
        "serial",
        "--models",
        str(models),
        "--results",
        str(tmp_path / "res"),
        "--docs",
        str(tmp_path / "docs"),
    ]
    assert main(args) == 0
    md = (tmp_path / "docs" / "benchmark.md").read_text()
    assert "## grouped-10" in md and "## circle-crossing" in md
    assert "| MeSA | " in md and "| mesa (head) | " in md and "| CADRL | " in md
    assert "SR published" in md and "| 0.99 |" in md  # MeSA's published SR beside ours (Table I)
    assert (
        "Not evaluated (no model for this scenario): MeSA, mesa (head), SARL" in md
    )  # circle: no -circle models
    assert "Reference: **MeSA**" in md and "mcnemar-exact" in md
    for png in ("trajectories", "empty_paths", "deviation_spread", "learning_curves"):
        assert (tmp_path / "docs" / "figures" / f"{png}.png").stat().st_size > 5000
    assert "evaluated" in capsys.readouterr().out
    # same command again: saved results reused, identical report
    assert main(args) == 0
    assert "grouped-10: reused" in capsys.readouterr().out
    assert (tmp_path / "docs" / "benchmark.md").read_text() == md


@pytest.mark.slow
def test_tiny_trained_checkpoint_runs_through_eval(tmp_path):
    from mesa_deploy.crowd.scenarios import ScenarioConfig
    from mesa_deploy.learn.config import TrainConfig
    from mesa_deploy.learn.trainer import Trainer

    cfg = TrainConfig(
        policy="sarl",
        scenario=ScenarioConfig(name="circle-crossing", n_humans=3),
        il_episodes=4,
        il_epochs=1,
        rl_episodes=4,
        rl_warmup_episodes=0,
        updates_per_episode=1,
        parallel_episodes=4,
        val_episodes=2,
        val_interval_episodes=4,
        checkpoint_interval_episodes=4,
        target_update_episodes=4,
        memory_capacity=2000,
        threads=1,
    )
    out = Trainer(cfg, tmp_path / "train").run()
    rc = main(
        [
            "eval",
            "--scenario",
            "circle-crossing",
            "--policies",
            "sarl,orca",
            "--episodes",
            "2",
            "--backend",
            "serial",
            "--checkpoint",
            f"sarl={out / 'best.pt'}",
            "--out",
            str(tmp_path / "ev"),
        ]
    )
    assert rc == 0
    rows = list(csv.DictReader((tmp_path / "ev" / "episodes.csv").open()))
    assert [r["method"] for r in rows] == ["sarl", "sarl", "orca", "orca"]
    assert all(r["outcome"] in ("success", "collision", "timeout") for r in rows)


def test_evaluate_never_imports_middleware():
    code = (
        "import sys, mesa_deploy.evaluate.report, mesa_deploy.evaluate.cli_report, mesa_deploy.evaluate.figures;"
        "bad = [m for m in ('zenoh', 'mcap', 'rosbags', 'pybullet') if m in sys.modules]; print(bad)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
