"""MeSA's one-pass policy head through TorchScript traces: the same numbers with half the per-call overhead.

At batch 1 the head's cost is framework overhead (~40 small ops), not arithmetic, so a frozen
``torch.jit.trace`` of ``forward_with_policy`` halves it (``tools/bench/network_latency.py``: the
``mesa policy head (traced)`` row). A trace records one control-flow path, so traces are kept per input
shape and used only for full masks (every slot a real human: how the deployment state is packed); any
other mask runs the eager network. The weights are frozen into each trace, so traces are dropped when
any parameter changes (an optimiser step, ``load_state_dict``: their in-place version counters move).
"""

from __future__ import annotations

import warnings
from typing import Any

import torch
from torch import nn


class _Head(nn.Module):
    def __init__(self, network: nn.Module) -> None:
        super().__init__()
        self.network = network

    def forward(self, robot: torch.Tensor, humans: torch.Tensor, mask: torch.Tensor) -> Any:
        return self.network.forward_with_policy(robot, humans, mask)


class TracedHead:
    """``head(robot (B, R), humans (B, N, 7), mask (B, N)) -> (value (B,), logits (B, A))``, as
    ``network.forward_with_policy`` (bit-identical: tested)."""

    def __init__(self, network: nn.Module) -> None:
        if not hasattr(network, "forward_with_policy"):
            raise ValueError(f"{type(network).__name__} has no policy head")
        self.network = network
        self._traces: dict[tuple, Any] = {}
        self._versions: tuple[int, ...] = ()

    def _weights_version(self) -> tuple[int, ...]:
        return tuple(p._version for p in self.network.parameters())

    def __call__(self, robot: torch.Tensor, humans: torch.Tensor, mask: torch.Tensor) -> Any:
        if humans.shape[1] == 0 or not bool(mask.all()):
            return self.network.forward_with_policy(robot, humans, mask)
        versions = self._weights_version()
        if versions != self._versions:
            self._traces.clear()
            self._versions = versions
        key = (tuple(robot.shape), tuple(humans.shape), robot.dtype)
        fn = self._traces.get(key)
        if fn is None:
            fn = self._trace(robot, humans, mask)
            self._traces[key] = fn
        return fn(robot, humans, mask)

    def _trace(self, robot: torch.Tensor, humans: torch.Tensor, mask: torch.Tensor) -> Any:
        was_training = self.network.training
        self.network.eval()
        try:
            with torch.inference_mode(False), torch.no_grad(), warnings.catch_warnings():
                # the trace records the full-mask path on purpose (see module doc)
                warnings.simplefilter("ignore", torch.jit.TracerWarning)
                example = (robot.clone(), humans.clone(), mask.clone())  # not inference tensors
                traced = torch.jit.trace(_Head(self.network), example, check_trace=False)
                return torch.jit.freeze(traced.eval())
        finally:
            self.network.train(was_training)
