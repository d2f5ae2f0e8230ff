"""MeSA's one-pass head distilled from the lookahead: the value stays bit for bit, the head learns, DAgger
labels the head's own states, the wider heads load, train and keep old checkpoints loadable."""

from pathlib import Path

import numpy as np
import pytest
import torch

from mesa_deploy.crowd.scenarios import ScenarioConfig
from mesa_deploy.learn.collect import collect
from mesa_deploy.learn.config import TrainConfig
from mesa_deploy.learn.distill import Rows, distill_head, drive, fit, head_loss, main, make_student
from mesa_deploy.policy.checkpoint import load_checkpoint, save_checkpoint, weights_sha256
from mesa_deploy.policy.networks import make_network
from mesa_deploy.policy.value_policy import ValuePolicy, action_space_for, to_tensors

SHIPPED = Path(__file__).resolve().parents[2] / "mesa_deploy" / "models" / "mesa" / "best.pt"
WORLD = TrainConfig().world
CIRCLE3 = ScenarioConfig(name="circle-crossing", n_humans=3)


# weights_sha256 of the value's tensors (all but policy_*) of the RL checkpoint the shipped head was distilled
# from (RL episode 640 of run 4, mesa_deploy/models/mesa/README.md)
VALUE_SHA256 = "12c8e3ea73a604b12882dd33ae55ec7a59f3f9545b98d058c1c9c36ac6db5c9e"


def test_the_shipped_checkpoints_value_is_the_lookahead_checkpoints():
    shipped = torch.load(SHIPPED, weights_only=True)["weights"]
    value = {k: v for k, v in shipped.items() if not k.startswith("policy_")}
    assert weights_sha256(value) == VALUE_SHA256


def _old_format(tmp_path):
    """The shipped value in a checkpoint written before the head fields existed (one linear head)."""
    shipped = torch.load(SHIPPED, weights_only=True)
    raw = dict(shipped, network_config=dict(shipped["network_config"]))
    raw["network_config"].pop("head_hidden"), raw["network_config"].pop("head_encoder")
    linear = make_network("mesa").state_dict()
    raw["weights"] = {k: v for k, v in shipped["weights"].items() if not k.startswith("policy_")}
    raw["weights"].update({k: v for k, v in linear.items() if k.startswith("policy_head.")})
    raw["weights_sha256"] = weights_sha256(raw["weights"])
    path = tmp_path / "old.pt"
    torch.save(raw, path)
    return path


def _inputs(n=6, humans=4, seed=0):
    g = torch.Generator().manual_seed(seed)
    return (
        torch.randn(n, 5, generator=g),
        torch.randn(n, humans, 7, generator=g),
        torch.ones(n, humans).bool(),
    )


def test_head_distillation_keeps_the_value_and_learns_the_lookahead():
    torch.manual_seed(0)
    net = make_network("mesa")
    student = distill_head(net, WORLD, CIRCLE3, list(range(8)), epochs=100, lr=1e-2)
    teacher = ValuePolicy(net, action_space_for(WORLD))
    c = collect(WORLD, CIRCLE3, list(range(8)), teacher, lambda w, s, a: teacher.last.best)
    x = to_tensors(c.state)
    with torch.no_grad():
        assert torch.equal(student(*x), net(*x))  # value (and so the lookahead) untouched
        before = (net.forward_with_policy(*x)[1].argmax(-1).numpy() == c.action).mean()
        after = (student.forward_with_policy(*x)[1].argmax(-1).numpy() == c.action).mean()
    majority = np.bincount(c.action).max() / len(c.action)  # always answering the commonest label
    assert after > before and after >= majority, (before, after, majority)


def test_dagger_rounds_label_the_heads_own_states_with_the_lookahead():
    torch.manual_seed(0)
    # the shipped value network: an untrained trunk's features hardly vary, no linear head separates them
    net, _ = load_checkpoint(SHIPPED)
    teacher = ValuePolicy(net, action_space_for(WORLD))
    plain = distill_head(net, WORLD, CIRCLE3, list(range(6)), epochs=60, lr=1e-2)
    dag = distill_head(net, WORLD, CIRCLE3, list(range(6)), epochs=60, lr=1e-2, dagger_seeds=[[6, 7, 8]])
    # the DAgger round's data: the states the plain head drives into, each labelled by the lookahead there
    rows = Rows()
    r = drive(WORLD, CIRCLE3, [6, 7, 8], teacher, plain, rows)
    robot, humans, mask, scores = rows.tensors()
    own = collect(
        WORLD,
        CIRCLE3,
        [6, 7, 8],
        ValuePolicy(plain, teacher.space, mode="head"),
        lambda w, s, a: teacher.select(w, s),
    )
    assert len(robot) == r["states"] == len(own.action)
    assert np.array_equal(np.sort(robot.numpy(), 0), np.sort(own.state.robot, 0))  # same states
    assert np.array_equal(np.sort(scores.argmax(-1).numpy()), np.sort(own.action))  # lookahead labels
    with torch.no_grad():
        agree_plain = (
            (plain.policy_logits(robot, humans, mask).argmax(-1) == scores.argmax(-1)).float().mean()
        )
        agree_dag = (dag.policy_logits(robot, humans, mask).argmax(-1) == scores.argmax(-1)).float().mean()
        assert torch.equal(dag(robot, humans, mask), net(robot, humans, mask))  # value untouched by DAgger
    assert abs(float(agree_plain) - r["agreement"]) < 1e-6
    # trained on them, the DAgger head agrees more with the lookahead on the states the plain head reaches
    assert agree_dag > agree_plain, (agree_plain, agree_dag)


