"""Standalone recorder process: ``python -m mesa_deploy.bus.record --out run.mcap [zenoh args]``.

Records every key under the namespace until SIGINT/SIGTERM (or ``--duration`` seconds), then
closes the file properly. Killed harder (SIGKILL), the file keeps everything up to the last flush
(≤ ``--flush-period`` s) and ``mesa-deploy recover`` makes it complete.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time
from pathlib import Path

from ..errors import MesaError
from .config import add_zenoh_arguments, settings_from_args
from .node_io import Bus
from .recorder import BusRecorder, McapRecorder, RecorderConfig


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", required=True, help="MCAP file to write")
    parser.add_argument(
        "--duration", type=float, default=0.0, help="stop after this many seconds (0: until signalled)"
    )
    parser.add_argument(
        "--flush-period",
        type=float,
        default=RecorderConfig.flush_period_s,
        help="seconds between forced chunk flushes (data lost on SIGKILL is at most this)",
    )
    parser.add_argument("--ready-file", default=None,
                        help="touch this file once subscribed (lets a launcher or test wait for it)")  # fmt: skip
    add_zenoh_arguments(parser)


def run(args: argparse.Namespace) -> int:
    settings = settings_from_args(args)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    out = Path(args.out)
    if out.parent and not out.parent.exists():
        raise MesaError(f"{out}: directory {out.parent} does not exist")
    with Bus(settings) as bus:
        rec = McapRecorder(out, bus.codec, RecorderConfig(flush_period_s=args.flush_period))
        try:
            sink = BusRecorder(bus, rec)
            if args.ready_file:
                Path(args.ready_file).touch()
            t_end = time.monotonic() + args.duration if args.duration > 0 else float("inf")
            while not stop.is_set() and time.monotonic() < t_end:
                stop.wait(min(0.2, max(0.0, t_end - time.monotonic())))
            sink.subscription.undeclare()
        finally:
            rec.close()
    skipped = f", skipped {sum(sink.skipped.values())} of unknown type" if sink.skipped else ""
    print(f"recorded {rec.count} messages to {out}{skipped}", file=sys.stderr)
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m mesa_deploy.bus.record", description=__doc__.splitlines()[0]
    )
    add_arguments(parser)
    args = parser.parse_args(argv)
    try:
        return run(args)
    except MesaError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
