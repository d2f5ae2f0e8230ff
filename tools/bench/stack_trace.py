"""Benchmark: where one scan's way to its ``cmd_vel`` goes, leg by leg, from every process's own clock.

Runs the stack of ``stack_rtf.py`` (corridor, ~15 humans, lockstep unless ``--mode``) with
``MESA_BUS_TRACE`` set, so every process's bus logs when it started encoding and sending each sample
and when each sample reached it and its callback returned (:mod:`mesa_deploy.bus.trace`;
``CLOCK_MONOTONIC`` is one clock for all processes of a machine). Joined on the scan's stamp, the
path splits into transport legs (publisher's send → subscriber's receive, through the launcher's
hub) and node time (last input received → answer sent). Prints p50 / p90 / p99 per leg [µs], how
often each policy input came last, and every callback's duration.

    .venv/bin/python tools/bench/stack_trace.py [--episodes 1] [--mode lockstep|pipelined|realtime]
"""

from __future__ import annotations

import argparse
import collections
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from stack_rtf import crowded_corridor

from mesa_deploy.bus.trace import ENV, read_traces
from mesa_deploy.nodes.stack import StackConfig, StackRun


def legs(traces: dict[str, list[tuple]]) -> tuple[dict[str, list[float]], collections.Counter]:
    """Per scan stamp: the legs of the scan → cmd_vel path [µs] and which policy input came last."""

    def sent(node: str, topic: str) -> dict[int, tuple[int, int, int]]:
        return {e[2]: (e[3], e[4], e[5]) for e in traces.get(node, []) if e[0] == "pub" and e[1] == topic}

    def got(node: str, topic: str) -> dict[int, tuple[int, int]]:
        out: dict[int, tuple[int, int]] = {}
        for e in traces.get(node, []):
            if e[0] == "rx" and e[1] == topic:
                out.setdefault(e[2], (e[3], e[4]))
        return out

    scan, odom = sent("sim", "scan"), sent("sim", "odom")
    loc_scan, loc_odom, loc_pose = (
        got("localization", "scan"),
        got("localization", "odom"),
        sent("localization", "amcl_pose"),
    )
    det_pose, det_hum = got("detector", "amcl_pose"), sent("detector", "humans")
    plan_pose, plan_sub = got("planner", "amcl_pose"), sent("planner", "subgoal")
    inputs = {t: got("policy", t) for t in ("amcl_pose", "humans", "subgoal", "scan")}
    cmd = sent("policy", "cmd_vel")
    # a Humble Twist carries no stamp: the sim's k-th received command is the policy's k-th sent one
    cmd_sent = sorted(cmd.items(), key=lambda kv: kv[1][2])
    sim_rx = [e[3] for e in traces.get("sim", []) if e[0] == "rx" and e[1] == "cmd_vel"]
    sim_rx_of = {stamp: sim_rx[k] for k, (stamp, _) in enumerate(cmd_sent) if k < len(sim_rx)}
    rows: dict[str, list[float]] = collections.defaultdict(list)
    last = collections.Counter()
    for s in sorted(scan):
        try:
            ins = {t: inputs[t][s][0] for t in inputs}
            r = {
                "sim: encode + send scan": scan[s][2] - scan[s][0],
                "leg sim -> localization (odom)": loc_odom[s][0] - odom[s][2],
                "leg sim -> localization (scan)": loc_scan[s][0] - scan[s][2],
                "localization: last input -> amcl_pose sent": loc_pose[s][2]
                - max(loc_scan[s][0], loc_odom[s][0]),
                "leg localization -> detector": det_pose[s][0] - loc_pose[s][2],
                "detector: amcl_pose -> humans sent": det_hum[s][2] - det_pose[s][0],
                "leg detector -> policy": ins["humans"] - det_hum[s][2],
                "leg localization -> planner": plan_pose[s][0] - loc_pose[s][2],
                "planner: amcl_pose -> subgoal sent": plan_sub[s][2] - plan_pose[s][0],
                "leg planner -> policy": ins["subgoal"] - plan_sub[s][2],
                "policy: last input -> cmd_vel sent": cmd[s][2] - max(ins.values()),
                "leg policy -> sim": sim_rx_of[s] - cmd[s][2],
                "total: scan sent -> cmd_vel received": sim_rx_of[s] - scan[s][2],
            }
        except KeyError:  # a stamp some process did not log (start-up, end of the run)
            continue
        last[max(ins, key=ins.get)] += 1
        for k, v in r.items():
            rows[k].append(v / 1e3)
    return rows, last


def durations(
    traces: dict[str, list[tuple]], kind: str, unit_ns: float, min_count: int = 1
) -> list[tuple[str, str, np.ndarray]]:
    """Per process and topic (``rx``: receive → callback returned) or generation (``gc``: one
    collection): the events' durations in ``unit_ns`` units, where there are at least ``min_count``."""
    out = []
    for node, events in sorted(traces.items()):
        per: dict[str, list[float]] = collections.defaultdict(list)
        for e in events:
            if e[0] == kind:
                per[e[1]].append((e[4] - e[3]) / unit_ns)
        out += [(node, name, np.asarray(v)) for name, v in sorted(per.items()) if len(v) >= min_count]
    return out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=1)
    p.add_argument("--humans", type=int, default=15)
    p.add_argument("--mode", choices=("lockstep", "pipelined", "realtime"), default="lockstep")
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        trace_dir = Path(tmp) / "trace"
        trace_dir.mkdir()
        scen = Path(tmp) / "crowded.yaml"
        crowded_corridor(scen, args.humans)
        os.environ[ENV] = str(trace_dir)  # inherited by every node process
        cfg = StackConfig(map="corridor", scenario=str(scen), episodes=args.episodes, seed=100, mode=args.mode,
                          run_dir=Path(tmp) / "run")  # fmt: skip
        run = StackRun(cfg, log=lambda *a, **k: None)
        code = run.run()
        os.environ.pop(ENV)
        traces = read_traces(trace_dir)
    rows, last = legs(traces)
    n = len(rows["total: scan sent -> cmd_vel received"])
    print(f"mode {args.mode}, exit code {code}, {n} scans joined over {len(traces)} processes "
          f"({', '.join(sorted(traces))}); load average {os.getloadavg()[0]:.2f}")  # fmt: skip
    print(f"{'leg or node time':46s} {'p50':>7s} {'p90':>7s} {'p99':>7s}  [µs]")
    for k, v in rows.items():
        a = np.asarray(v)
        print(f"  {k:44s} {np.median(a):7.0f} {np.percentile(a, 90):7.0f} {np.percentile(a, 99):7.0f}")
    print("policy input that completed the join: " + ", ".join(f"{k} {v}" for k, v in last.most_common()))
    print("callback durations (receive -> callback returned, decode included) [µs]: p50 / p90")
    for node, topic, v in durations(traces, "rx", 1e3, min_count=50):
        print(f"  {node:14s} {topic:22s} n {len(v):5d}  {np.median(v):7.0f} {np.percentile(v, 90):7.0f}")
    print("garbage collections (count, total, max) [ms]")
    for node, gen, v in durations(traces, "gc", 1e6):
        print(f"  {node:14s} {gen:5s} n {len(v):6d}  total {v.sum():8.1f}  max {v.max():6.2f}")
    return code


if __name__ == "__main__":
    sys.exit(main())
