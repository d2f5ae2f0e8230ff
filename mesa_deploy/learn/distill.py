"""Distil MeSA's one-pass policy head from its own lookahead (paper §III-B: a softmax policy output).

The lookahead (paper eq. 4) scores every one of the 81 actions with ``Q(s, a) = R(s, a) + γ̄ V(s'_a)``; the
head must pick the lookahead's choice from the current joint state in one pass of a network. Only the policy
head's parameters are trained, so the value — and therefore the lookahead policy — is bit-for-bit unchanged
(checked before the student is returned).

Head (``--hidden``, ``--encoder``; fields ``head_hidden`` / ``head_encoder`` of
:class:`~mesa_deploy.policy.networks.mesa.MesaConfig`): one linear layer on the value's frozen features ``q``
(the paper's head), hidden layers on ``q``, or its own copy of the trunk (bi-GRU, attention, ϑ), initialised
from the value's and trained with the head, so the head is free to encode what the choice needs.

Targets (``--temperature T``): ``T = 0`` is the cross-entropy to the lookahead's argmax; ``T > 0`` is the
cross-entropy to ``softmax(Q(s, ·) / T)``, so near-ties cost little and an action that loses much value
costs much.

States: greedy lookahead episodes (ε = 0) first; the states the lookahead visits are not the ones the head
meets when it drives (one wrong choice leads where the lookahead never goes, and the errors compound), so
``--dagger R`` adds R rounds of DAgger (Ross et al. 2011): the current head drives ``--episodes`` new
episodes, the lookahead labels every state the head reaches, the labels join the data set and the head is
trained further on all of it. ``--humans LO-HI`` draws each episode's crowd size from [LO, HI] (training
seeds only; the benchmark's test seeds and the validation seeds are never used for training).

``python -m mesa_deploy.learn.distill IN.pt OUT.pt [--episodes 500] [--epochs 5] [--dagger R]
[--hidden 256,256] [--encoder] [--temperature T] [--humans 10-15]``
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import time
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from ..crowd.presets import VAL_SEED_BASE
from ..crowd.scenarios import ScenarioConfig, make_episode
from ..crowd.world import WorldConfig, reset, step
from ..policy.checkpoint import load_checkpoint, save_checkpoint
from ..policy.lookahead import current_joint_state
from ..policy.value_policy import ValuePolicy, action_space_for, to_tensors
from .collect import outcome_rates
from .config import TrainConfig

HEAD_PREFIXES = ("policy_head.", "policy_encoder.")  # parameter names distillation may change


def is_head_param(name: str) -> bool:
    return name.startswith(HEAD_PREFIXES)


def make_student(net: torch.nn.Module, head_hidden: tuple[int, ...], head_encoder: bool) -> torch.nn.Module:
    """A copy of MeSA network ``net`` with the requested policy head; the value's weights copied unchanged.

    A new head encoder starts from the value's trunk; a head of the same shape as ``net``'s keeps its weights,
    any other head starts fresh. Only head parameters require gradients.
    """
    if not hasattr(net, "policy_head"):
        raise ValueError(f"{type(net).__name__} has no policy head to distil")
    cfg = dataclasses.replace(net.config, head_hidden=tuple(head_hidden), head_encoder=bool(head_encoder))
    if cfg == net.config:
        student = copy.deepcopy(net)
    else:
        student = type(net)(cfg)
        src = net.state_dict()
        keep = {k: v for k, v in src.items() if not is_head_param(k)}
        if cfg.head_hidden == net.config.head_hidden:
            keep.update({k: v for k, v in src.items() if k.startswith("policy_head.")})
        if cfg.head_encoder:
            trunk = net.policy_encoder if net.config.head_encoder else net
            enc = student.policy_encoder.state_dict()
            keep.update({f"policy_encoder.{k}": trunk.state_dict()[k] for k in enc})
        student.load_state_dict(keep, strict=False)
    for name, p in student.named_parameters():
        p.requires_grad_(is_head_param(name))
    return student


def value_unchanged(a: torch.nn.Module, b: torch.nn.Module) -> list[str]:
    """Names of the value's tensors (everything but the policy head) that differ between ``a`` and ``b``."""
    sa, sb = a.state_dict(), b.state_dict()
    names = sorted({k for k in (*sa, *sb) if not is_head_param(k)})
    return [k for k in names if k not in sa or k not in sb or not torch.equal(sa[k], sb[k])]


