"""Value networks: shapes, masks and padding, order (in)variance, equivalences, learning."""

from __future__ import annotations

import copy
import functools

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from torch import nn

from mesa_deploy.errors import ConfigError
from mesa_deploy.policy.networks import (
    NETWORKS,
    CadrlNetwork,
    MesaConfig,
    MesaNetwork,
    make_network,
    network_name,
    sort_by_distance,
)
from mesa_deploy.policy.networks.bigru import BiGRU
from mesa_deploy.policy.networks.common import joint_mlp, masked_softmax, mlp, pooled_joint_mlp, pooled_mlp

NAMES = sorted(NETWORKS)


@pytest.fixture(autouse=True, scope="module")
def _one_thread():
    """Tiny tensors: intra-op threads only add barrier waits (severe on a shared 2-core machine)."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


ORDER_FREE = [n for n in NAMES if NETWORKS[n].order_invariant]
ORDERED = [n for n in NAMES if not NETWORKS[n].order_invariant]


@functools.cache
def _cached_net(name: str) -> nn.Module:
    torch.manual_seed(0)
    return make_network(name).eval()


def _net(name: str, seed: int = 0, **kwargs: object) -> nn.Module:
    """Fresh network (seeded); the default one is built once and shared by read-only tests."""
    if seed == 0 and not kwargs:
        return _cached_net(name)
    torch.manual_seed(seed)
    return make_network(name, **kwargs).eval()


def _batch(b: int, n: int, seed: int, robot_dim: int = 5, p_real: float = 1.0):
    """Random joint states: humans within ~5 m, mask with probability p_real per slot."""
    g = torch.Generator().manual_seed(seed)
    robot = torch.rand(b, robot_dim, generator=g)
    humans = torch.randn(b, n, 7, generator=g) * 2.0
    humans[..., 5] = humans[..., :2].norm(dim=-1)  # d_i consistent with the position
    mask = torch.rand(b, n, generator=g) < p_real
    return robot, humans, mask


def test_registry_names_and_unknown_name_error() -> None:
    assert set(NETWORKS) == {"mesa", "sarl", "lstm_rl", "cadrl", "cam_rl"}
    for name in NAMES:
        assert network_name(make_network(name)) == name
    with pytest.raises(
        ConfigError, match=r"unknown network 'rnn'; valid: \['cadrl', 'cam_rl', 'lstm_rl', 'mesa', 'sarl'\]"
    ):
        make_network("rnn")


def test_config_errors_name_the_field() -> None:
    with pytest.raises(ConfigError, match=r"unknown field\(s\) \['hidden'\]"):
        make_network("sarl", hidden=3)
    with pytest.raises(ConfigError, match=r"field 'robot_dim' = 4 is not one of \[5, 6\]"):
        make_network("mesa", robot_dim=4)
    with pytest.raises(ConfigError, match=r"field 'phi_f' must be positive integer\(s\), got \(150, 0\)"):
        make_network("mesa", phi_f=(150, 0))
    with pytest.raises(ConfigError, match="must be a number|must be an integer"):
        make_network("lstm_rl", lstm_hidden="50")


def test_config_is_frozen_and_passed_through() -> None:
    net = MesaNetwork(MesaConfig(n_actions=25), robot_dim=6)
    assert net.config == MesaConfig(robot_dim=6, n_actions=25)
    assert net.policy_head.out_features == 25
    with pytest.raises(AttributeError):
        net.config.robot_dim = 5  # type: ignore[misc]


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("robot_dim", [5, 6])
def test_shapes_for_1_to_20_humans(name: str, robot_dim: int) -> None:
    net = _net(name, robot_dim=robot_dim)
    with torch.no_grad():
        for n in range(1, 21):
            for b in (1, 7):
                robot, humans, mask = _batch(b, n, seed=n * 10 + b, robot_dim=robot_dim, p_real=0.7)
                value = net(robot, humans, mask)
                assert value.shape == (b,) and value.dtype == torch.float32
                assert torch.isfinite(value).all()


def test_mesa_policy_head_shapes_and_value_consistency() -> None:
    net = _net("mesa", n_actions=33)
    robot, humans, mask = _batch(7, 9, seed=3, p_real=0.6)
    with torch.no_grad():
        value, logits = net.forward_with_policy(robot, humans, mask)
        assert value.shape == (7,) and logits.shape == (7, 33)
        assert torch.equal(value, net(robot, humans, mask))
        assert torch.isfinite(logits).all()
        assert torch.equal(net.policy_logits(robot, humans, mask), logits)  # the head mode's logits-only call


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("garbage", [1e30, float("nan"), float("inf"), -7.0])
def test_padding_garbage_does_not_change_output(name: str, garbage: float) -> None:
    net = _net(name)
    robot, humans, mask = _batch(7, 12, seed=5, p_real=0.6)
    mask[0] = False  # one empty row
    mask[1] = True  # one full row
    dirty = humans.clone()
    dirty[~mask] = garbage
    clean = humans.clone()
    clean[~mask] = 0.0
    with torch.no_grad():
        assert torch.equal(net(robot, dirty, mask), net(robot, clean, mask))


@pytest.mark.parametrize("name", NAMES)
def test_padding_position_and_amount_do_not_change_output(name: str) -> None:
    """Real humans [a, b, c] in this order: interleaved padding or extra padding gives the same value."""
    net = _net(name)
    robot, humans, _ = _batch(3, 3, seed=8)
    prefix = torch.ones(3, 3, dtype=torch.bool)
    spread = torch.full((3, 8, 7), 123.0)
    spread[:, [1, 4, 6]] = humans  # same order, padding in between and after
    spread_mask = torch.zeros(3, 8, dtype=torch.bool)
    spread_mask[:, [1, 4, 6]] = True
    with torch.no_grad():
        torch.testing.assert_close(
            net(robot, spread, spread_mask), net(robot, humans, prefix), rtol=0, atol=1e-6
        )


@pytest.mark.parametrize("name", NAMES)
def test_zero_humans_finite_and_consistent(name: str) -> None:
    net = _net(name)
    robot, humans, mask = _batch(4, 6, seed=9)
    mask[:] = False
    with torch.no_grad():
        v_masked = net(robot, humans, mask)
        v_empty = net(robot, torch.zeros(4, 0, 7), torch.zeros(4, 0, dtype=torch.bool))
    assert torch.isfinite(v_masked).all()
    assert torch.equal(v_masked, v_empty)


def test_cadrl_is_min_over_humans_and_absent_human_when_empty() -> None:
    net = _net("cadrl")
    assert isinstance(net, CadrlNetwork)
    robot, humans, mask = _batch(5, 6, seed=10, p_real=0.6)
    mask[0] = False
    with torch.no_grad():
        value = net(robot, humans, mask)
        for b in range(5):
            if mask[b].any():
                singles = [
                    net(robot[b : b + 1], humans[b : b + 1, i : i + 1], mask[b : b + 1, i : i + 1])
                    for i in torch.nonzero(mask[b]).flatten().tolist()
                ]
                torch.testing.assert_close(value[b], torch.cat(singles).min(), rtol=0, atol=1e-6)
        pairs = net.pair_values(robot, humans, mask)
        assert torch.equal(pairs[~mask], torch.full((int((~mask).sum()),), float("inf")))
        torch.testing.assert_close(value[1:], pairs[1:].min(dim=1).values, rtol=0, atol=0)
        absent = net.value_mlp(torch.cat([robot[0], net.absent_human]))
        torch.testing.assert_close(value[0], absent[0], rtol=0, atol=1e-6)


@pytest.mark.parametrize("name", NAMES)
def test_batched_with_padding_equals_row_by_row_without_padding(name: str) -> None:
    """Vectorised over rows with padding == a loop over rows, each with only its real humans."""
    net = _net(name)
    robot, humans, mask = _batch(6, 10, seed=11, p_real=0.55)
    mask[2] = True
    with torch.no_grad():
        batched = net(robot, humans, mask)
        for b in range(6):
            real = humans[b, mask[b]].unsqueeze(0)
            alone = net(robot[b : b + 1], real, torch.ones(real.shape[:2], dtype=torch.bool))
            torch.testing.assert_close(batched[b : b + 1], alone, rtol=0, atol=1e-5)


@settings(max_examples=12, deadline=None)
@given(n=st.integers(2, 12), data=st.data())
def test_sarl_and_cadrl_invariant_to_human_order(n: int, data: st.DataObject) -> None:
    perm = torch.tensor(data.draw(st.permutations(range(n))))
    robot, humans, mask = _batch(3, n, seed=n, p_real=0.8)
    for name in ORDER_FREE:
        net = _net(name)
        with torch.no_grad():
            torch.testing.assert_close(
                net(robot, humans[:, perm], mask[:, perm]), net(robot, humans, mask), rtol=0, atol=1e-6
            )


@settings(max_examples=12, deadline=None)
@given(n=st.integers(2, 12), data=st.data())
def test_ordered_networks_invariant_once_sorted(n: int, data: st.DataObject) -> None:
    """MeSA / LSTM-RL / CAM-RL: any input permutation, then the caller's sort -> the same output."""
    perm = torch.tensor(data.draw(st.permutations(range(n))))
    robot, humans, mask = _batch(3, n, seed=100 + n, p_real=0.8)
    sorted_h, sorted_m = sort_by_distance(humans, mask)
    resorted_h, resorted_m = sort_by_distance(humans[:, perm], mask[:, perm])
    for name in ORDERED:
        net = _net(name)
        with torch.no_grad():
            torch.testing.assert_close(
                net(robot, resorted_h, resorted_m), net(robot, sorted_h, sorted_m), rtol=0, atol=1e-6
            )


