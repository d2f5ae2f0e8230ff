"""Runner: same seeds -> same numbers whatever the chunking or backend; methods and checkpoints; CLI."""

import csv
import json
import os
import sys

import numpy as np
import pytest
import torch

from mesa_deploy.cli import main
from mesa_deploy.crowd.scenarios import ScenarioConfig, make_episode
from mesa_deploy.crowd.world import WorldConfig, reset, step
from mesa_deploy.errors import CheckpointError, ConfigError
from mesa_deploy.evaluate.methods import AliveOnly, EpisodewiseValuePolicy, MethodSpec, build_policy
from mesa_deploy.evaluate.results import load_columns, save_results
from mesa_deploy.evaluate.runner import RAY_LOOPBACK_ENV, EvalSpec, evaluate
from mesa_deploy.policy.baselines import OrcaRobot
from mesa_deploy.policy.checkpoint import save_checkpoint
from mesa_deploy.policy.lookahead import lookahead
from mesa_deploy.policy.networks import make_network
from mesa_deploy.policy.value_policy import ValuePolicy, action_space_for

os.environ.setdefault(*RAY_LOOPBACK_ENV)  # before any test imports ray: its local cluster stays on loopback

CIRCLE = ScenarioConfig(name="circle-crossing")


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    """Untrained but fixed-seed checkpoints in the shipped-models layout (<net>[-circle]/best.pt)."""
    root = tmp_path_factory.mktemp("models")
    for name, folder, rdim in [("mesa", "mesa", 5), ("sarl", "sarl-circle", 5), ("mesa", "mesa-tb3", 6)]:
        torch.manual_seed(3)
        save_checkpoint(
            root / folder / "best.pt",
            make_network(name, robot_dim=rdim),
            policy_name=name,
            config={"train": {"scenario": {"name": "grouped-10"}}, "rl_episode": 0},
        )
    return root


def assert_same(a, b):
    assert list(a) == list(b)
    for m in a:
        for k in a[m]:
            x, y = a[m][k], b[m][k]
            if x.dtype == object:
                assert list(x) == list(y), (m, k)
            else:
                assert np.array_equal(x, y, equal_nan=True), (m, k)


def spec(models, methods=("orca", "mesa", "mesa_head"), episodes=5, scenario=CIRCLE):
    ck = {"mesa": str(models / "mesa" / "best.pt"), "mesa_head": str(models / "mesa" / "best.pt")}
    return EvalSpec(scenario, tuple(MethodSpec(m, ck.get(m)) for m in methods), episodes=episodes)


def test_chunking_does_not_change_any_number(models):
    s = spec(models)
    whole = evaluate(s, backend="serial", chunk_size=5, progress=False).columns
    split = evaluate(s, backend="serial", chunk_size=2, progress=False).columns
    assert_same(whole, split)
    # and the first seeds' numbers do not depend on how many episodes are evaluated
    few = evaluate(spec(models, episodes=2), backend="serial", chunk_size=2, progress=False).columns
    assert_same(few, {m: {k: v[:2] for k, v in c.items()} for m, c in whole.items()})


@pytest.mark.slow
def test_process_pool_equals_serial(models):
    s = spec(models, methods=("orca", "mesa"), episodes=4)
    assert_same(
        evaluate(s, backend="serial", chunk_size=4, progress=False).columns,
        evaluate(s, backend="process", workers=2, chunk_size=1, progress=False).columns,
    )


@pytest.mark.slow
def test_ray_equals_local(models):
    ray = pytest.importorskip("ray", reason="Ray is the optional extra mesa-deploy[ray]; not installed")
    s = spec(models, methods=("social_force", "mesa"), episodes=4)
    local = evaluate(s, backend="serial", chunk_size=4, progress=False).columns
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        assert ray.util.get_node_ip_address() == "127.0.0.1"  # the local cluster stays on loopback
        remote = evaluate(s, backend="ray", chunk_size=1, progress=False).columns
    finally:
        ray.shutdown()
    assert_same(local, remote)


def test_episodewise_lookahead_scores_match_the_batched_value_policy(models):
    cfg = WorldConfig()
    state = reset(cfg, [make_episode("grouped-10", s) for s in range(6)])
    for _ in range(8):
        state, _ = step(cfg, state, OrcaRobot()(cfg, state))
    pol = build_policy(MethodSpec("mesa", str(models / "mesa" / "best.pt")), cfg)
    assert isinstance(pol, EpisodewiseValuePolicy)
    batched = ValuePolicy(pol.network, action_space_for(cfg))
    ours = lookahead(cfg, pol.space, state, pol._blockwise_value)
    theirs = lookahead(cfg, pol.space, state, batched.value_fn)
    np.testing.assert_allclose(ours.scores, theirs.scores, rtol=1e-5, atol=1e-6)
    # head mode: one pass of the policy head per episode
    head = build_policy(MethodSpec("mesa_head", str(models / "mesa" / "best.pt")), cfg)
    np.testing.assert_array_equal(
        head.select(cfg, state), ValuePolicy(pol.network, pol.space, mode="head").select(cfg, state)
    )


def test_alive_only_hands_the_policy_running_episodes_only():
    cfg = WorldConfig()
    state = reset(cfg, [make_episode("circle-crossing", s) for s in range(4)])
    state.outcome[[0, 2]] = 1
    seen = []

    def policy(cfg, st):
        seen.append(st.seed.tolist())
        return np.ones((st.batch_size, 2))

    act = AliveOnly(policy)(cfg, state)
    assert seen == [[1, 3]]
    np.testing.assert_array_equal(act, [[0, 0], [1, 1], [0, 0], [1, 1]])


