"""`mesa-deploy` entry point.

Each subcommand lives in its own module exposing ``add_arguments(parser)`` and ``run(args) -> int``;
this file only dispatches. A :class:`~mesa_deploy.errors.MesaError` becomes ``error: ...`` on
stderr and exit code 2, never a traceback; a closed output pipe (``| head``) ends it quietly with 141.
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys

from . import malloc_tuning
from .errors import MesaError

# (command, module, one-line help). Add a row to expose a new subcommand.
COMMANDS: list[tuple[str, str, str]] = [
    ("crowd", "mesa_deploy.policy.cli", "2D crowd world: render an episode"),
    ("train", "mesa_deploy.learn.cli", "imitation + value RL for a crowd policy"),
    ("eval", "mesa_deploy.evaluate.cli", "benchmark: every method on the same seeded test episodes"),
    (
        "report",
        "mesa_deploy.evaluate.cli_report",
        "benchmark report: docs/benchmark.md and docs/figures from results",
    ),
    ("inspect", "mesa_deploy.bus.cli_inspect", "MCAP recording: topics, types, counts, rates, duration"),
    ("recover", "mesa_deploy.bus.cli_recover", "MCAP recording: rewrite a truncated file as a complete one"),
    (
        "sim",
        "mesa_deploy.nodes.cli_sim",
        "the deployment stack against the pybullet world, with an episode summary",
    ),
    (
        "robot",
        "mesa_deploy.nodes.cli_robot",
        "the deployment stack driving a TurtleBot3 via zenoh-bridge-ros2dds",
    ),
]


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """Parser with every subcommand listed; only ``command``'s module is imported (so e.g. ``train`` does not
    pay for importing pybullet). ``command=None`` imports all of them (for ``--help`` of each)."""
    parser = argparse.ArgumentParser(prog="mesa-deploy", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, module_name, help_text in COMMANDS:
        p = sub.add_parser(name, help=help_text, description=help_text)
        if command is None or name == command:
            module = importlib.import_module(module_name)
            module.add_arguments(p)
            p.set_defaults(_run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    names = {name for name, _, _ in COMMANDS}
    command = next((a for a in argv if not a.startswith("-")), None)
    parser = build_parser(command if command in names else None)
    args = parser.parse_args(argv)
    malloc_tuning.tune()  # per-decision tensors stay in the heap (mesa_deploy/malloc_tuning.py)
    try:
        code = int(args._run(args) or 0)
        sys.stdout.flush()  # a closed pipe shows here, inside the handler, not at interpreter exit
        return code
    except MesaError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. `mesa-deploy inspect run.mcap | head`: the reader has enough
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no second error at exit
        return 128 + signal.SIGPIPE  # what a tool killed by SIGPIPE returns


if __name__ == "__main__":
    sys.exit(main())
