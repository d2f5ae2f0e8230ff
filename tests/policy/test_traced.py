"""Frozen TorchScript traces (mesa_deploy/policy/traced.py) give exactly the eager networks' numbers."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from mesa_deploy.crowd.scenarios import make_episode
from mesa_deploy.crowd.world import WorldConfig, reset, step
from mesa_deploy.policy.networks import NETWORKS, make_network
from mesa_deploy.policy.traced import TracedCall, TracedHead
from mesa_deploy.policy.value_policy import ValuePolicy, action_space_for


@pytest.mark.parametrize("name", sorted(NETWORKS))
@pytest.mark.parametrize("robot_dim", [5, 6])
def test_traced_value_is_bit_identical_to_the_eager_value(name: str, robot_dim: int) -> None:
    torch.manual_seed(11)
    net = make_network(name, robot_dim=robot_dim).eval()
    traced = TracedCall(net, "forward")
    g = torch.Generator().manual_seed(5)
    with torch.inference_mode():
        for b, n in ((81, 15), (1, 1), (81, 7), (3, 20)):
            for _ in range(2):  # the second round reuses the trace built by the first, on new values
                r, h = torch.rand(b, robot_dim, generator=g), torch.randn(b, n, 7, generator=g) * 3
                m = torch.ones(b, n, dtype=torch.bool)
                assert torch.equal(traced(r, h, m), net(r, h, m)), (name, b, n)
        assert traced.n_traces == 4
        m = torch.rand(4, 9, generator=g) < 0.6  # padded rows take the eager path: same answer, no new trace
        r, h = torch.rand(4, robot_dim, generator=g), torch.randn(4, 9, 7, generator=g)
        assert torch.equal(traced(r, h, m), net(r, h, m))
        empty = torch.zeros(2, 0, 7)
        assert torch.equal(
            traced(r[:2], empty, torch.zeros(2, 0, dtype=torch.bool)),
            net(r[:2], empty, torch.zeros(2, 0, dtype=torch.bool)),
        )
        assert traced.n_traces == 4


def test_traces_are_dropped_when_the_weights_change() -> None:
    torch.manual_seed(2)
    net = make_network("sarl").eval()
    traced = TracedCall(net, "forward")
    r, h, m = torch.rand(81, 5), torch.randn(81, 6, 7), torch.ones(81, 6, dtype=torch.bool)
    with torch.inference_mode():
        before = traced(r, h, m).clone()
    with torch.no_grad():
        next(p for name, p in net.named_parameters() if name.endswith("bias")).add_(0.5)
    with torch.inference_mode():
        after = traced(r, h, m)
        assert torch.equal(after, net(r, h, m))
        assert not torch.equal(after, before)


def test_warm_builds_the_traces_ahead() -> None:
    net = make_network("mesa", robot_dim=6).eval()
    traced = TracedCall(net, "forward")
    traced.warm(6, 81, range(4))
    assert traced.n_traces == 3  # n = 1, 2, 3 (no trace for an empty crowd)


def test_a_traced_value_policy_picks_the_same_actions() -> None:
    world = WorldConfig()
    net = make_network("mesa").eval()
    eager, traced = (
        ValuePolicy(net, action_space_for(world)),
        ValuePolicy(net, action_space_for(world), traced=True),
    )
    state = reset(world, [make_episode("grouped-10", s) for s in (0, 1)])
    for _ in range(6):
        a, b = eager.select(world, state), traced.select(world, state)
        np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(eager.last.scores, traced.last.scores)
        state, _ = step(world, state, eager(world, state))


def test_traced_head_equals_the_eager_head_and_follows_weight_changes():

    torch.manual_seed(3)
    net = make_network("mesa").eval()
    head = TracedHead(net)
    with torch.inference_mode():
        for b, n in ((1, 1), (1, 15), (3, 7), (1, 20)):
            r, h = torch.rand(b, 5), torch.randn(b, n, 7)
            m = torch.ones(b, n, dtype=torch.bool)
            for got, want in zip(head(r, h, m), net.forward_with_policy(r, h, m)):
                assert torch.equal(got, want), (b, n)
        m = torch.tensor([[True, True, False, True]])  # padding: the eager path, same answer
        r, h = torch.rand(1, 5), torch.randn(1, 4, 7)
        assert torch.equal(head(r, h, m)[1], net.forward_with_policy(r, h, m)[1])
        r, h, m = torch.rand(1, 5), torch.randn(1, 6, 7), torch.ones(1, 6, dtype=torch.bool)
        before = head(r, h, m)[1].clone()
    with torch.no_grad():
        net.policy_head.bias.add_(1.0)  # in-place change: the frozen trace must not be reused
    with torch.inference_mode():
        after = head(r, h, m)[1]
        assert torch.equal(after, net.forward_with_policy(r, h, m)[1])
        assert torch.allclose(after, before + 1.0, atol=1e-5)