class Rows:
    """Labelled states: trunk inputs padded to a common crowd size, and the lookahead's scores over actions."""

    def __init__(self) -> None:
        self.parts: list[tuple[np.ndarray, ...]] = []

    @classmethod
    def load(cls, path: str) -> Rows:
        """Rows saved by ``distill_head(rows_file=...)``."""
        rows = cls()
        with np.load(path) as z:
            rows.add(z["robot"], z["humans"], z["mask"], z["scores"])
        return rows

    def add(self, robot: np.ndarray, humans: np.ndarray, mask: np.ndarray, scores: np.ndarray) -> None:
        self.parts.append((robot, humans, mask, scores.astype(np.float32)))

    def __len__(self) -> int:
        return sum(len(p[0]) for p in self.parts)

    def tensors(self) -> tuple[torch.Tensor, ...]:
        n = max(p[1].shape[1] for p in self.parts)
        pad = lambda a: np.pad(a, [(0, 0), (0, n - a.shape[1])] + [(0, 0)] * (a.ndim - 2))
        robot = np.concatenate([p[0] for p in self.parts])
        humans = np.concatenate([pad(p[1]) for p in self.parts])
        mask = np.concatenate([pad(p[2]) for p in self.parts])
        scores = np.concatenate([p[3] for p in self.parts])
        return tuple(torch.from_numpy(np.ascontiguousarray(a)) for a in (robot, humans, mask, scores))


def drive(
    world: WorldConfig,
    scenario: ScenarioConfig,
    seeds: list[int],
    teacher: ValuePolicy,
    head: torch.nn.Module | None,
    rows: Rows | None = None,
    chunk: int = 50,
    label_fraction: float = 1.0,
    rng: np.random.Generator | None = None,
) -> dict[str, Any]:
    """Run ``seeds``' episodes driven by the lookahead (``head=None``) or by ``head``'s argmax; with ``rows``,
    label the visited states with the lookahead's scores (when the head drives, each state with probability
    ``label_fraction``, drawn from ``rng``: consecutive states are much alike, and the lookahead is the cost).
    Returns the outcome rates, ``agreement`` (how often the head's choice is the lookahead's on the labelled
    states) and ``time_s`` of successes."""
    space = teacher.space
    rng = rng if rng is not None else np.random.default_rng(0)
    outcomes, times, agree, total = [], [], 0, 0
    for k in range(0, len(seeds), chunk):
        state = reset(world, [make_episode(scenario, s) for s in seeds[k : k + chunk]])
        while not state.done.all():
            live = np.nonzero(~state.done)[0]
            sub = state if live.size == state.batch_size else state.take(live)
            js = current_joint_state(world, sub)
            if head is None:
                idx = teacher.select(world, sub)
                pick = np.arange(len(idx))
            else:
                with torch.inference_mode():
                    idx = head.policy_logits(*to_tensors(js)).argmax(-1).numpy()
                pick = np.nonzero(rng.random(len(idx)) < label_fraction)[0] if rows is not None else []
                if len(pick):
                    teacher.select(world, sub if len(pick) == len(idx) else sub.take(pick))
            if rows is not None and len(pick):
                rows.add(js.robot[pick], js.humans[pick], js.mask[pick], teacher.last.scores)
                agree += int(np.sum(idx[pick] == teacher.last.best))
                total += len(pick)
            action = np.zeros((state.batch_size, 2))
            action[live] = space.to_env(idx, sub.robot_pos, sub.robot_goal)
            state, _ = step(world, state, action)
        outcomes.append(state.outcome.copy())
        times.append(state.t_s.copy())
    out, t = np.concatenate(outcomes), np.concatenate(times)
    rates = outcome_rates(out)
    succ = out == 1
    return {
        "sr": rates["sr"],
        "cr": rates["cr"],
        "to": rates["to"],
        "time_s": float(t[succ].mean()) if succ.any() else float("nan"),
        "agreement": agree / total if total else float("nan"),
        "states": total,
    }


