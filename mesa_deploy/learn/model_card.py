"""Ship a trained model: copy ``best.pt`` + learning curves into ``mesa_deploy/models/<name>/`` and write a
model card (config, seed, command, wall time, validation figures) next to them.

``python -m mesa_deploy.learn.model_card RUN_DIR NAME [--note TEXT] [--checkpoint FILE] [--chosen-by TEXT]
[--selection JSON] [--config FILE] [--preset tb3]`` (``--config``: the repository config that re-makes the model: the card
names ``mesa-deploy train --config FILE``, the file's sha256 and whether it resolves to the checkpoint's own
training config; ``--selection``: the rows ``python -m mesa_deploy.learn.select --json`` wrote, shown as
a table of the candidates' figures on more validation episodes)
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
import shutil
from pathlib import Path

import yaml

from ..policy.checkpoint import load_checkpoint
from ..resources import models_dir, source_root

MODELS_DIR = models_dir()


def _val_rows(log: Path) -> list[dict[str, str]]:
    return [r for r in csv.DictReader(open(log)) if r.get("val_sr")]


def _in_repository(command: str) -> str:
    """The training command with paths inside the checkout written relative to it (a card names no host paths)."""
    root = source_root()
    return command.replace(f"{root}/", "") if root is not None else command


def config_sha256(path: str | Path) -> str:
    """sha256 of a config file's bytes (what a card names)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def reproduces(config: str | Path, train: dict, preset: str = "paper") -> bool:
    """Whether ``mesa-deploy train --config CONFIG`` builds exactly the training config ``train``."""
    from ..config import to_dict
    from .cli import add_arguments, build_config

    p = argparse.ArgumentParser()
    add_arguments(p)
    return to_dict(build_config(p.parse_args(["--config", str(config), "--preset", preset]))) == train


