"""Batched episode collection for learning: run a robot policy on many seeded episodes at once and keep
the joint-state transitions (s, r, s', terminal, action label) of every live step."""

from __future__ import annotations

import itertools
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from ..crowd.scenarios import ScenarioConfig, make_episode
from ..crowd.world import COLLISION, RUNNING, SUCCESS, TIMEOUT, CrowdState, WorldConfig, reset, step
from ..policy.joint_state import JointState
from ..policy.lookahead import current_joint_state

LabelFn = Callable[[WorldConfig, CrowdState, np.ndarray], np.ndarray]


class Collected(NamedTuple):
    state: JointState  # (K, ...) states of live steps, episode-major then time
    reward: np.ndarray  # (K,)
    next_state: JointState
    terminal: np.ndarray  # (K,) the episode ended at this step
    action: np.ndarray  # (K,) action label
    episode: np.ndarray  # (K,) index into seeds
    outcome: np.ndarray  # (E,) per episode
    time_s: np.ndarray  # (E,)
    ret: np.ndarray  # (E,) discounted return from the start


def collect(
    cfg: WorldConfig, scenario: ScenarioConfig, seeds: list[int], policy, label_fn: LabelFn
) -> Collected:
    """Run ``policy`` (callable ``(cfg, state) -> action``) on ``seeds``; ``label_fn(cfg, state_before,
    env_action)`` gives the discrete action label (B,) of each decision."""
    state = reset(cfg, [make_episode(scenario, s) for s in seeds])
    B = state.batch_size
    steps: list[tuple] = []
    max_steps = int(np.ceil(state.time_limit_s.max() / cfg.dt_s)) + 1
    for _ in range(max_steps):
        alive = ~state.done
        if not alive.any():
            break
        js = current_joint_state(cfg, state)
        # decide only for running episodes (finished ones are frozen; deciding for them is wasted work)
        live = np.nonzero(alive)[0]
        sub = state if live.size == B else state.take(live)
        sub_action = policy(cfg, sub)
        action = np.zeros((B, 2))
        action[live] = sub_action
        label = np.full(B, -1, dtype=np.int64)
        label[live] = label_fn(cfg, sub, sub_action)
        state, info = step(cfg, state, action)
        njs = current_joint_state(cfg, state)
        steps.append((alive, js, info.reward, njs, info.newly_done, label))
    # reorder episode-major so Monte-Carlo returns can be computed per episode
    alive = np.stack([s[0] for s in steps])  # (T, B)
    b_of, t_of = np.nonzero(alive.T)  # episode-major: rows sorted by (episode, time)

    def gather(k: int) -> np.ndarray:
        return np.stack([s[k] for s in steps])[t_of, b_of]

    def gather_js(k: int) -> JointState:
        return JointState(
            *(np.stack([getattr(s[k], f) for s in steps])[t_of, b_of] for f in JointState._fields)
        )

    reward = gather(2)
    disc = cfg.step_discount
    rew_tb = np.stack([s[2] for s in steps])
    ret = (disc ** np.arange(rew_tb.shape[0]))[:, None] * rew_tb
    return Collected(
        state=gather_js(1),
        reward=reward,
        next_state=gather_js(3),
        terminal=gather(4),
        action=gather(5).astype(np.int64),
        episode=b_of,
        outcome=state.outcome.copy(),
        time_s=state.t_s.copy(),
        ret=ret.sum(axis=0),
    )


def monte_carlo_returns(c: Collected, discount: float) -> np.ndarray:
    """Per-row discounted return from that step to the episode's end (rows are episode-major)."""
    out = np.zeros_like(c.reward, dtype=np.float64)
    g = 0.0
    for k in range(len(c.reward) - 1, -1, -1):
        if k == len(c.reward) - 1 or c.episode[k + 1] != c.episode[k]:
            g = 0.0
        g = c.reward[k] + discount * g
        out[k] = g
    return out


def n_step_transitions(c: Collected, n: int, discount: float) -> tuple[np.ndarray, JointState, np.ndarray]:
    """n-step targets for every row (rows are episode-major, in time order).

    Row ``t`` gets ``R = Σ_{k<n} γ̄^k r_{t+k}`` (stopping at the episode's end), the state ``s_{t+n}`` and
    ``terminal = True`` when the episode ended within those ``n`` steps. The TD target is then
    ``R + γ̄^n V_target(s_{t+n})`` for non-terminal rows and ``R`` (a Monte-Carlo return) for terminal ones,
    so every non-terminal row bootstraps with the same factor ``γ̄^n``. ``n = 1`` gives the TD(0) rows back.

    Returns:
        ``(reward (K,), next_state (K, ...), terminal (K,) bool)``.
    """
    if n < 1:
        raise ValueError(f"n-step must be >= 1, got {n}")
    K = len(c.reward)
    ret = np.zeros(K, dtype=np.float64)
    last = np.arange(K)  # row whose next_state is s_{t+n} (or the episode's last row)
    term = np.zeros(K, dtype=bool)
    # end of each row's episode: rows [t, end) belong to the same episode
    starts = np.r_[True, c.episode[1:] != c.episode[:-1]]
    ends = np.zeros(K, dtype=np.int64)
    bounds = np.r_[np.nonzero(starts)[0], K]
    for a, b in itertools.pairwise(bounds):
        ends[a:b] = b
    for k in range(n):
        j = np.arange(K) + k
        ok = (j < ends) & ~term
        ret[ok] += discount**k * c.reward[j[ok]]
        last[ok] = j[ok]
        term[ok] |= c.terminal[j[ok]].astype(bool)
    nxt = JointState(*(getattr(c.next_state, f)[last] for f in JointState._fields))
    short = ~term & (last - np.arange(K) < n - 1)  # fewer than n steps left, yet no terminal: cut-off episode
    if short.any():
        raise ValueError("n-step targets need whole episodes (an episode ends without a terminal step)")
    return ret, nxt, term


def outcome_rates(outcome: np.ndarray) -> dict[str, float]:
    n = max(len(outcome), 1)
    return {
        "sr": float(np.sum(outcome == SUCCESS) / n),
        "cr": float(np.sum(outcome == COLLISION) / n),
        "to": float(np.sum(outcome == TIMEOUT) / n),
        "running": float(np.sum(outcome == RUNNING) / n),
    }