@pytest.mark.parametrize("name", ORDERED)
def test_ordered_networks_depend_on_order(name: str) -> None:
    net = _net(name)
    robot, humans, mask = _batch(4, 6, seed=12)
    sorted_h, sorted_m = sort_by_distance(humans, mask)
    with torch.no_grad():
        forward = net(robot, sorted_h, sorted_m)
        assert torch.equal(forward, net(robot, sorted_h.clone(), sorted_m.clone()))  # deterministic
        reversed_order = net(robot, sorted_h.flip(1), sorted_m.flip(1))
    assert (forward - reversed_order).abs().max() > 1e-5


@settings(max_examples=30, deadline=None)
@given(n=st.integers(0, 15), seed=st.integers(0, 1000))
def test_sort_by_distance_puts_farthest_first_padding_last(n: int, seed: int) -> None:
    _, humans, mask = _batch(2, n, seed=seed, p_real=0.7)
    s_h, s_m = sort_by_distance(humans, mask)
    for b in range(2):
        k = int(mask[b].sum())
        assert s_m[b, :k].all() and not s_m[b, k:].any()
        d = s_h[b, :k, 5]
        assert (d[:-1] >= d[1:]).all()
        assert torch.equal(torch.sort(d).values, torch.sort(humans[b, mask[b], 5]).values)