def write_card(
    run_dir: str | Path,
    name: str,
    note: str = "",
    models_dir: Path = MODELS_DIR,
    *,
    checkpoint: str | Path | None = None,
    chosen_by: str = "(val SR, −val CR, −val time)",
    selection: str | Path | None = None,
    config: str | Path | None = None,
    preset: str = "paper",
) -> Path:
    """``checkpoint``: the file to ship (default ``RUN_DIR/best.pt``); ``chosen_by``: how it was chosen;
    ``selection``: JSON rows of :mod:`.select` (candidates scored on more validation episodes); ``preset``:
    the ``mesa-deploy train --preset`` the config is run with."""
    run = Path(run_dir)
    dst = models_dir / name
    dst.mkdir(parents=True, exist_ok=True)
    src = Path(checkpoint) if checkpoint is not None else run / "best.pt"
    net, meta = load_checkpoint(src)
    shutil.copy2(src, dst / "best.pt")
    if (run / "curves.png").exists():
        shutil.copy2(run / "curves.png", dst / "curves.png")
    for f in ("log.csv", "phases.json", "summary.json"):
        if (run / f).exists():
            shutil.copy2(run / f, dst / f)
    train = meta.config.get("train", {})
    rows = _val_rows(run / "log.csv") if (run / "log.csv").exists() else []
    total_wall = meta.config.get("wall_s")  # training wall time when this checkpoint was written
    lines = [
        f"# Model card: `{name}`",
        "",
        (
            f"- network: `{meta.network_name}` ({sum(p.numel() for p in net.parameters())} parameters), "
            f"weights sha256 `{meta.weights_sha256[:16]}…`"
        ),
        (
            f"- scenario: `{train.get('scenario', {}).get('name')}`; robot: "
            f"{train.get('world', {}).get('robot', {})}"
        ),
        f"- seed: {train.get('seed')}",
        f"- command: `{_in_repository(meta.config.get('command', ''))}`",
    ]
    if config is not None:
        rel = _in_repository(str(Path(config).resolve()))
        same = reproduces(config, train, preset)
        flag = "" if preset == "paper" else f" --preset {preset}"
        lines.append(
            f"- config: `{rel}` (sha256 `{config_sha256(config)[:16]}…`); "
            f"`mesa-deploy train{flag} --config {rel}` builds {'exactly this' if same else 'NOT this'} "
            "training config"
        )
    if meta.config.get("stopped"):
        lines.append(
            f"- **stopped early: {meta.config['stopped']}** (wall-time budget; the run is resumable)"
        )
    lines += [
        f"- shipped checkpoint: RL episode {meta.config.get('rl_episode')}, chosen by {chosen_by}",
        f"- wall time until this checkpoint: {total_wall / 60:.1f} min on this project's 2-core CPU machine (shared with other "
        "jobs while it ran)"
        if total_wall
        else "- wall time: unknown",
        "",
        "## Validation (100 held-out episodes, seeds 100000–100099, greedy lookahead)",
        "",
        "| RL episode | SR | CR | TO | time of successes [s] | discounted return | MeSA head agrees with lookahead |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['episode'] or 0} | {float(r['val_sr']):.2f} | {float(r['val_cr']):.2f} | {float(r['val_to']):.2f} "
            f"| {float(r['val_time_s']):.2f} | {float(r['val_return']):.3f} | "
            f"{(float(r['head_agreement']) if r['head_agreement'] not in ('', 'nan') else float('nan')):.3f} |"
        )
    lines += [
        "",
        "Selected checkpoint's validation: "
        + ", ".join(
            f"{k} = {v:.3f}"
            for k, v in meta.config.items()
            if k.startswith(("val_", "head")) and isinstance(v, (int, float))
        ),
        "",
        "![learning curves](curves.png)",
        "",
    ]
    if selection is not None:
        sel = json.loads(Path(selection).read_text())
        n = sorted({int(r["episodes"]) for r in sel})
        lines += [
            (
                f"## Candidates on {', '.join(map(str, n))} validation episodes (seeds from 100000, paper reward; "
                "`python -m mesa_deploy.learn.select`)"
            ),
            "",
            "| checkpoint | RL episode | SR | CR | TO | time of successes [s] | discounted return |",
            "|---|---|---|---|---|---|---|",
        ]
        for r in sel:
            lines.append(f"| `{r['checkpoint']}` | {r['rl_episode'] or 0} | {r['val_sr']:.3f} | {r['val_cr']:.3f} | "
                         f"{r['val_to']:.3f} | {r['val_time_s']:.2f} | {r['val_return']:.3f} |")  # fmt: skip
        lines.append("")
    if note:
        lines += ["## Notes", "", note, ""]
    lines += [
        "## Full training config",
        "",
        "```yaml",
        yaml.safe_dump(train, sort_keys=False).rstrip(),
        "```",
        "",
    ]
    (dst / "README.md").write_text("\n".join(lines))
    return dst


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run_dir")
    p.add_argument("name")
    p.add_argument("--note", default="")
    p.add_argument("--checkpoint", default=None, help="file to ship (default RUN_DIR/best.pt)")
    p.add_argument(
        "--chosen-by", default="(val SR, −val CR, −val time)", help="how the shipped file was chosen"
    )
    p.add_argument("--selection", default=None, help="JSON from python -m mesa_deploy.learn.select --json")
    p.add_argument("--config", default=None, help="the repository config that re-makes this model")
    p.add_argument("--note-file", default=None, help="read the note from this file")
    p.add_argument("--preset", default="paper", choices=("paper", "tb3"), help="the config's training preset")
    a = p.parse_args(argv)
    note = Path(a.note_file).read_text() if a.note_file else a.note
    print(
        write_card(
            a.run_dir,
            a.name,
            note,
            checkpoint=a.checkpoint,
            chosen_by=a.chosen_by,
            selection=a.selection,
            config=a.config,
            preset=a.preset,
        )
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
