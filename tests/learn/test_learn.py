"""Learning: replay memory, Monte-Carlo returns, tiny-budget smoke runs of every policy, resume equality."""

import csv
import dataclasses

import numpy as np
import pytest
import torch

from mesa_deploy.crowd.presets import tb3_scenario, tb3_world
from mesa_deploy.learn.collect import Collected, monte_carlo_returns
from mesa_deploy.learn.config import TrainConfig
from mesa_deploy.learn.memory import ReplayMemory
from mesa_deploy.learn.trainer import Trainer, validate
from mesa_deploy.policy.checkpoint import load_checkpoint
from mesa_deploy.policy.joint_state import JointState


def _js(k, n, fill):
    return JointState(
        np.full((k, 5), fill, np.float32), np.full((k, n, 7), fill, np.float32), np.ones((k, n), bool)
    )


def test_memory_ring_counts_overwrites_and_pads_humans():
    mem = ReplayMemory(5, 5, 4)
    mem.push(_js(3, 2, 1.0), np.ones(3), _js(3, 2, 2.0), np.zeros(3, bool), np.arange(3))
    assert len(mem) == 3 and mem.overwrites == 0
    b = mem.batch(np.arange(3))
    assert b.state.mask.sum(axis=1).tolist() == [2, 2, 2]  # 2 real of 4 slots
    assert np.all(b.state.humans[:, 2:] == 0)
    mem.push(_js(4, 4, 3.0), np.full(4, 7.0), _js(4, 4, 3.0), np.ones(4, bool))
    assert len(mem) == 5 and mem.overwrites == 2
    assert sorted(mem.reward.tolist()) == [1.0, 7.0, 7.0, 7.0, 7.0]
    with pytest.raises(ValueError, match="6 humans, memory holds 4"):
        mem.push(_js(1, 6, 0.0), np.ones(1), _js(1, 6, 0.0), np.ones(1, bool))


def test_monte_carlo_returns_closed_form():
    # two episodes: rewards [0, 0, 10] and [1, -0.25]
    reward = np.array([0.0, 0.0, 10.0, 1.0, -0.25])
    episode = np.array([0, 0, 0, 1, 1])
    c = Collected(None, reward, None, None, None, episode, None, None, None)
    g = monte_carlo_returns(c, 0.9)
    np.testing.assert_allclose(g, [10 * 0.81, 10 * 0.9, 10.0, 1 - 0.225, -0.25])


def _n_step_case():
    # two episodes: rewards [0, 0, 10] (3 steps, success) and [1, -0.25] (2 steps, collision)
    reward = np.array([0.0, 0.0, 10.0, 1.0, -0.25])
    episode = np.array([0, 0, 0, 1, 1])
    terminal = np.array([False, False, True, False, True])
    nxt = _js(5, 1, 0.0)._replace(robot=np.arange(5, dtype=np.float32)[:, None].repeat(5, 1))  # row id in s'
    return Collected(None, reward, nxt, terminal, None, episode, None, None, None)


def test_n_step_targets_closed_form():
    from mesa_deploy.learn.collect import n_step_transitions

    c = _n_step_case()
    g, nxt, term = n_step_transitions(c, 2, 0.9)
    np.testing.assert_allclose(g, [0.0, 9.0, 10.0, 1 - 0.225, -0.25])
    assert term.tolist() == [False, True, True, True, True]
    assert nxt.robot[:, 0].tolist() == [1, 2, 2, 4, 4]  # s_{t+2}: next_state of row t+1 (or the last row)
    g1, nxt1, term1 = n_step_transitions(c, 1, 0.9)  # n = 1 is TD(0): the rows as collected
    np.testing.assert_allclose(g1, c.reward)
    assert term1.tolist() == c.terminal.tolist() and nxt1.robot[:, 0].tolist() == [0, 1, 2, 3, 4]
    g_inf, _, t_inf = n_step_transitions(c, 50, 0.9)  # n beyond every episode: Monte-Carlo returns
    np.testing.assert_allclose(g_inf, monte_carlo_returns(c, 0.9))
    assert t_inf.all()


def test_n_step_refuses_cut_off_episodes():
    from mesa_deploy.learn.collect import n_step_transitions

    c = _n_step_case()
    c = c._replace(terminal=np.array([False, False, True, False, False]))
    with pytest.raises(ValueError, match="whole episodes"):
        n_step_transitions(c, 3, 0.9)


TINY = {
    "il_episodes": 6,
    "il_epochs": 2,
    "il_batch_size": 50,
    "rl_episodes": 8,
    "rl_warmup_episodes": 0,
    "updates_per_episode": 1,
    "parallel_episodes": 4,
    "val_episodes": 3,
    "val_interval_episodes": 4,
    "checkpoint_interval_episodes": 4,
    "target_update_episodes": 4,
    "memory_capacity": 5000,
    "threads": 1,
}