def test_masked_softmax_closed_form() -> None:
    scores = torch.tensor([[0.0, 0.0, 0.0, 5.0], [1.0, 2.0, 3.0, 4.0], [3.0, 3.0, 3.0, 3.0]])
    mask = torch.tensor([[True, True, True, False], [False, True, False, True], [False] * 4])
    w = masked_softmax(scores, mask)
    torch.testing.assert_close(w[0], torch.tensor([1 / 3, 1 / 3, 1 / 3, 0.0]))
    e = torch.exp(torch.tensor([2.0, 4.0]))
    torch.testing.assert_close(w[1], torch.tensor([0.0, e[0] / e.sum(), 0.0, e[1] / e.sum()]))
    assert torch.equal(w[2], torch.zeros(4))


def test_joint_mlp_equals_mlp_on_concatenation() -> None:
    torch.manual_seed(0)
    net = mlp(40 + 7, (30, 20, 1), last_relu=False)
    row, per_human = torch.randn(5, 40), torch.randn(5, 9, 7)
    plain = net(torch.cat([row.unsqueeze(1).expand(-1, 9, -1), per_human], dim=-1))
    torch.testing.assert_close(joint_mlp(net, row, per_human), plain, rtol=0, atol=1e-5)


@pytest.mark.parametrize("sizes", [(30, 20), (20,)])
def test_pooled_mlps_equal_pooling_after_the_mlp(sizes: tuple[int, ...]) -> None:
    """Last linear layer moved after the attention pooling: same result, empty rows give 0."""
    torch.manual_seed(2)
    net = mlp(40 + 7, sizes, last_relu=False)
    row, per_human = torch.randn(4, 40), torch.randn(4, 9, 7)
    mask = torch.rand(4, 9) < 0.6
    mask[0] = False
    weights = masked_softmax(torch.randn(4, 9), mask)
    joint = torch.cat([row.unsqueeze(1).expand(-1, 9, -1), per_human], dim=-1)
    expected = torch.bmm(weights.unsqueeze(1), net(joint)).squeeze(1)
    torch.testing.assert_close(pooled_joint_mlp(net, weights, row, per_human), expected, rtol=0, atol=1e-5)
    torch.testing.assert_close(pooled_mlp(net, weights, joint), expected, rtol=0, atol=1e-5)
    assert torch.equal(pooled_mlp(net, weights, joint)[0], torch.zeros(sizes[-1]))


