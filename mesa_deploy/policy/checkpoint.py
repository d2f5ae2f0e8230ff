"""Checkpoints: network weights + full config + content hash, written atomically, validated on load.

File format (``torch.save`` of a plain dict, read back with ``torch.load(weights_only=True)``, so no
pickled classes and no code runs on load)::

    {
      "format": "mesa-deploy/checkpoint", "format_version": 1,
      "policy_name": str,            # what the user asks for, e.g. "mesa", "mesa-tb3", "sarl"
      "network_name": str,           # registry key of the network class (mesa_deploy.policy.networks)
      "network_config": dict,        # the network's frozen config as plain data (layer sizes, robot_dim)
      "config": dict,                # training / environment config handed to save_checkpoint
      "extra": dict,                 # anything else (epoch, seed, metrics, optimiser step ...)
      "weights": {name: tensor},     # state_dict, CPU, contiguous
      "weights_sha256": str,         # see weights_sha256()
    }

Errors on load are :class:`~mesa_deploy.errors.CheckpointError` and start with the file path; the
exact messages are listed in ``docs/policies.md`` and matched by the tests.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from ..errors import CheckpointError, ConfigError
from .networks import CrowdValueNetwork, network_class, network_name

FORMAT = "mesa-deploy/checkpoint"
FORMAT_VERSION = 1
_FIELDS = ("policy_name", "network_name", "network_config", "config", "extra", "weights", "weights_sha256")


@dataclass(frozen=True)
class CheckpointMeta:
    """Everything a checkpoint holds besides the weights."""

    path: str  # file it was read from
    policy_name: str
    network_name: str
    network_config: dict[str, Any]
    config: dict[str, Any]
    extra: dict[str, Any]
    weights_sha256: str  # hex digest, see weights_sha256()
    format_version: int


def weights_sha256(state: dict[str, torch.Tensor]) -> str:
    """SHA-256 over the weights in sorted-name order: name, dtype, shape, then the raw tensor bytes.

    Names, dtypes and shapes are included so that a renamed or reshaped tensor with the same bytes
    does not hash the same.
    """
    digest = hashlib.sha256()
    for name in sorted(state):
        tensor = state[name].detach().cpu().contiguous()
        digest.update(f"{name}|{tensor.dtype}|{tuple(tensor.shape)}|".encode())
        digest.update(tensor.view(torch.uint8).numpy().tobytes() if tensor.numel() else b"")
    return digest.hexdigest()


def non_finite_tensors(weights: dict[str, torch.Tensor]) -> list[str]:
    """Names of the floating-point tensors of ``weights`` holding a NaN or an infinity."""
    return [k for k, v in weights.items() if v.is_floating_point() and not bool(torch.isfinite(v).all())]


def _plain(value: Any, where: str) -> Any:
    """Config value -> plain data ``torch.load(weights_only=True)`` can read back (dataclasses -> dicts)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        value = dataclasses.asdict(value)
    if isinstance(value, dict):
        out = {}
        for key, item in value.items():
            if not isinstance(key, str):
                raise CheckpointError(f"{where}: key {key!r} must be a string")
            out[key] = _plain(item, f"{where}.{key}")
        return out
    if isinstance(value, (list, tuple)):
        return [_plain(item, f"{where}[{i}]") for i, item in enumerate(value)]
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, Path):
        return str(value)
    raise CheckpointError(f"{where}: value of type {type(value).__name__} cannot be stored (use plain data)")


