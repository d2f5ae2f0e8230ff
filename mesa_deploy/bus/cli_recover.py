"""``mesa-deploy recover IN OUT``: rewrite a truncated MCAP file (killed recorder) as a complete one."""

from __future__ import annotations

import argparse

from .mcap_tools import inspect, recover


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("input", help="MCAP file, possibly truncated")
    parser.add_argument("output", help="complete MCAP file to write")


def run(args: argparse.Namespace) -> int:
    summary = recover(args.input, args.output)
    print(inspect(args.output).format())  # read back: proves the output is complete
    damage = ""
    if summary.skipped_records:
        damage = f" (input: {summary.skipped_records} damaged records, {summary.skipped_bytes} bytes skipped; first: {summary.error})"
    elif summary.error:
        damage = f" (input: {summary.error})"
    print(f"\nrecovered {summary.message_count} messages{damage}")
    return 0