def head_loss(
    logits: torch.Tensor, scores: torch.Tensor, temperature: float, regret_weight: float = 0.0
) -> torch.Tensor:
    """Cross-entropy of the head's logits to the lookahead's argmax (``temperature = 0``) or to
    ``softmax(scores / temperature)``, plus ``regret_weight`` times the value the head's softmax policy
    loses in expectation, ``Σ_a π(a) (max Q − Q(a))``: probability on an action that loses much value (a
    collision) costs in proportion to the loss, on a near-tie almost nothing."""
    logp = torch.log_softmax(logits, -1)
    if temperature <= 0:
        loss = torch.nn.functional.nll_loss(logp, scores.argmax(-1))
    else:
        target = torch.softmax(scores / temperature, -1)
        loss = -(target * logp).sum(-1).mean()
    if regret_weight > 0:
        regret = scores.max(-1, keepdim=True).values - scores
        loss = loss + regret_weight * (logp.exp() * regret).sum(-1).mean()
    return loss


def fit(
    student: torch.nn.Module,
    data: tuple[torch.Tensor, ...],
    opt: torch.optim.Optimizer,
    *,
    epochs: int,
    batch_size: int,
    temperature: float,
    gen: torch.Generator,
    regret_weight: float = 0.0,
) -> float:
    """``epochs`` passes over ``data`` (robot, humans, mask, scores); returns the last epoch's mean loss.
    With the value's trunk shared (no head encoder) its features are computed once."""
    robot, humans, mask, scores = data
    shared = student.policy_encoder is None
    if shared:
        with torch.no_grad():
            feats = torch.cat(
                [
                    student._trunk(robot[i : i + 4096], humans[i : i + 4096], mask[i : i + 4096])[0]
                    for i in range(0, len(robot), 4096)
                ]
            )
    student.train()
    mean = float("nan")
    for _ in range(epochs):
        perm = torch.randperm(len(robot), generator=gen)
        total, n = 0.0, 0
        for i in range(0, len(perm), batch_size):
            idx = perm[i : i + batch_size]
            if shared:
                logits = student.policy_head(feats[idx])
            else:
                logits = student.policy_logits(robot[idx], humans[idx], mask[idx])
            loss = head_loss(logits, scores[idx], temperature, regret_weight)
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(idx)
            n += len(idx)
        mean = total / max(n, 1)
    student.eval()
    return mean


def distill_head(
    net: torch.nn.Module,
    world: WorldConfig,
    scenario: ScenarioConfig,
    seeds: list[int],
    *,
    epochs: int = 5,
    batch_size: int = 128,
    lr: float = 1e-3,
    seed: int = 0,
    chunk: int = 50,
    dagger_seeds: list[list[int]] = (),
    head_hidden: tuple[int, ...] = (),
    head_encoder: bool = False,
    temperature: float = 0.0,
    regret_weight: float = 0.0,
    label_fraction: float = 1.0,
    log: list[dict[str, Any]] | None = None,
    rows_file: str | None = None,
    init_rows: Rows | None = None,
) -> torch.nn.Module:
    """Return a copy of ``net`` whose policy head imitates the lookahead on ``seeds``' greedy episodes, then
    on the states the head itself visits on each list of ``dagger_seeds`` (one DAgger round each).

    The optimiser and the head carry over between rounds; each round trains ``epochs`` passes over all labels
    so far. ``log`` (if given) receives one dict per round: the driving rates of that round's episodes, the
    head's agreement with the lookahead on them (before that round's training), the loss, the wall time.
    ``rows_file`` (if given) receives all labelled rows after each round (``.npz``). ``init_rows``: labels of
    an earlier run to start from (the lookahead's labels do not depend on who drove); with them and an empty
    ``seeds`` the head of ``net`` drives from the first round on (a continued run).
    """
    torch.manual_seed(seed)
    student = make_student(net, head_hidden, head_encoder)
    teacher = ValuePolicy(net, action_space_for(world))
    opt = torch.optim.Adam([p for p in student.parameters() if p.requires_grad], lr=lr)
    gen = torch.Generator().manual_seed(seed)
    rng = np.random.default_rng(seed)
    rows = init_rows if init_rows is not None else Rows()
    rounds = [(list(seeds), None, "lookahead labels")] if len(seeds) else []
    rounds += [(list(s), student, f"DAgger round {r + 1}") for r, s in enumerate(dagger_seeds)]
    for r, (round_seeds, head, desc) in enumerate(tqdm(rounds, desc="distil", unit="round", leave=False)):
        t0 = time.time()
        rates = drive(world, scenario, round_seeds, teacher, head, rows, chunk, label_fraction, rng)
        t1 = time.time()
        data = rows.tensors()
        if rows_file:
            np.savez(rows_file, **dict(zip(("robot", "humans", "mask", "scores"), (d.numpy() for d in data))))
        loss = fit(
            student,
            data,
            opt,
            epochs=epochs,
            batch_size=batch_size,
            temperature=temperature,
            gen=gen,
            regret_weight=regret_weight,
        )
        entry = {"round": r, "driver": "lookahead" if head is None else "head", **rates, "rows": len(rows)}
        entry.update(loss=loss, collect_s=t1 - t0, fit_s=time.time() - t1)
        if log is not None:
            log.append(entry)
        print(
            f"{desc}: {entry['driver']} drove SR {rates['sr']:.3f} CR {rates['cr']:.3f}, agreement "
            f"{rates['agreement']:.3f}, {len(rows)} rows, loss {loss:.4f}, "
            f"{entry['collect_s']:.0f} s + {entry['fit_s']:.0f} s",
            flush=True,
        )
    bad = value_unchanged(net, student)
    if bad:
        raise AssertionError(f"distillation changed the value's tensors {bad[:5]}")
    return student