def save_checkpoint(
    path: str | Path,
    network: CrowdValueNetwork,
    *,
    policy_name: str,
    config: dict[str, Any],
    extra: dict[str, Any] | None = None,
) -> str:
    """Write ``network``'s weights and configs to ``path`` atomically (temp file in the same folder, fsync,
    rename), creating parent folders.

    Args:
        path: destination file (conventionally ``*.pt``).
        network: a registered network (:data:`~mesa_deploy.policy.networks.NETWORKS`).
        policy_name: name stored for the ``expected_policy`` check on load.
        config: training / environment config (plain data or dataclasses).
        extra: optional plain-data metadata (epoch, seed, metrics).

    Returns:
        The weights' SHA-256 hex digest stored in the file.

    Raises:
        CheckpointError: a config value is not plain data, or the file cannot be written.
        ConfigError: ``network`` is not a registered network class.
    """
    path = Path(path)
    if not isinstance(policy_name, str) or not policy_name:
        raise CheckpointError(f"{path}: policy_name must be a non-empty string, got {policy_name!r}")
    weights = {k: v.detach().cpu().contiguous().clone() for k, v in network.state_dict().items()}
    bad = non_finite_tensors(weights)
    if bad:
        raise CheckpointError(f"{path}: not saved: non-finite weights (NaN or inf) in {bad[:5]}")
    digest = weights_sha256(weights)
    payload = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "policy_name": policy_name,
        "network_name": network_name(network),
        "network_config": network.config_dict(),
        "config": _plain(config, f"{path}: config"),
        "extra": _plain(extra or {}, f"{path}: extra"),
        "weights": weights,
        "weights_sha256": digest,
    }
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        raise CheckpointError(f"{path}: cannot write checkpoint ({exc.strerror or exc})") from exc
    try:
        with os.fdopen(fd, "wb") as f:
            torch.save(payload, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException as exc:
        Path(tmp).unlink(missing_ok=True)
        if isinstance(exc, OSError):
            raise CheckpointError(f"{path}: cannot write checkpoint ({exc.strerror or exc})") from exc
        raise
    return digest


def _read(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise CheckpointError(f"{path}: checkpoint file not found")
    try:
        raw = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises RuntimeError/UnpicklingError/EOFError/... for bad files
        raise CheckpointError(
            f"{path}: not a readable checkpoint (corrupt or truncated file): {type(exc).__name__}"
        ) from exc
    if not isinstance(raw, dict) or raw.get("format") != FORMAT:
        got = raw.get("format") if isinstance(raw, dict) else type(raw).__name__
        raise CheckpointError(
            f"{path}: not a mesa-deploy checkpoint (field 'format' = {got!r}, expected {FORMAT!r})"
        )
    if raw.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(
            f"{path}: unsupported format_version {raw.get('format_version')!r} (this build reads {FORMAT_VERSION})"
        )
    missing = [k for k in _FIELDS if k not in raw]
    if missing:
        raise CheckpointError(f"{path}: checkpoint field(s) {missing} missing")
    weights = raw["weights"]
    if not isinstance(weights, dict) or not all(isinstance(v, torch.Tensor) for v in weights.values()):
        raise CheckpointError(f"{path}: field 'weights' is not a mapping of tensors")
    return raw


def load_checkpoint(
    path: str | Path, expected_policy: str | None = None
) -> tuple[CrowdValueNetwork, CheckpointMeta]:
    """Read a checkpoint written by :func:`save_checkpoint`; rebuild the network and load its weights.

    Checks, in order: file exists; torch can read it; format and version; weight hash; policy name
    (when ``expected_policy`` is given); network name and config; weight names and shapes.

    Args:
        path: checkpoint file.
        expected_policy: if given, the stored ``policy_name`` must equal it.

    Returns:
        ``(network, meta)``: the network in eval mode on CPU, bit-exact weights; :class:`CheckpointMeta`.

    Raises:
        CheckpointError: any check fails; the message starts with the path and names what mismatched.
    """
    path = Path(path)
    raw = _read(path)
    weights: dict[str, torch.Tensor] = raw["weights"]
    digest = weights_sha256(weights)
    if digest != raw["weights_sha256"]:
        raise CheckpointError(
            f"{path}: weight hash mismatch (stored sha256 {str(raw['weights_sha256'])[:16]}, computed "
            f"{digest[:16]}): the file was modified or is corrupt"
        )
    if expected_policy is not None and raw["policy_name"] != expected_policy:
        raise CheckpointError(
            f"{path}: checkpoint is for policy {raw['policy_name']!r}, expected {expected_policy!r}"
        )
    try:
        cls = network_class(raw["network_name"])
        network = cls(**raw["network_config"])
    except (ConfigError, TypeError) as exc:
        raise CheckpointError(f"{path}: field 'network_name'/'network_config' is invalid: {exc}") from exc
    expected = network.state_dict()
    problems = []
    missing = sorted(set(expected) - set(weights))
    unexpected = sorted(set(weights) - set(expected))
    if missing:
        problems.append(f"missing {missing}")
    if unexpected:
        problems.append(f"unexpected {unexpected}")
    for name in sorted(set(expected) & set(weights)):
        want, got = expected[name], weights[name]
        if tuple(want.shape) != tuple(got.shape) or want.dtype != got.dtype:
            problems.append(
                f"'{name}' is {got.dtype} {tuple(got.shape)} in the file, {want.dtype} {tuple(want.shape)} in the network"
            )
    if problems:
        raise CheckpointError(
            f"{path}: weights do not match network {raw['network_name']!r} "
            f"(config {raw['network_config']}): " + "; ".join(problems)
        )
    bad = non_finite_tensors(weights)
    if bad:
        raise CheckpointError(f"{path}: non-finite weights (NaN or inf) in {bad[:5]}"
                              + (f" and {len(bad) - 5} more" if len(bad) > 5 else "") + "; the model is unusable")  # fmt: skip
    network.load_state_dict(weights, strict=True)
    network.eval()
    meta = CheckpointMeta(
        path=str(path),
        policy_name=raw["policy_name"],
        network_name=raw["network_name"],
        network_config=dict(raw["network_config"]),
        config=raw["config"],
        extra=raw["extra"],
        weights_sha256=digest,
        format_version=raw["format_version"],
    )
    return network, meta