def test_a_head_encoder_starts_as_the_value_trunk_and_trains_without_touching_the_value(tmp_path):
    torch.manual_seed(0)
    net, _ = load_checkpoint(_old_format(tmp_path))  # an old-format checkpoint: no head fields, linear head
    assert net.policy_encoder is None and not net.config.head_hidden
    x = _inputs()
    enc = make_student(net, (), True)
    with torch.no_grad():  # own trunk copied from the value's, same linear head: the same logits
        assert torch.equal(enc.policy_logits(*x), net.policy_logits(*x))
    student = make_student(net, (32,), True)
    trainable = {n for n, p in student.named_parameters() if p.requires_grad}
    assert trainable and all(n.startswith(("policy_head.", "policy_encoder.")) for n in trainable)
    # a tiny case: fit random soft targets; the loss falls and the value's tensors stay bit for bit
    g = torch.Generator().manual_seed(1)
    robot, humans, mask = _inputs(16, 3, seed=2)
    scores = torch.randn(16, 81, generator=g)
    opt = torch.optim.Adam([p for p in student.parameters() if p.requires_grad], lr=1e-2)
    data = (robot, humans, mask, scores)
    first = fit(student, data, opt, epochs=1, batch_size=16, temperature=0.5, gen=g)
    last = fit(student, data, opt, epochs=15, batch_size=16, temperature=0.5, gen=g)
    assert last < first - 0.5, (first, last)
    before = net.state_dict()
    for k, v in student.state_dict().items():
        if not k.startswith(("policy_head.", "policy_encoder.")):
            assert torch.equal(v, before[k]), k
    with torch.no_grad():
        assert torch.equal(student(robot, humans, mask), net(robot, humans, mask))


def test_wider_heads_round_trip_through_checkpoints_and_old_ones_still_load(tmp_path):
    net, meta = load_checkpoint(_old_format(tmp_path))
    assert "head_encoder" not in meta.network_config  # written before the head fields existed
    shipped, _ = load_checkpoint(SHIPPED)  # the shipped head has its own trunk; its value is the same
    x = _inputs()
    with torch.no_grad():
        assert torch.equal(shipped(*x), net(*x))
    student = make_student(net, (16, 8), True)
    save_checkpoint(tmp_path / "h.pt", student, policy_name="mesa", config={})
    back, bmeta = load_checkpoint(tmp_path / "h.pt", expected_policy="mesa")
    assert bmeta.network_config["head_hidden"] == [16, 8] and bmeta.network_config["head_encoder"] is True
    with torch.no_grad():
        assert torch.equal(back.policy_logits(*x), student.policy_logits(*x))
        v, logits = back.forward_with_policy(*x)
        assert torch.equal(v, net(*x)) and torch.equal(logits, student.policy_logits(*x))
    head = ValuePolicy(back, action_space_for(WORLD), mode="head")  # traced one-pass mode
    with torch.inference_mode():
        assert torch.equal(head._head(*x), student.policy_logits(*x))


def test_soft_targets_are_minimised_at_the_scaled_scores_and_hard_targets_at_the_argmax():
    g = torch.Generator().manual_seed(0)
    scores = torch.randn(5, 81, generator=g)
    t = 0.1
    logits = (scores / t).clone().requires_grad_(True)
    head_loss(logits, scores, t).backward()
    assert float(logits.grad.abs().max()) < 1e-6  # ∂/∂logits = softmax(logits) − softmax(Q/T) = 0
    ce = torch.nn.functional.cross_entropy(scores, scores.argmax(-1))
    assert torch.allclose(head_loss(scores, scores, 0.0), ce)
    # a mistake that loses little value costs less than one that loses much (soft targets)
    q = torch.tensor([[1.0, 0.98, 0.0]])
    near, far = torch.tensor([[0.0, 5.0, 0.0]]), torch.tensor([[0.0, 0.0, 5.0]])
    assert head_loss(near, q, 0.05) < head_loss(far, q, 0.05)
    # the regret term adds exactly the expected value lost by the head's softmax policy
    for logits in (near, far):
        lost = (torch.softmax(logits, -1) * (q.max() - q)).sum()
        assert torch.allclose(head_loss(logits, q, 0.05, 2.0) - head_loss(logits, q, 0.05), 2 * lost)


def test_cli_rejects_bad_head_options(capsys):
    for args in (
        ["--humans", "15-10"],
        ["--hidden", "a,b"],
        ["--temperature", "-1"],
        ["--init-rows", "x.npz"],
    ):
        with pytest.raises(SystemExit) as exc:
            main([str(SHIPPED), "/nonexistent/x.pt", *args])
        assert exc.value.code == 2
        assert "error:" in capsys.readouterr().err
