"""Single-layer bidirectional GRU over padded, prefix-compacted sequences, both directions in one pass.

Why not :class:`torch.nn.GRU` directly: on one CPU thread its bidirectional mode runs the two
directions one after the other (2N cell steps), and padded batches need ``pack_padded_sequence``;
per-step overhead dominates MeSA's decision latency. Here the two directions are ONE unidirectional
GRU of hidden size 2H whose weights are block-diagonal per gate (forward block, backward block, zeros
between), fed ``[x_t, x'_t]`` where ``x'`` is each row's real prefix reversed. Block-diagonal weights
keep the directions independent, so the maths is exactly that of a bidirectional GRU, in N native
steps. Padding stays at the end of both sequences, so it never reaches a real step (a forward RNN's
output at step t depends only on steps <= t) and no packing is needed.

Equations (Cho et al. 2014, PyTorch's gate layout ``r, z, n``), per direction and step::

    r = σ(W_ir x + b_ir + W_hr h + b_hr)      z = σ(W_iz x + b_iz + W_hz h + b_hz)
    n = tanh(W_in x + b_in + r ⊙ (W_hn h + b_hn))      h' = (1 - z) ⊙ n + z ⊙ h

The steps are written out (~10 tensor ops each) instead of calling ``aten::gru``, for one reason:
this CPU build's ``torch.tanh`` is not vectorised (float32: ~9 µs for the 81 x 40 candidate gate of
one lookahead step, ``torch.sigmoid`` ~2.4 µs). The candidate gate uses ``tanh(a) = 2σ(2a) - 1``, with
the factor 2 folded into that gate's rows of the weights and biases (an exact scaling in binary
floating point). The identity's absolute error is below 2e-7 in float32; the GRU's output stays within
1e-6 of a float64 GRU, and its gradients equal ``nn.GRU``'s (tested). Traced, on the lookahead's 81
candidates x 15 humans, the bi-GRU takes ~0.48 ms instead of ~0.65 ms and the whole MeSA value
1.58-1.65 ms instead of 1.80-1.84 ms (``tools/bench/network_latency.py``, "mesa value (traced)").
Outputs differ from ``aten::gru``'s by float rounding only.

Parameters use ``nn.GRU``'s per-direction layout stacked on a leading axis (0 forward, 1 backward):
``weight_ih (2, 3H, I)``, ``weight_hh (2, 3H, H)``, ``bias_ih (2, 3H)``, ``bias_hh (2, 3H)``;
:meth:`BiGRU.copy_from_torch` loads an ``nn.GRU(bidirectional=True)`` and the outputs agree to float
rounding (tested). The block-diagonal matrices are rebuilt from the parameters (~10 small ops) on
every call that records gradients, so gradients reach only the real blocks; without autograd
(``inference_mode``/``no_grad``) they are cached and rebuilt when a parameter changes (another
parameter object, a bumped in-place version counter or new storage: optimiser steps,
``load_state_dict``, ``.to()``, ``copy.deepcopy``).
"""

from __future__ import annotations

import math

import torch
from torch import nn

_MINUS_ONE, _TWO = torch.tensor(-1.0), torch.tensor(2.0)  # n = -1 + 2 σ(2a) as one op


def _gate_block_diag(w: torch.Tensor, hidden: int) -> torch.Tensor:
    """``(2, 3H, K)`` per-direction gate weights -> ``(6H, 2K)``: per gate ``[[W_f, 0], [0, W_b]]``."""
    k = w.shape[-1]
    fwd, bwd = w[0].reshape(3, hidden, k), w[1].reshape(3, hidden, k)
    zeros = w.new_zeros(3, hidden, k)
    top = torch.cat([fwd, zeros], dim=-1)  # rows of the forward half of each gate
    bottom = torch.cat([zeros, bwd], dim=-1)
    return torch.stack([top, bottom], dim=1).reshape(6 * hidden, 2 * k)


def _gate_interleave(b: torch.Tensor, hidden: int) -> torch.Tensor:
    """``(2, 3H)`` per-direction gate biases -> ``(6H,)``: per gate ``[b_f, b_b]``."""
    return torch.stack([b[0].reshape(3, hidden), b[1].reshape(3, hidden)], dim=1).reshape(6 * hidden)