def test_build_policy_errors(models):
    cfg = WorldConfig()
    with pytest.raises(ConfigError, match="needs a checkpoint"):
        build_policy(MethodSpec("sarl"), cfg)
    with pytest.raises(ConfigError, match="takes no checkpoint"):
        build_policy(MethodSpec("orca", "x.pt"), cfg)
    with pytest.raises(ConfigError, match="unknown method 'rrt'"):
        build_policy(MethodSpec("rrt"), cfg)
    with pytest.raises(CheckpointError, match="robot_dim 6 does not fit the holonomic robot"):
        build_policy(MethodSpec("mesa", str(models / "mesa-tb3" / "best.pt")), cfg)
    with pytest.raises(CheckpointError, match="expected 'mesa'"):
        build_policy(MethodSpec("mesa", str(models / "sarl-circle" / "best.pt")), cfg)


def test_spec_keeps_test_seeds_disjoint_and_methods_unique():
    with pytest.raises(ConfigError, match=r"test seeds \[99990, 100010\) must lie in \[0, 100000\)"):
        EvalSpec(CIRCLE, (MethodSpec("orca"),), episodes=20, seed_base=99_990)
    with pytest.raises(ConfigError, match="each once"):
        EvalSpec(CIRCLE, (MethodSpec("orca"), MethodSpec("orca")), episodes=2)
    with pytest.raises(ConfigError, match="episodes must be >= 1"):
        EvalSpec(CIRCLE, (MethodSpec("orca"),), episodes=0)


def test_fingerprint_follows_checkpoint_contents_not_paths(models, tmp_path):
    a = spec(models, methods=("mesa",))
    copy = tmp_path / "copy.pt"
    copy.write_bytes((models / "mesa" / "best.pt").read_bytes())
    b = EvalSpec(CIRCLE, (MethodSpec("mesa", str(copy)),), episodes=5)
    assert a.fingerprint() == b.fingerprint()
    assert a.fingerprint() != spec(models, methods=("mesa",), episodes=6).fingerprint()


def test_fingerprint_follows_the_code_that_computes_the_results(models, tmp_path, monkeypatch):
    """Saved results are reused only with the same code: any byte or file name of the result code
    changes the code hash, and the code hash changes the fingerprint; other files do not count."""
    from mesa_deploy.evaluate import runner

    for rel in (
        "config.py",
        "crowd/world.py",
        "policy/networks/bigru.py",
        "learn/config.py",
        "learn/trainer.py",
    ):
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(f"# {rel}\n")
    first = runner.code_sha256(tmp_path)
    (tmp_path / "learn/trainer.py").write_text("# training code does not change evaluation results\n")
    runner.code_sha256.cache_clear()
    assert runner.code_sha256(tmp_path) == first
    (tmp_path / "policy/networks/bigru.py").write_text("# policy/networks/bigru.py \n")
    runner.code_sha256.cache_clear()
    second = runner.code_sha256(tmp_path)
    (tmp_path / "policy/networks/bigru.py").rename(tmp_path / "policy/networks/gru.py")
    runner.code_sha256.cache_clear()
    assert len({first, second, runner.code_sha256(tmp_path)}) == 3
    runner.code_sha256.cache_clear()
    a = spec(models, methods=("orca",)).fingerprint()
    monkeypatch.setattr(runner, "code_sha256", lambda: "another code")
    assert spec(models, methods=("orca",)).fingerprint() != a


def test_results_round_trip_bit_exact(models, tmp_path):
    r = evaluate(spec(models, methods=("orca", "social_force"), episodes=3), backend="serial", progress=False)
    save_results(r, tmp_path, "cmd")
    assert_same(r.columns, load_columns(tmp_path / "episodes.csv"))
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["statistics"]["reference"] == "orca"
    assert set(summary["methods"]["orca"]["outcomes"]) == {"collision", "timeout"}


def test_eval_cli_writes_csv_and_json(models, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(sys, "argv", ["mesa-deploy", "eval"])
    out = tmp_path / "ev"
    rc = main(
        [
            "eval",
            "--scenario",
            "circle-crossing",
            "--policies",
            "orca,sarl,goal_seeker",
            "--episodes",
            "3",
            "--backend",
            "serial",
            "--models",
            str(models),
            "--out",
            str(out),
        ]
    )
    assert rc == 0
    rows = list(csv.DictReader((out / "episodes.csv").open()))
    assert [r["method"] for r in rows] == ["orca"] * 3 + ["sarl"] * 3 + ["goal_seeker"] * 3
    assert [r["seed"] for r in rows[:3]] == ["0", "1", "2"]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["methods"]["sarl"]["checkpoint"].endswith("sarl-circle/best.pt")  # the circle model
    assert summary["statistics"]["reference"] == "sarl"
    printed = capsys.readouterr().out
    assert "| SARL |" in printed and "3 episodes x 3 methods" in printed


def test_eval_cli_user_errors(models, tmp_path, capsys):
    assert main(["eval", "--policies", "orca,rrt", "--episodes", "2", "--backend", "serial"]) == 2
    assert "unknown method 'rrt'" in capsys.readouterr().err
    assert main(["eval", "--scenario", "grouped-15", "--policies", "cadrl", "--models", str(models)]) == 2
    assert "no checkpoint for scenario 'grouped-15'" in capsys.readouterr().err
    assert main(["eval", "--scenario", "nowhere"]) == 2
    assert "unknown scenario 'nowhere'" in capsys.readouterr().err
    assert main(["eval", "--checkpoint", "mesa", "--policies", "orca"]) == 2
    assert "expected NAME=FILE" in capsys.readouterr().err
