"""live_view node: the whole bus live in Foxglove (:mod:`mesa_deploy.bus.live_view`).

``python -m mesa_deploy.nodes.live_view [--port 8765] [zenoh flags]``; ``mesa-deploy sim --foxglove``
starts it with the stack. Open Foxglove, "Open connection", ``ws://127.0.0.1:8765``.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from ..bus.live_view import FoxgloveSink
from ..bus.recorder import BusRecorder, fetch_latched
from .runtime import NodeContext, run_node

DEFAULT_PORT = 8765  # Foxglove's default WebSocket port


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--port", type=int, default=DEFAULT_PORT, help="WebSocket port on 127.0.0.1 (0: any free)")


def setup(ctx: NodeContext) -> Any:
    latched = [t for t in ctx.bus.topics.values() if t.qos.latched]
    sink = FoxgloveSink(ctx.args.port, {"/" + t.name for t in latched}, ctx.bus.codec)
    feed = BusRecorder(ctx.bus, sink)  # type: ignore[arg-type]  # same codec + write interface
    ctx.health.values.update(url=f"ws://127.0.0.1:{sink.port}")
    print(f"live_view: Foxglove WebSocket server on ws://127.0.0.1:{sink.port}", file=sys.stderr)

    def spin(ctx: NodeContext) -> None:
        try:
            while not ctx.stop.wait(0.5):
                fetch_latched(ctx.bus, [t for t in latched if not sink.has_latched("/" + t.name)], feed)
                ctx.health.values.update(messages=sink.count, subscriptions=sink.subscribers,
                                         skipped=sum(feed.skipped.values()))  # fmt: skip
        finally:
            feed.subscription.undeclare()
            sink.close()

    return spin


def main(argv: list[str] | None = None) -> int:
    return run_node("live_view", argv, add_arguments, setup)


if __name__ == "__main__":
    sys.exit(main())
