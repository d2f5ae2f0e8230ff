"""map node: loads a map_server map and serves it on the latched ``map`` topic (and as a zenoh query).

``python -m mesa_deploy.nodes.map --map corridor`` (a shipped name, or a path to ``NAME.yaml``).
The publisher is latched the way zenoh-bridge-ros2dds serves TRANSIENT_LOCAL (an AdvancedPublisher
cache, :mod:`mesa_deploy.bus.node_io`): a robot-side TRANSIENT_LOCAL ``/map`` reader (RViz, Nav2) and
every late subscriber get the grid at once. It is also re-published every ``--republish-period``
seconds, for plain (volatile) subscribers that joined late.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from ..nav.map_file import load_map
from ..resources import shipped_map
from .convert import grid_record
from .runtime import NodeContext, Spin, run_node


def resolve_map(name: str) -> Path:
    """``"corridor"`` → ``maps/corridor.yaml`` (a bare name that is no file); a path is used as given.

    The same rule as :func:`mesa_deploy.physics.scenario.resolve_map_arg` (kept here so that the map
    node does not import the physics).
    """
    path = Path(name)
    if path.suffix == "" and not path.exists():
        return shipped_map(name)
    return path


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--map", required=True, help="map name (maps/NAME.yaml) or path to a map_server YAML")
    p.add_argument(
        "--republish-period",
        type=float,
        default=5.0,
        help="seconds between re-publications, 0 = only once (the latched value still answers queries) [s]",
    )


def setup(ctx: NodeContext) -> Spin | None:
    grid = load_map(resolve_map(ctx.args.map))  # MapError names file and field
    pub = ctx.bus.publisher("map")
    rec = grid_record(grid)
    payload = pub.publish(rec)
    ctx.health.values.update(width=grid.shape[1], height=grid.shape[0], resolution_m=grid.resolution_m,
                             source=grid.source)  # fmt: skip
    ctx.health.ok(f"serving {grid.source}")
    if ctx.args.republish_period <= 0:
        return None

    def spin(ctx: NodeContext) -> None:
        next_t = time.monotonic() + ctx.args.republish_period
        while not ctx.stop.wait(0.2):
            if time.monotonic() >= next_t:
                pub.publish(payload)
                next_t += ctx.args.republish_period

    return spin


def main(argv: list[str] | None = None) -> int:
    return run_node("map", argv, add_arguments, setup)


if __name__ == "__main__":
    sys.exit(main())
