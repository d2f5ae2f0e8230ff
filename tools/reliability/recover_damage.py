"""How much ``mesa-deploy recover`` keeps of a recording with one flipped bit (docs/reliability.md).

``.venv/bin/python tools/reliability/recover_damage.py [--messages-per-topic 4000] [--out /tmp/recover_damage]``

Writes a recording of 3 topics at 10 Hz (LaserScan with 360 random ranges, TrackedHumans, Twist;
64 kB zstd chunks), flips one bit at 5 %, 50 % and 95 % of the file and prints what ``recover`` kept.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from mesa_deploy.bus.mcap_tools import recover
from mesa_deploy.bus.messages import CmdVel, LaserScan, TrackedHumans, encode
from mesa_deploy.bus.recorder import McapRecorder, RecorderConfig


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--messages-per-topic", type=int, default=4000)
    p.add_argument("--out", type=Path, default=Path("/tmp/recover_damage"))
    a = p.parse_args()
    a.out.mkdir(parents=True, exist_ok=True)
    full = a.out / "full.mcap"
    n = a.messages_per_topic
    with McapRecorder(full, config=RecorderConfig(chunk_size_bytes=64_000, flush_period_s=0)) as rec:
        for i in range(n):
            t = 1_000_000_000 + i * 100_000_000
            ranges = np.random.default_rng(i).uniform(0.1, 3.5, 360).astype(np.float32)
            rec.write("/scan", LaserScan.MSGTYPE, encode(LaserScan(stamp_ns=t, frame_id="base_scan", range_max_m=3.5,
                                                                   ranges_m=ranges)), t)  # fmt: skip
            rec.write("/cmd_vel", CmdVel.MSGTYPE, encode(CmdVel(0.1, 0.0)), t)
            rec.write("/humans", TrackedHumans.MSGTYPE,
                      encode(TrackedHumans(t, "map", [1], [[1.0, 2.0]], [[0.5, 0.0]], [0.3])), t)  # fmt: skip
    data = full.read_bytes()
    print(f"{full}: {len(data)} bytes, {3 * n} messages")
    for frac in (0.05, 0.5, 0.95):
        bad = bytearray(data)
        i = int(len(bad) * frac)
        bad[i] ^= 0x10
        path = a.out / f"flip{frac}.mcap"
        path.write_bytes(bytes(bad))
        s = recover(path, a.out / f"fixed{frac}.mcap")
        print(f"bit flip at {frac:.0%} (byte {i}): kept {s.message_count} of {3 * n}; "
              f"{s.skipped_records} damaged record(s), {s.skipped_bytes} bytes skipped")  # fmt: skip


if __name__ == "__main__":
    main()
