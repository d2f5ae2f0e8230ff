"""MeSA value/policy network (paper §III-B, Fig. 2).

Data flow, shapes for a batch of ``B`` joint states with ``N`` (padded) humans:

1. Humans ``S_ih`` ``(B, N, 7)`` -> bidirectional GRU (input 7, hidden 20, paper §III-B) ->
   ``Ŝ_ih`` ``(B, N, 40)`` (forward and backward hidden states concatenated per human).
2. Robot ``S_r`` ``(B, R)`` -> "a separate GRU layer" -> ``Ŝ_r`` ``(B, 40)``. Our reading: the robot
   state is a length-1 sequence with zero initial hidden state, so this GRU is a gated nonlinear layer
   ``h = (1 - z) ⊙ n`` (implemented with :class:`torch.nn.GRUCell`, the same maths as ``nn.GRU`` on one
   step; no state is carried between decisions, so the network is a pure function of the joint state).
   Hidden size 40 (config ``robot_hidden``) so that ``Ŝ_r`` has the width of each ``Ŝ_ih``: the paper
   says the robot vector is "expanded to match the size of ``Ŝ_h``", which holds for both readings
   (repeat over humans, equal width) and gives the concatenation two halves of equal size.
3. ``[Ŝ_r, Ŝ_ih]`` ``(B, N, 80)`` -> φ_f (150-100, ReLU between) -> interaction vectors ``f_i`` (eq. 10);
   -> φ_τ (100-100-1) -> attention scores ``τ_i`` (eq. 11). Sizes follow SARL's mlp1 / attention.
4. Masked softmax over real humans; crowd feature ``c = Σ softmax(τ)_i f_i`` ``(B, 100)`` (eq. 12).
5. ``[c, Ŝ_r]`` ``(B, 140)`` -> ϑ (150-100-100, ReLU after every layer) -> ``q`` (eq. 13).
6. ``V = Linear(100, 1)(q)`` (value, eq. 2) and ``logits = Linear(100, n_actions)(q)``; the paper's
   "softmax layer" gives ``π = softmax(logits)``. :meth:`MesaNetwork.forward_with_policy` returns the
   logits (apply ``softmax``/``log_softmax`` or ``argmax`` as needed; numerically safer for training).
   Two config fields widen the policy head only (the value path and its parameter names stay as above, so
   checkpoints without these fields load as before): ``head_hidden`` gives the head hidden layers (ReLU)
   instead of one linear layer, and ``head_encoder`` gives it its own copy of steps 1-5 (``policy_encoder``,
   the same layers as the value's trunk), so the one-pass head can be trained whole while the value, and
   with it the lookahead, stays fixed (:mod:`mesa_deploy.learn.distill`).

Order: humans arrive sorted by decreasing distance (farthest first, nearest last); the bi-GRU reads
that sequence, so the output depends on the order. "MeSA is invariant once sorted": any permutation
of the humans gives the same output after the caller's :func:`~.common.sort_by_distance` (tested).
Padding may sit anywhere (``mask``); real humans are compacted to a prefix, keeping their order,
and the bi-GRU (:class:`~.bigru.BiGRU`, both directions per step, equivalent to ``nn.GRU``) starts its
backward direction at each row's last real human, as ``pack_padded_sequence`` would.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from .bigru import BiGRU
from .common import (
    HUMAN_DIM,
    CrowdValueNetwork,
    check_positive_sizes,
    check_robot_dim,
    compact_prefix,
    joint_mlp,
    masked_softmax,
    mlp,
    pooled_joint_mlp,
    prepare_inputs,
    scatter_back,
)


@dataclass(frozen=True)
class MesaConfig:
    """Layer sizes of :class:`MesaNetwork` (paper §III-B; MLP sizes SARL-like, our choice)."""

    robot_dim: int = 5  # R: 5 holonomic [d_g, v_x, v_y, r_r, v_max], 6 unicycle (+ heading, rad)
    n_actions: int = 81  # policy head width: size of the discrete action space
    human_hidden: int = 20  # bi-GRU hidden per direction (paper: 20) -> Ŝ_ih has 2 * 20 = 40
    robot_hidden: int = 40  # robot GRU hidden -> Ŝ_r (our choice: width of Ŝ_ih)
    phi_f: tuple[int, ...] = (150, 100)  # φ_f: interaction vector f_i
    phi_tau: tuple[int, ...] = (100, 100)  # φ_τ hidden layers (a final 1-unit layer gives τ_i)
    vartheta: tuple[int, ...] = (150, 100, 100)  # ϑ: q
    head_hidden: tuple[int, ...] = ()  # policy head's hidden layers; () = one linear layer (the paper's)
    head_encoder: bool = False  # the policy head reads its own trunk copy instead of the value's q

    def __post_init__(self) -> None:
        check_robot_dim("MesaConfig", self.robot_dim)
        check_positive_sizes(
            "MesaConfig",
            n_actions=self.n_actions,
            human_hidden=self.human_hidden,
            robot_hidden=self.robot_hidden,
            phi_f=self.phi_f,
            phi_tau=self.phi_tau,
            vartheta=self.vartheta,
        )
        if self.head_hidden:
            check_positive_sizes("MesaConfig", head_hidden=self.head_hidden)


def _add_trunk_layers(module: nn.Module, c: MesaConfig) -> None:
    """Steps 1-5's layers on ``module`` (``human_gru``, ``robot_gru``, ``phi_f``, ``phi_tau``, ``vartheta``),
    created in this order so a seeded network initialises the same way."""
    module.human_gru = BiGRU(HUMAN_DIM, c.human_hidden)
    module.robot_gru = nn.GRUCell(c.robot_dim, c.robot_hidden)
    pair = c.robot_hidden + 2 * c.human_hidden
    module.phi_f = mlp(pair, c.phi_f, last_relu=False)
    module.phi_tau = mlp(pair, (*c.phi_tau, 1), last_relu=False)
    module.vartheta = mlp(c.phi_f[-1] + c.robot_hidden, c.vartheta, last_relu=True)


class MesaNetwork(CrowdValueNetwork):
    """MeSA: bi-GRU human memory + robot GRU + attention; value head and categorical policy head.

    ``forward(robot (B, R), humans (B, N, 7), mask (B, N)) -> value (B,)``;
    ``forward_with_policy(...) -> (value (B,), logits (B, n_actions))``. See the module docstring.
    """

    name = "mesa"
    config_cls = MesaConfig
    order_invariant = False
    config: MesaConfig

    def __init__(self, config: MesaConfig | None = None, **overrides: object) -> None:
        super().__init__(config, **overrides)
        c = self.config
        _add_trunk_layers(self, c)
        self.value_head = nn.Linear(c.vartheta[-1], 1)
        if c.head_hidden:
            self.policy_head = mlp(c.vartheta[-1], (*c.head_hidden, c.n_actions), last_relu=False)
        else:
            self.policy_head = nn.Linear(c.vartheta[-1], c.n_actions)
        self.policy_encoder = _HeadEncoder(c) if c.head_encoder else None

    @property
    def n_actions(self) -> int:
        return int(self.config.n_actions)

    def encode_humans(self, humans: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Bi-GRU over each row's real humans in their given order.

        Args:
            humans: ``(B, N, 7)`` with padded rows already zeroed; mask: ``(B, N)`` bool.

        Returns:
            ``(Ŝ_h, mask)``: ``(B, M, 2 * human_hidden)`` over the compacted humans and their ``(B, M)``
            mask (real humans first, order kept, see :func:`~.common.compact_prefix`).
        """
        humans, mask, lengths = compact_prefix(humans, mask)
        full = bool(mask.all())  # every row full (the lookahead case): plain flip for the backward pass
        return self.human_gru(humans, None if full else lengths), mask

    def _trunk(
        self, robot: torch.Tensor, humans: torch.Tensor, mask: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Shared part up to ``q`` (eqs. 10-13). Returns ``(q (B, Q), weights (B, M), compact mask)``."""
        humans, mask = prepare_inputs(self.name, self.robot_dim, robot, humans, mask)
        s_h, mask = self.encode_humans(humans, mask)
        s_r = self.robot_gru(robot)  # zero initial hidden state: one GRU step
        tau = joint_mlp(self.phi_tau, s_r, s_h).squeeze(-1)  # (B, M) eq. 11
        weights = masked_softmax(tau, mask)
        # eqs. 10 + 12: c = Σ softmax(τ)_i f_i, f_i = φ_f([Ŝ_r, Ŝ_ih]); φ_f's last layer after pooling
        crowd = pooled_joint_mlp(self.phi_f, weights, s_r, s_h)  # (B, F); 0 if no human
        q = self.vartheta(torch.cat([crowd, s_r], dim=-1))  # eq. 13
        return q, weights, mask

    def forward(self, robot: torch.Tensor, humans: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """Value ``V(S_j)`` ``(B,)`` of each joint state."""
        q, _, _ = self._trunk(robot, humans, mask)
        return self.value_head(q).squeeze(-1)

    def forward_with_policy(
        self, robot: torch.Tensor, humans: torch.Tensor, mask: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Value ``(B,)`` and policy logits ``(B, n_actions)``; ``π = softmax(logits, -1)``."""
        q, _, _ = self._trunk(robot, humans, mask)
        if self.policy_encoder is not None:
            return self.value_head(q).squeeze(-1), self.policy_logits(robot, humans, mask)
        return self.value_head(q).squeeze(-1), self.policy_head(q)

    def policy_logits(self, robot: torch.Tensor, humans: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """Policy logits ``(B, n_actions)`` alone (the one-pass mode needs no value)."""
        trunk = self._trunk if self.policy_encoder is None else self.policy_encoder._trunk
        q, _, _ = trunk(robot, humans, mask)
        return self.policy_head(q)

    def attention_weights(
        self, robot: torch.Tensor, humans: torch.Tensor, mask: torch.Tensor
    ) -> torch.Tensor:
        """Softmax attention ``(B, N)`` per input human (0 for padding), e.g. for visualisation."""
        _, weights, _ = self._trunk(robot, humans, mask)
        return scatter_back(weights, mask)


class _HeadEncoder(nn.Module):
    """The policy head's own trunk (``head_encoder``): the layers of steps 1-5, run by MeSA's trunk code."""

    name = MesaNetwork.name

    def __init__(self, c: MesaConfig) -> None:
        super().__init__()
        self.robot_dim = int(c.robot_dim)
        _add_trunk_layers(self, c)

    encode_humans = MesaNetwork.encode_humans
    _trunk = MesaNetwork._trunk