class BiGRU(nn.Module):
    """Bidirectional single-layer GRU, zero initial state; ``forward(x, lengths) -> (B, N, 2H)``."""

    def __init__(self, input_size: int, hidden_size: int) -> None:
        super().__init__()
        i, h = input_size, hidden_size
        self.input_size, self.hidden_size = i, h
        self.weight_ih = nn.Parameter(torch.empty(2, 3 * h, i))
        self.weight_hh = nn.Parameter(torch.empty(2, 3 * h, h))
        self.bias_ih = nn.Parameter(torch.empty(2, 3 * h))
        self.bias_hh = nn.Parameter(torch.empty(2, 3 * h))
        bound = 1.0 / math.sqrt(h)  # nn.GRU's default init: U(-1/sqrt(H), 1/sqrt(H)) for every tensor
        for p in self.parameters():
            nn.init.uniform_(p, -bound, bound)
        # (parameter tensors, their (version, data_ptr, dtype), block-diagonal tensors); holding the parameter
        # objects themselves makes the identity check safe (their memory cannot be reused meanwhile)
        self._cache: (
            tuple[tuple[torch.Tensor, ...], tuple[tuple[int, int, torch.dtype], ...], list[torch.Tensor]]
            | None
        ) = None

    def _combined_params(self) -> list[torch.Tensor]:
        """``[W_ih (6H, 2I), W_hh (6H, 2H), b_ih (6H), b_hh (6H)]`` of the block-diagonal GRU."""
        own = (self.weight_ih, self.weight_hh, self.bias_ih, self.bias_hh)
        # no cache while autograd records, or for inference tensors (built in inference_mode: no version)
        recording = torch.is_grad_enabled() and any(p.requires_grad for p in own)
        if recording or any(p.is_inference() for p in own):
            self._cache = None
            return self._build()
        versions = tuple((p._version, p.data_ptr(), p.dtype) for p in own)  # .to() swaps .data in place
        cache = self._cache
        if cache is not None and all(a is b for a, b in zip(cache[0], own)) and cache[1] == versions:
            return cache[2]
        built = self._build()
        self._cache = (own, versions, built)
        return built

    def _build(self) -> list[torch.Tensor]:
        hid = self.hidden_size
        # rows of the candidate gate n (the last third) x 2: the loop evaluates tanh(a) as 2σ(2a) - 1
        scale = self.weight_ih.new_ones(6 * hid)
        scale[4 * hid :] = 2.0
        return [
            _gate_block_diag(self.weight_ih, hid) * scale.unsqueeze(1),
            _gate_block_diag(self.weight_hh, hid) * scale.unsqueeze(1),
            _gate_interleave(self.bias_ih, hid) * scale,
            _gate_interleave(self.bias_hh, hid) * scale,
        ]

    @torch.no_grad()
    def copy_from_torch(self, gru: nn.GRU) -> None:
        """Load the weights of a 1-layer ``nn.GRU(input_size, hidden_size, bidirectional=True)``."""
        for d, sfx in enumerate(("", "_reverse")):
            for name in ("weight_ih", "weight_hh", "bias_ih", "bias_hh"):
                getattr(self, name)[d].copy_(getattr(gru, f"{name}_l0{sfx}"))

    def forward(self, x: torch.Tensor, lengths: torch.Tensor | None = None) -> torch.Tensor:
        """Run both directions over each row's real prefix.

        Args:
            x: ``(B, N, I)``; real steps of row ``b`` are ``x[b, :lengths[b]]`` (prefix), rest padding.
            lengths: ``(B,)`` int64, or None when every row has ``N`` real steps.

        Returns:
            ``(B, N, 2H)``: ``[forward h_t, backward h_t]`` per step; entries at padded steps (and
            every entry of a length-0 row) are meaningless, callers mask them.
        """
        n = x.shape[1]
        hid = self.hidden_size
        if lengths is None:
            rev_index = None
            x_rev = x.flip(1)
        else:
            # Reverse each row's prefix, leave padding at the end: index t -> L-1-t (an involution).
            steps = torch.arange(n, device=x.device).unsqueeze(0)
            last = (lengths - 1).unsqueeze(1)
            rev_index = torch.where(steps <= last, last - steps, steps)
            x_rev = torch.gather(x, 1, rev_index.unsqueeze(-1).expand_as(x))
        out = self._run(torch.cat([x, x_rev], dim=-1))
        forward, backward = out[..., :hid], out[..., hid:]
        backward = (
            backward.flip(1)
            if rev_index is None
            else torch.gather(backward, 1, rev_index.unsqueeze(-1).expand_as(backward))
        )
        return torch.cat([forward, backward], dim=-1)

    def _run(self, x: torch.Tensor) -> torch.Tensor:
        """The combined GRU (hidden ``2H``, zero initial state) over ``x (B, N, 2I)`` -> ``(B, N, 2H)``."""
        w_ih, w_hh, b_ih, b_hh = self._combined_params()
        k = 2 * self.hidden_size  # one gate's width (both directions)
        # input part of every gate at every step at once, split into the r,z gates and the candidate n
        gi_rz, gi_n = nn.functional.linear(x, w_ih, b_ih).split([2 * k, k], dim=-1)
        w_hh_t = w_hh.t()
        h: torch.Tensor | None = None
        outs = []
        for t in range(x.shape[1]):
            if h is None:  # zero state: the recurrent part is its bias
                gh_rz, gh_n = b_hh[: 2 * k], b_hh[2 * k :]
            else:
                gh_rz, gh_n = torch.addmm(b_hh, h, w_hh_t).split([2 * k, k], dim=1)
            r, z = torch.sigmoid(gi_rz[:, t] + gh_rz).chunk(2, dim=1)
            s = torch.sigmoid(torch.addcmul(gi_n[:, t], r, gh_n))  # σ(2a), a the candidate's input
            n = torch.addcmul(_MINUS_ONE, s, _TWO)  # 2σ(2a) - 1 = tanh(a)
            h = n - z * n if h is None else torch.lerp(n, h, z)  # (1 - z) n + z h
            outs.append(h)
        return torch.stack(outs, dim=1)