@pytest.mark.parametrize("policy", ["mesa", "sarl", "lstm_rl", "cadrl", "cam_rl"])
def test_tiny_training_run_of_every_policy(tmp_path, policy):
    cfg = TrainConfig(
        policy=policy, scenario=TrainConfig().scenario.__class__(name="circle-crossing", n_humans=3), **TINY
    )
    out = Trainer(cfg, tmp_path).run()
    with open(out / "log.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    phases = [r["phase"] for r in rows]
    assert phases.count("il") == 2 and "il_val" in phases and phases.count("rl") == 2
    assert all(np.isfinite(float(r["value_loss"])) for r in rows if r["phase"] == "il")
    assert (out / "curves.png").stat().st_size > 1000
    _net, meta = load_checkpoint(out / "best.pt", expected_policy=policy)
    assert meta is not None


def test_imitation_lowers_the_value_loss(tmp_path):
    cfg = TrainConfig(
        scenario=TrainConfig().scenario.__class__(name="circle-crossing", n_humans=3),
        **{**TINY, "il_episodes": 20, "il_epochs": 8, "rl_episodes": 0},
    )
    Trainer(cfg, tmp_path).run()
    with open(tmp_path / "log.csv", newline="") as f:
        il = [float(r["value_loss"]) for r in csv.DictReader(f) if r["phase"] == "il"]
    assert il[-1] < 0.5 * il[0]


def test_keep_validated_saves_every_validated_state(tmp_path):
    cfg = TrainConfig(
        scenario=TrainConfig().scenario.__class__(name="circle-crossing", n_humans=3),
        **{**TINY, "keep_validated": True},
    )
    out = Trainer(cfg, tmp_path).run()
    saved = sorted(p.name for p in out.glob("val_*.pt"))
    assert saved == ["val_00004.pt", "val_00008.pt"]
    last, _ = load_checkpoint(out / "last.pt", expected_policy="mesa")
    final, meta = load_checkpoint(out / "val_00008.pt", expected_policy="mesa")
    assert all(torch.equal(a, b) for a, b in zip(last.state_dict().values(), final.state_dict().values()))
    assert meta.config["rl_episode"] == 8


def test_select_scores_checkpoints_with_the_paper_reward(tmp_path, capsys):
    from mesa_deploy.learn.select import main as select_main
    from mesa_deploy.learn.select import score

    world = TrainConfig().world
    cfg = TrainConfig(
        scenario=TrainConfig().scenario.__class__(name="circle-crossing", n_humans=3),
        world=dataclasses.replace(world, reward=dataclasses.replace(world.reward, route_gain=1.0)),
        **{**TINY, "rl_episodes": 4},
    )
    out = Trainer(cfg, tmp_path).run()
    row = score(str(out / "last.pt"), 3)
    paper = validate(world, dataclasses.replace(cfg, world=world), load_checkpoint(out / "last.pt")[0], n=3)
    assert {k: row[k] for k in paper} == pytest.approx(paper, nan_ok=True)  # scored with the paper's reward
    trained = validate(cfg.world, cfg, load_checkpoint(out / "last.pt")[0], n=3)
    assert trained["val_return"] != pytest.approx(row["val_return"])  # ... not with the run's own
    assert (
        select_main(
            [str(out / "last.pt"), "--episodes", "3", "--workers", "1", "--json", str(tmp_path / "s.json")]
        )
        == 0
    )
    assert "last.pt" in capsys.readouterr().out and (tmp_path / "s.json").exists()
    with pytest.raises(SystemExit):
        select_main([str(tmp_path / "missing.pt")])


def test_model_card_ships_the_chosen_file_with_its_figures(tmp_path):
    import json

    from mesa_deploy.learn.model_card import write_card

    cfg = TrainConfig(
        scenario=TrainConfig().scenario.__class__(name="circle-crossing", n_humans=3),
        **{**TINY, "keep_validated": True},
    )
    out = Trainer(cfg, tmp_path / "run").run()
    sel = [
        {
            "checkpoint": "run/val_00004.pt",
            "rl_episode": 4,
            "episodes": 500,
            "val_sr": 0.987,
            "val_cr": 0.011,
            "val_to": 0.002,
            "val_time_s": 19.5,
            "val_return": 1.4,
        }
    ]
    (tmp_path / "sel.json").write_text(json.dumps(sel))
    dst = write_card(
        out,
        "tiny",
        "a note",
        tmp_path / "models",
        checkpoint=out / "val_00004.pt",
        chosen_by="the highest SR on 500 episodes",
        selection=tmp_path / "sel.json",
    )
    card = (dst / "README.md").read_text()
    _, shipped = load_checkpoint(dst / "best.pt")
    _, chosen = load_checkpoint(out / "val_00004.pt")
    assert shipped.weights_sha256 == chosen.weights_sha256 and shipped.weights_sha256[:16] in card
    assert "RL episode 4, chosen by the highest SR on 500 episodes" in card
    assert "| `run/val_00004.pt` | 4 | 0.987 | 0.011 | 0.002 | 19.50 | 1.400 |" in card
    assert "Candidates on 500 validation episodes" in card and "a note" in card


def test_tb3_preset_trains(tmp_path):
    cfg = TrainConfig(world=tb3_world(), scenario=tb3_scenario(), **{**TINY, "rl_episodes": 4})
    out = Trainer(cfg, tmp_path).run()
    net, _ = load_checkpoint(out / "last.pt", expected_policy="mesa")
    assert net.config.robot_dim == 6


@pytest.mark.slow
@pytest.mark.parametrize(
    "extra", [{}, {"rl_demo_fraction": 0.5, "explore_top_k": 3, "epsilon_start": 0.5, "rl_n_step": 4}]
)
def test_killed_run_resumes_to_the_same_weights(tmp_path, extra):
    cfg = TrainConfig(
        scenario=TrainConfig().scenario.__class__(name="circle-crossing", n_humans=3),
        **{**TINY, "rl_episodes": 16, **extra},
    )
    a = Trainer(cfg, tmp_path / "a")
    a.run()
    b = Trainer(cfg, tmp_path / "b")
    b.run(max_rounds=2)  # "killed" after 8 episodes, right after the checkpoint at episode 8
    assert b.rl_episode == 8
    del b
    c = Trainer(cfg, tmp_path / "b")
    c.run(resume=True)
    assert c.rl_episode == 16
    for (k, va), (_, vc) in zip(a.net.state_dict().items(), c.net.state_dict().items()):
        assert torch.equal(va, vc), k


def _circle3(**kw):
    return TrainConfig(
        scenario=TrainConfig().scenario.__class__(name="circle-crossing", n_humans=3), **{**TINY, **kw}
    )


def test_rl_batches_mix_demonstrations_with_their_returns(tmp_path):
    cfg = _circle3(rl_demo_fraction=0.3, rl_batch_size=50)
    t = Trainer(cfg, tmp_path)
    t.imitation()
    assert t.demo is not None and len(t.demo) > 0
    t.reinforcement(max_rounds=1)
    b = t.rl_batch()
    assert len(b.reward) == 50
    demo_part = slice(35, 50)  # round(0.3 * 50) = 15 demo rows after 35 RL rows
    assert b.terminal[demo_part].all() and (b.action[demo_part] == -1).all()
    assert np.isin(b.reward[demo_part], t.demo.reward[: len(t.demo)]).all()
    assert (b.action[:35] >= 0).all()  # RL rows carry the greedy lookahead label


def test_without_demo_fraction_no_demonstrations_are_kept(tmp_path):
    t = Trainer(_circle3(), tmp_path)
    t.imitation()
    assert t.demo is None
    t.reinforcement(max_rounds=1)
    assert len(t.rl_batch().reward) == TrainConfig().rl_batch_size


def test_top_k_exploration_only_picks_among_the_best_scores():
    from mesa_deploy.crowd.scenarios import ScenarioConfig, make_episode
    from mesa_deploy.crowd.world import WorldConfig, reset
    from mesa_deploy.policy.networks import make_network
    from mesa_deploy.policy.value_policy import ValuePolicy, action_space_for

    world = WorldConfig()
    state = reset(
        world, [make_episode(ScenarioConfig(name="circle-crossing", n_humans=4), s) for s in range(6)]
    )
    torch.manual_seed(0)
    pol = ValuePolicy(
        make_network("sarl"),
        action_space_for(world),
        epsilon=1.0,
        explore_top_k=3,
        rng=np.random.default_rng(1),
    )
    picks = []
    for _ in range(20):
        idx = pol.select(world, state)
        top = np.argsort(-pol.last.scores, axis=1, kind="stable")[:, :3]
        assert all(i in t for i, t in zip(idx, top))
        picks.append(idx)
    picks = np.stack(picks)  # (20, 6)
    assert all(len(np.unique(picks[:, b])) == 3 for b in range(6))  # it does explore all three


def test_init_checkpoint_is_the_starting_point(tmp_path):
    a = Trainer(_circle3(rl_episodes=0), tmp_path / "a")
    a.run()
    b = Trainer(
        _circle3(il_epochs=0, rl_episodes=0, init_checkpoint=str(tmp_path / "a" / "best.pt")), tmp_path / "b"
    )
    for (k, va), (_, vb) in zip(a.net.state_dict().items(), b.net.state_dict().items()):
        assert torch.equal(va, vb), k
    from mesa_deploy.errors import CheckpointError

    with pytest.raises(CheckpointError):
        Trainer(_circle3(policy="sarl", init_checkpoint=str(tmp_path / "a" / "best.pt")), tmp_path / "c")
