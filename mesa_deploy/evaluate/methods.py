"""The benchmark's methods: names, checkpoints, and policies whose per-episode actions never depend on the
batch they run in.

Names: the learned networks ``mesa, sarl, lstm_rl, cadrl, cam_rl`` (one-step lookahead, paper eq. 4), the
extra row ``mesa_head`` (MeSA's one-pass softmax policy head, shown as "mesa (head)"), and the non-learned
``orca``, ``social_force`` (and ``goal_seeker`` for tests).

Checkpoints: ``--checkpoint NAME=FILE`` wins; otherwise :func:`default_checkpoint` looks in the models folder
(``mesa_deploy/models``) for, in order, ``<net>-<scenario>/best.pt``, ``<net><suffix>/best.pt`` with the
scenario's suffix of :data:`MODEL_SUFFIX` (``-circle`` for circle-crossing, none for the grouped scenarios).

Determinism: a float32 network does not give bit-identical outputs for a row when the *other* rows of its
batch change (BLAS picks kernels by matrix size). :class:`EpisodewiseValuePolicy` therefore evaluates the
network on one episode's candidate block (A rows; one row in head mode) at a time, and
:class:`AliveOnly` hands the policy only the still-running episodes. The numbers of an episode are then a
function of its seed alone, whatever the chunking, the number of processes or the backend (on the same
CPU type and torch build, with one torch thread per worker). Measured cost: none for MeSA, ≈1.7× for the
small SARL/CADRL nets, whose batched lookahead is otherwise cheaper.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from ..crowd.world import CrowdState, WorldConfig
from ..errors import CheckpointError, ConfigError
from ..policy.actions import ActionSpace
from ..policy.joint_state import JointState, robot_dim
from ..policy.lookahead import current_joint_state, lookahead
from ..policy.traced import TracedCall, TracedHead
from ..policy.value_policy import action_space_for, to_tensors
from ..resources import models_dir

LEARNED = ("mesa", "sarl", "lstm_rl", "cadrl", "cam_rl")
HEAD = {"mesa_head": "mesa"}  # one-pass policy-head rows -> the network they use
NON_LEARNED = ("orca", "social_force", "goal_seeker")
METHODS = (*LEARNED, *HEAD, *NON_LEARNED)
LABELS = {
    "mesa": "MeSA",
    "mesa_head": "mesa (head)",
    "sarl": "SARL",
    "lstm_rl": "LSTM-RL",
    "cadrl": "CADRL",
    "cam_rl": "CAM-RL",
    "orca": "ORCA",
    "social_force": "Social force",
    "goal_seeker": "goal seeker",
}
MODEL_SUFFIX = {"circle-crossing": "-circle"}  # models folder naming per scenario (model cards)
DEFAULT_MODELS_DIR = models_dir()


def network_of(method: str) -> str | None:
    """Network name a method needs (None for the non-learned ones).

    Raises:
        ConfigError: unknown method (lists the valid ones).
    """
    if method in LEARNED:
        return method
    if method in HEAD:
        return HEAD[method]
    if method in NON_LEARNED:
        return None
    raise ConfigError(f"--policies: unknown method {method!r}; valid: {list(METHODS)}")


def default_checkpoint(method: str, scenario: str, models_dir: Path = DEFAULT_MODELS_DIR) -> Path | None:
    """The shipped checkpoint for ``method`` on ``scenario`` (see the module docstring), or None."""
    net = network_of(method)
    if net is None:
        return None
    for name in (f"{net}-{scenario}", f"{net}{MODEL_SUFFIX.get(scenario, '')}"):
        path = Path(models_dir) / name / "best.pt"
        if path.is_file():
            return path
    return None


@dataclass(frozen=True)
class MethodSpec:
    """A method to evaluate: its name and (learned) the checkpoint file; picklable, so workers rebuild it."""

    name: str
    checkpoint: str | None = None

    @property
    def label(self) -> str:
        return LABELS.get(self.name, self.name)


class EpisodewiseValuePolicy:
    """A value network as a robot policy, evaluated one episode at a time (see the module docstring).

    ``mode="lookahead"``: ``argmax_a R(s, a) + γ̄ V(s'_a)`` over the discrete action space (paper eq. 4,
    :func:`~mesa_deploy.policy.lookahead.lookahead`, identical choices to
    :class:`~mesa_deploy.policy.value_policy.ValuePolicy` up to float rounding); ``mode="head"``: argmax of
    MeSA's policy logits on the current joint state.
    """

    def __init__(self, network: torch.nn.Module, space: ActionSpace, mode: str = "lookahead"):
        if mode not in ("lookahead", "head"):
            raise ValueError(f"mode must be 'lookahead' or 'head', got {mode!r}")
        if mode == "head" and not hasattr(network, "forward_with_policy"):
            raise ConfigError(f"{type(network).__name__} has no policy head (mode 'head' needs MeSA)")
        self.network, self.space, self.mode = network.eval(), space, mode
        # frozen traces: bit-identical to the eager network (tests/policy/test_traced.py), less overhead
        self._value = TracedCall(self.network, "forward")
        self._head = TracedHead(self.network) if mode == "head" else None

    def _blockwise_value(self, js: JointState) -> np.ndarray:
        A = self.space.n
        out = np.empty(js.robot.shape[0])
        with torch.inference_mode():
            for i in range(0, js.robot.shape[0], A):
                block = JointState(js.robot[i : i + A], js.humans[i : i + A], js.mask[i : i + A])
                out[i : i + A] = self._value(*to_tensors(block)).double().numpy()
        return out

    def select(self, cfg: WorldConfig, state: CrowdState) -> np.ndarray:
        """Action indices (B,)."""
        if self.mode == "lookahead":
            return lookahead(cfg, self.space, state, self._blockwise_value).best
        js = current_joint_state(cfg, state)
        idx = np.empty(state.batch_size, dtype=np.int64)
        with torch.inference_mode():
            for b in range(state.batch_size):
                one = JointState(js.robot[b : b + 1], js.humans[b : b + 1], js.mask[b : b + 1])
                idx[b] = int(self._head(*to_tensors(one))[1].argmax(dim=-1)[0])
        return idx

    def __call__(self, cfg: WorldConfig, state: CrowdState) -> np.ndarray:
        return self.space.to_env(self.select(cfg, state), state.robot_pos, state.robot_goal)


class AliveOnly:
    """Wraps a robot policy so that it only sees the episodes still running (finished ones get action 0).

    Saves the policy's work on finished episodes and keeps a running episode's inputs independent of which
    other episodes have ended.
    """

    def __init__(self, policy):
        self.policy = policy

    def __call__(self, cfg: WorldConfig, state: CrowdState) -> np.ndarray:
        alive = np.flatnonzero(~state.done)
        action = np.zeros((state.batch_size, 2))
        if alive.size:
            action[alive] = self.policy(cfg, state.take(alive))
        return action


def build_policy(spec: MethodSpec, world: WorldConfig):
    """Robot policy ``policy(cfg, state) -> (B, 2)`` for ``spec`` in ``world``.

    Raises:
        ConfigError: unknown method, a learned method without a checkpoint, or a checkpoint for another
            robot (its robot-state width does not fit ``world``'s kinematics).
        CheckpointError: the checkpoint is missing, corrupt or for another network.
    """
    net_name = network_of(spec.name)
    if net_name is None:
        from ..policy.baselines import GoalSeeker, OrcaRobot, SocialForceRobot

        if spec.checkpoint is not None:
            raise ConfigError(
                f"method {spec.name!r} is not learned and takes no checkpoint (got {spec.checkpoint!r})"
            )
        return {"orca": OrcaRobot, "social_force": SocialForceRobot, "goal_seeker": GoalSeeker}[spec.name]()
    if spec.checkpoint is None:
        raise ConfigError(f"method {spec.name!r} needs a checkpoint (none given and none shipped)")
    from ..policy.checkpoint import load_checkpoint

    network, _ = load_checkpoint(spec.checkpoint, expected_policy=net_name)
    want = robot_dim(world.robot.kinematics)
    got = getattr(network.config, "robot_dim", want)
    if got != want:
        raise CheckpointError(
            f"{spec.checkpoint}: network robot_dim {got} does not fit the {world.robot.kinematics} robot "
            f"of this benchmark (robot_dim {want})"
        )
    return EpisodewiseValuePolicy(
        network, action_space_for(world), "head" if spec.name in HEAD else "lookahead"
    )
