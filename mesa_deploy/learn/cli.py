"""`mesa-deploy train --policy mesa --scenario grouped-10 [--schedule paper] [--config F] [--resume] [--seed S]
[--out DIR] [--max-wall-min M] [--backend process|ray|serial] [--workers N] [--address A]`."""

from __future__ import annotations

import argparse
import dataclasses
import shlex
import sys
from pathlib import Path

from ..config import from_mapping, load_yaml
from ..crowd.presets import tb3_scenario, tb3_world
from ..errors import ConfigError
from ..outputs import writable_dir
from .config import TrainConfig
from .schedules import SCHEDULES, schedule

PRESETS = {
    "paper": "holonomic robot, 1 m/s, the paper's simulation setting (default)",
    "tb3": "TurtleBot3 burger: unicycle 0.22 m/s / 2.84 rad/s, walking-speed groups, 8 m crossing",
}


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--policy",
        default=None,
        help="network: mesa, sarl, lstm_rl, cadrl, cam_rl (default: the config's policy, else mesa)",
    )
    p.add_argument(
        "--scenario", default=None, help="crowd scenario (default grouped-10; tb3 preset: its own)"
    )
    p.add_argument("--preset", choices=sorted(PRESETS), default="paper", help="robot/scenario preset")
    p.add_argument("--config", type=Path, help="YAML file with TrainConfig fields (overrides the preset)")
    p.add_argument("--seed", type=int, default=None, help="run seed (default 0)")
    p.add_argument(
        "--out", type=Path, default=None, help="output directory (default runs/train/<policy>-<scenario>)"
    )
    p.add_argument("--resume", action="store_true", help="continue from OUT/train_state.pt")
    p.add_argument("--threads", type=int, default=None, help="torch threads (default 1)")
    p.add_argument(
        "--schedule",
        choices=sorted(SCHEDULES),
        default=None,
        help="named schedule applied before --config (paper: the paper's numbers, learn/schedules.py)",
    )
    p.add_argument(
        "--max-wall-min",
        type=float,
        default=None,
        help="stop cleanly after this many minutes of wall time (resumable with --resume); "
        "the run's summary.json and phases.json say where it stopped",
    )
    p.add_argument(
        "--backend",
        choices=["process", "ray", "serial"],
        default="process",
        help="where RL episode chunks are collected (results do not depend on it; learn/parallel.py)",
    )
    p.add_argument(
        "--workers", type=int, default=2, help="collection worker processes / local Ray CPUs (default 2)"
    )
    p.add_argument("--address", default=None, help="Ray cluster address (ray backend; default: local Ray)")


def build_config(args: argparse.Namespace) -> TrainConfig:
    base: dict = {}
    if args.preset == "tb3":
        base = {"world": tb3_world(), "scenario": tb3_scenario()}
    cfg = TrainConfig(**base)
    if getattr(args, "schedule", None):
        cfg = _merge(cfg, schedule(args.schedule), f"--schedule {args.schedule}")
    if args.config is not None:
        data = load_yaml(args.config)
        if data is None or data == {}:
            raise ConfigError(
                f"{args.config}: the train config is empty: it would start a full paper-size run "
                f"({cfg.il_episodes} IL episodes x {cfg.il_epochs} epochs, {cfg.rl_episodes} RL episodes); "
                "set the fields to change, or drop --config to train with the defaults on purpose"
            )
        if not isinstance(data, dict):
            raise ConfigError(f"{args.config}: expected a mapping of TrainConfig fields, got {data!r}")
        try:
            merged = _merge(cfg, data, str(args.config))
        except ConfigError:
            raise
        except ValueError as exc:
            raise ConfigError(f"{args.config}: {exc}") from exc
        cfg = merged
    over = {} if args.policy is None else {"policy": args.policy}  # --policy wins over the config's
    if args.seed is not None:
        over["seed"] = args.seed
    if args.threads is not None:
        over["threads"] = args.threads
    try:
        cfg = dataclasses.replace(cfg, **over)
        if args.scenario is not None:
            cfg = dataclasses.replace(cfg, scenario=dataclasses.replace(cfg.scenario, name=args.scenario))
    except ValueError as exc:
        raise ConfigError(str(exc)) from exc
    from ..policy.networks import network_class

    network_class(cfg.policy)  # unknown policy → ConfigError listing the valid ones
    return cfg


def _merge(obj, data: dict, source: str, prefix: str = ""):
    """Apply a (possibly partial, nested) mapping onto a dataclass instance, validating keys and types."""
    fields = {f.name: f for f in dataclasses.fields(obj)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ConfigError(
            f"{source}: unknown field(s) {[prefix + k for k in unknown]}; known: {sorted(fields)}"
        )
    changes = {}
    for k, v in data.items():
        cur = getattr(obj, k)
        if dataclasses.is_dataclass(cur) and isinstance(v, dict):
            changes[k] = _merge(cur, v, source, f"{prefix}{k}.")
        else:
            one = from_mapping(type(obj), {k: v}, source=source, prefix=prefix)
            changes[k] = getattr(one, k)
    return dataclasses.replace(obj, **changes)


def run(args: argparse.Namespace) -> int:
    from .trainer import Trainer

    cfg = build_config(args)
    out = args.out or Path("runs/train") / f"{cfg.policy}-{cfg.scenario.name}-{args.preset}"
    if (out / "train_state.pt").exists() and not args.resume:
        raise ConfigError(f"{out} already holds a training run; pass --resume to continue it or choose --out")
    argv = sys.argv[1:] if sys.argv[1:2] == ["train"] else ["train", *sys.argv[1:]]
    command = "mesa-deploy " + " ".join(shlex.quote(a) for a in argv)
    writable_dir(out, "--out")  # before any episode is collected
    if args.max_wall_min is not None and not args.max_wall_min > 0:
        raise ConfigError(f"--max-wall-min must be > 0, got {args.max_wall_min!r}")
    max_wall_s = None if args.max_wall_min is None else 60.0 * args.max_wall_min
    trainer = Trainer(
        cfg, out, command=command, backend=args.backend, workers=args.workers, address=args.address
    )
    trainer.run(resume=args.resume, max_wall_s=max_wall_s)
    if trainer.stopped is not None:
        print(f"stopped: {trainer.stopped} -> {out} (resume with --resume)")
    else:
        print(f"done: {out} (best.pt, last.pt, log.csv, phases.json, curves.png)")
    return 0