def _ints(text: str) -> tuple[int, ...]:
    return tuple(int(v) for v in text.split(",") if v.strip()) if text.strip() else ()


def _humans(text: str) -> tuple[int, int] | None:
    if not text:
        return None
    lo, _, hi = text.partition("-")
    lo, hi = int(lo), int(hi or lo)
    if not 0 <= lo <= hi:
        raise ValueError(f"need 0 <= LO <= HI, got {text!r}")
    return lo, hi


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("src")
    ap.add_argument("dst")
    ap.add_argument("--episodes", type=int, default=500, help="episodes per round")
    ap.add_argument("--epochs", type=int, default=5, help="passes over all labels after each round")
    ap.add_argument(
        "--dagger",
        type=int,
        default=0,
        help="DAgger rounds after the first fit (head drives, lookahead labels)",
    )
    ap.add_argument("--hidden", default="", help="head hidden layer sizes, e.g. 256,256 (default: linear)")
    ap.add_argument("--encoder", action="store_true", help="the head gets its own trunk (from the value's)")
    ap.add_argument("--temperature", type=float, default=0.0, help="soft targets softmax(Q/T); 0: argmax")
    ap.add_argument(
        "--regret-weight", type=float, default=0.0, help="weight of the expected value lost, Σ π (max Q − Q)"
    )
    ap.add_argument("--humans", default="", help="crowd size per training episode drawn from LO-HI")
    ap.add_argument(
        "--label-fraction", type=float, default=1.0, help="share of the head's states the lookahead labels"
    )
    ap.add_argument("--rows", default="", help="save all labelled rows here (.npz) after every round")
    ap.add_argument(
        "--init-rows", default="", help="continue: start from these rows and IN's head, no lookahead round"
    )
    ap.add_argument(
        "--start-round",
        type=int,
        default=0,
        help="continue: the first DAgger round's index in the seed stream",
    )
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--batch-size", type=int, default=128)
    ap.add_argument("--val-episodes", type=int, default=200, help="head-driven validation episodes per size")
    a = ap.parse_args(argv)
    try:
        hidden, humans = _ints(a.hidden), _humans(a.humans)
    except ValueError as exc:
        ap.error(f"--hidden {a.hidden!r} / --humans {a.humans!r}: {exc}")
    if (
        a.episodes < 1
        or a.epochs < 1
        or a.dagger < 0
        or min(a.temperature, a.regret_weight, a.val_episodes) < 0
    ):
        ap.error(
            f"need --episodes >= 1, --epochs >= 1, --dagger >= 0, --temperature >= 0, --regret-weight >= 0, "
            f"--val-episodes >= 0; got {a.episodes}, {a.epochs}, {a.dagger}, {a.temperature}, "
            f"{a.regret_weight}, {a.val_episodes}"
        )
    if not 0 < a.label_fraction <= 1:
        ap.error(f"need 0 < --label-fraction <= 1, got {a.label_fraction}")
    torch.set_num_threads(1)
    net, meta = load_checkpoint(a.src)
    train = meta.config.get("train", {})
    cfg = TrainConfig()
    from .cli import _merge

    cfg = _merge(cfg, {k: v for k, v in train.items() if k in ("world", "scenario")}, a.src)
    # the lookahead the head imitates is the evaluated one: the paper's reward, not a training-time price
    world = dataclasses.replace(cfg.world, reward=type(cfg.world.reward)())
    scenario = cfg.scenario
    if humans is not None:
        scenario = dataclasses.replace(scenario, n_humans_min=humans[0], n_humans=humans[1])
    # a stream disjoint from IL/RL/val/test: rl_seed(900 000 + ...) lies beyond any RL run's episodes
    seeds = [cfg.rl_seed(900_000 + i) for i in range(a.episodes)] if not a.init_rows else []
    first = a.start_round or (1 if not a.init_rows else 0)
    if a.init_rows and a.start_round < 1:
        ap.error("--init-rows continues a run: give --start-round >= 1 (rounds before it were used)")
    dagger = [
        [cfg.rl_seed(900_000 + (first + r) * a.episodes + i) for i in range(a.episodes)]
        for r in range(a.dagger)
    ]
    log: list[dict[str, Any]] = []
    t0 = time.time()
    student = distill_head(
        net,
        world,
        scenario,
        seeds,
        epochs=a.epochs,
        dagger_seeds=dagger,
        head_hidden=hidden,
        head_encoder=a.encoder,
        temperature=a.temperature,
        regret_weight=a.regret_weight,
        label_fraction=a.label_fraction,
        rows_file=a.rows or None,
        init_rows=Rows.load(a.init_rows) if a.init_rows else None,
        lr=a.lr,
        batch_size=a.batch_size,
        log=log,
    )
    wall = time.time() - t0
    from .trainer import validate

    v = validate(world, cfg, student)
    val: dict[str, Any] = {}
    teacher = ValuePolicy(net, action_space_for(world))
    sizes = sorted({cfg.scenario.n_humans or 10, *(humans or ())}) if a.val_episodes else []
    for n in sizes:  # the head driving alone on validation seeds, per crowd size
        sc = dataclasses.replace(cfg.scenario, n_humans=n, n_humans_min=None)
        r = drive(world, sc, [VAL_SEED_BASE + i for i in range(a.val_episodes)], teacher, student)
        val[str(n)] = {k: r[k] for k in ("sr", "cr", "to", "time_s")}
        print(f"head driving, {a.val_episodes} validation episodes with {n} humans: {val[str(n)]}")
    info: dict[str, Any] = dict(meta.config)
    info.update(v)
    info["head_distilled"] = {
        "episodes": a.episodes,
        "epochs": a.epochs,
        "dagger_rounds": a.dagger,
        "head_hidden": list(hidden),
        "head_encoder": a.encoder,
        "temperature": a.temperature,
        "label_fraction": a.label_fraction,
        "regret_weight": a.regret_weight,
        "init_rows": a.init_rows or None,
        "start_round": first,
        "humans": list(humans) if humans else None,
        "lr": a.lr,
        "batch_size": a.batch_size,
        "wall_s": wall,
        "rounds": log,
        "validation_head_driving": val,
        "from": meta.weights_sha256,
    }
    if "head_distilled" in meta.config:  # a continued run: keep the earlier run's record
        info["head_distilled"]["continues"] = meta.config["head_distilled"]
    save_checkpoint(a.dst, student, policy_name=meta.policy_name, config=info, extra=meta.extra)
    print(f"head agreement with the lookahead on validation: {v['head_agreement']:.3f}; {a.dst}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
