"""Value networks and MeSA's head through TorchScript traces: the same numbers, less per-call overhead.

A decision runs ~40 small tensor ops; at the lookahead's batch (81 candidates x 15 humans) and at the head's
batch of one, a good part of the cost is Python and dispatcher overhead, not arithmetic, and a
``torch.jit.trace`` removes much of it (``tools/bench/network_latency.py``: the ``(traced)`` rows).

The traces are not frozen: ``torch.jit.freeze`` constant-folds the weights and changes the float
rounding of some networks (CAM-RL, ~1e-8), so it would break the bit-identity below.

A trace records one control-flow path, so traces are kept per input shape and used only for full masks
(every slot a real human: how the lookahead and the deployment pack their states); any other mask runs the
eager network. The outputs are bit-identical to the eager network's (tested for every network). All
traces are dropped as soon as any parameter changes (an optimiser step, ``load_state_dict``: their
in-place version counters move; ``.to()``: their storage moves), so a trace never runs on weights it was
not checked against. Tracing costs 20-120 ms per
shape, so it pays only where the same shape recurs with the same weights (evaluation, deployment), not in
training collection, whose weights change every round: :class:`~.value_policy.ValuePolicy` traces only when
asked to (``traced=True``).
"""

from __future__ import annotations

import warnings
from typing import Any

import torch
from torch import nn

WARM_CALLS = 3  # calls per shape in warm(): the JIT's profiling runs + the optimised graph's first run


class _Method(nn.Module):
    def __init__(self, network: nn.Module, method: str) -> None:
        super().__init__()
        self.network = network
        self.method = method

    def forward(self, robot: torch.Tensor, humans: torch.Tensor, mask: torch.Tensor) -> Any:
        return getattr(self.network, self.method)(robot, humans, mask)


class TracedCall:
    """``call(robot (B, R), humans (B, N, 7), mask (B, N))`` = ``getattr(network, method)(...)``, traced per shape.

    Args:
        network: a crowd value network.
        method: ``"forward"`` (value ``(B,)``) or ``"forward_with_policy"`` (MeSA: value and logits).
    """

    def __init__(self, network: nn.Module, method: str = "forward") -> None:
        if not callable(getattr(network, method, None)):
            raise TypeError(f"{type(network).__name__} has no method {method!r}")
        self.network = network
        self.method = method
        self._bound = getattr(network, method)
        self._params = list(
            network.parameters()
        )  # the same objects for the module's life (updates are in place)
        self._traces: dict[tuple, Any] = {}
        self._versions: tuple[tuple[int, int], ...] = ()

    def _weights_version(self) -> tuple[tuple[int, int], ...]:
        return tuple((p._version, p.data_ptr()) for p in self._params)  # in-place updates and .data swaps

    @property
    def n_traces(self) -> int:
        return len(self._traces)

    def __call__(self, robot: torch.Tensor, humans: torch.Tensor, mask: torch.Tensor) -> Any:
        if humans.shape[1] == 0 or not bool(mask.all()):
            return self._bound(robot, humans, mask)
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

    def warm(self, robot_dim: int, batch: int, n_humans: range | tuple[int, ...]) -> None:
        """Build the traces for ``(batch, n)`` inputs, ``n`` in ``n_humans``, ahead of the first real call."""
        with torch.inference_mode():
            for n in n_humans:
                if n > 0:
                    args = (
                        torch.zeros(batch, robot_dim),
                        torch.zeros(batch, n, 7),
                        torch.ones(batch, n, dtype=torch.bool),
                    )
                    for _ in range(WARM_CALLS):  # TorchScript profiles, then optimises, on its first calls
                        self(*args)

    def _trace(self, robot: torch.Tensor, humans: torch.Tensor, mask: torch.Tensor) -> Any:
        was_training = self.network.training
        self.network.eval()
        try:
            with torch.inference_mode(False), torch.no_grad(), warnings.catch_warnings():
                # the trace records the full-mask path on purpose (see module doc)
                warnings.simplefilter("ignore", torch.jit.TracerWarning)
                # torch 2.13 marks torch.jit.trace deprecated in favour of torch.compile/export; it still
                # works, and neither replacement is cheaper at these sizes on CPU
                warnings.simplefilter("ignore", DeprecationWarning)
                example = (robot.clone(), humans.clone(), mask.clone())  # not inference tensors
                traced = torch.jit.trace(_Method(self.network, self.method), example, check_trace=False)
                return traced.eval()
        finally:
            self.network.train(was_training)


class TracedHead(TracedCall):
    """``head(robot, humans, mask) -> (value (B,), logits (B, A))``, as ``network.forward_with_policy``."""

    def __init__(self, network: nn.Module) -> None:
        if not hasattr(network, "forward_with_policy"):
            raise ValueError(f"{type(network).__name__} has no policy head")
        super().__init__(network, "forward_with_policy")