@pytest.mark.parametrize("b", [1, 6])
def test_bigru_equals_torch_gru_full_and_packed(b: int) -> None:
    torch.manual_seed(1)
    ref = nn.GRU(7, 20, batch_first=True, bidirectional=True)
    ours = BiGRU(7, 20)
    ours.copy_from_torch(ref)
    x = torch.randn(b, 11, 7)
    with torch.no_grad():
        torch.testing.assert_close(ours(x), ref(x)[0], rtol=0, atol=1e-6)
        lengths = torch.randint(1, 12, (b,))
        packed = nn.utils.rnn.pack_padded_sequence(x, lengths, batch_first=True, enforce_sorted=False)
        expected, _ = nn.utils.rnn.pad_packed_sequence(ref(packed)[0], batch_first=True, total_length=11)
        got = ours(x, lengths)
    real = torch.arange(11).unsqueeze(0) < lengths.unsqueeze(1)
    torch.testing.assert_close(got[real], expected[real], rtol=0, atol=1e-6)


def test_bigru_is_as_accurate_as_torch_gru_against_float64() -> None:
    """The written-out loop (tanh as 2σ(2a) - 1) stays within float32 rounding of the exact GRU: its
    error against nn.GRU in float64 is below 1e-6 and of the order of aten::gru's own float32 error."""
    torch.manual_seed(2)
    ref = nn.GRU(7, 20, batch_first=True, bidirectional=True)
    ours = BiGRU(7, 20)
    ours.copy_from_torch(ref)
    x = torch.randn(81, 15, 7) * 2
    with torch.no_grad():
        exact = copy.deepcopy(ref).double()(x.double())[0]
        err_ours = (ours(x).double() - exact).abs().max().item()
        err_aten = (ref(x)[0].double() - exact).abs().max().item()
    assert err_ours < 1e-6 and err_ours < 4 * err_aten, (err_ours, err_aten)


def test_bigru_gradients_equal_torch_gru() -> None:
    """Training runs through the loop too: its gradients are nn.GRU's (full and padded batches)."""
    torch.manual_seed(3)
    ref = nn.GRU(7, 20, batch_first=True, bidirectional=True)
    ours = BiGRU(7, 20)
    ours.copy_from_torch(ref)
    x = torch.randn(6, 9, 7)
    lengths = torch.tensor([9, 3, 1, 9, 5, 7])
    weights = torch.randn(6, 9, 40)
    real = (torch.arange(9).unsqueeze(0) < lengths.unsqueeze(1)).unsqueeze(-1)
    (ours(x, lengths) * weights * real).sum().backward()
    packed = nn.utils.rnn.pack_padded_sequence(x, lengths, batch_first=True, enforce_sorted=False)
    out, _ = nn.utils.rnn.pad_packed_sequence(ref(packed)[0], batch_first=True, total_length=9)
    (out * weights * real).sum().backward()
    for d, sfx in enumerate(("", "_reverse")):
        for name in ("weight_ih", "weight_hh", "bias_ih", "bias_hh"):
            torch.testing.assert_close(getattr(ours, name).grad[d], getattr(ref, f"{name}_l0{sfx}").grad,
                                       rtol=0, atol=1e-5)  # fmt: skip


def test_bigru_weight_cache_follows_weight_changes() -> None:
    """The block-diagonal weights cached without autograd are rebuilt after load_state_dict / opt.step."""
    torch.manual_seed(4)
    a, b = BiGRU(7, 20), BiGRU(7, 20)
    x = torch.randn(3, 6, 7)
    with torch.no_grad():
        a(x)  # fills a's cache
        expected_b = b(x)
    a.load_state_dict(b.state_dict())
    with torch.inference_mode():
        assert torch.equal(a(x), expected_b)
    opt = torch.optim.SGD(a.parameters(), lr=0.1)
    a(x).square().sum().backward()
    opt.step()
    fresh = BiGRU(7, 20)
    fresh.load_state_dict(a.state_dict())
    with torch.no_grad():
        after = a(x)
        assert torch.equal(after, fresh(x))
        assert not torch.equal(after, expected_b)
        twin = copy.deepcopy(a)  # the trainer's target network
        torch.nn.init.zeros_(a.bias_hh)
        assert torch.equal(twin(x), after) and not torch.equal(a(x), after)
        a64 = a.double()  # .to() swaps .data of the same Parameter objects
        assert a64(x.double()).dtype == torch.float64
    with torch.inference_mode():  # parameters created here are inference tensors (no version counter)
        built_inside = BiGRU(7, 20)
        built_inside.load_state_dict(fresh.state_dict())
        assert torch.equal(built_inside(x), fresh(x))


def test_mesa_robot_gru_is_one_gru_step_from_zero_state() -> None:
    """Our reading of the "separate GRU layer": nn.GRU on a length-1 sequence, h0 = 0."""
    net = _net("mesa")
    assert isinstance(net, MesaNetwork)
    gru = nn.GRU(5, 40, batch_first=True)
    with torch.no_grad():
        for ours, theirs in (
            ("weight_ih", "weight_ih_l0"),
            ("weight_hh", "weight_hh_l0"),
            ("bias_ih", "bias_ih_l0"),
            ("bias_hh", "bias_hh_l0"),
        ):
            getattr(gru, theirs).copy_(getattr(net.robot_gru, ours))
        robot = torch.rand(4, 5)
        torch.testing.assert_close(net.robot_gru(robot), gru(robot.unsqueeze(1))[0][:, 0], rtol=0, atol=1e-6)


@pytest.mark.parametrize("name", ["mesa", "sarl", "cam_rl"])
def test_attention_weights_sum_to_one_over_real_humans(name: str) -> None:
    net = _net(name)
    robot, humans, mask = _batch(5, 8, seed=13, p_real=0.6)
    mask[0] = False
    mask[1, :3] = True
    with torch.no_grad():
        w = net.attention_weights(robot, humans, mask)
    assert w.shape == (5, 8)
    assert torch.equal(w[~mask], torch.zeros(int((~mask).sum())))
    torch.testing.assert_close(w[1:].sum(dim=1), torch.ones(4))
    assert torch.equal(w[0], torch.zeros(8))


@pytest.mark.parametrize("name", NAMES)
def test_gradient_step_lowers_mse(name: str) -> None:
    net = _net(name, seed=3).train()
    robot, humans, mask = _batch(16, 7, seed=14, p_real=0.7)
    mask[0] = False
    target = torch.linspace(-1.0, 1.0, 16)
    opt = torch.optim.SGD(net.parameters(), lr=0.01)
    losses = []
    for _ in range(3):
        opt.zero_grad()
        if isinstance(net, MesaNetwork):  # train both heads, as imitation + value learning will
            value, logits = net.forward_with_policy(robot, humans, mask)
            loss = nn.functional.mse_loss(value, target)
            loss_total = loss + nn.functional.cross_entropy(logits, torch.arange(16) % net.n_actions)
        else:
            loss = loss_total = nn.functional.mse_loss(net(robot, humans, mask), target)
        loss_total.backward()
        assert all(torch.isfinite(p.grad).all() for p in net.parameters() if p.grad is not None)
        opt.step()
        losses.append(loss.item())
    assert losses[1] < losses[0] and losses[2] < losses[1]


@pytest.mark.parametrize("name", NAMES)
def test_input_shape_errors(name: str) -> None:
    net = _net(name)
    robot, humans, mask = _batch(2, 3, seed=15)
    with pytest.raises(ValueError, match=r"robot must be \(B, 5\), got \(2, 6\)"):
        net(torch.zeros(2, 6), humans, mask)
    with pytest.raises(ValueError, match=r"humans must be \(B=2, N, 7\), got \(2, 3, 6\)"):
        net(robot, humans[..., :6], mask)
    with pytest.raises(ValueError, match="mask must be bool"):
        net(robot, humans, mask.float())


def test_sarl_attention_follows_a_permutation_of_humans() -> None:
    net = _net("sarl")
    robot, humans, mask = _batch(3, 7, seed=16, p_real=0.7)
    perm = torch.tensor([3, 0, 6, 1, 5, 2, 4])
    with torch.no_grad():
        w = net.attention_weights(robot, humans, mask)
        w_perm = net.attention_weights(robot, humans[:, perm], mask[:, perm])
    torch.testing.assert_close(w_perm, w[:, perm], rtol=0, atol=1e-6)
