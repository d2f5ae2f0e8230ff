"""Benchmark: the full deployment stack headless (every node its own process, lockstep or pipelined) in
the corridor with ~15 humans kept present; real-time factor and scan → cmd_vel latency over zenoh.

The latency is measured by the sim node: from publishing a step (odom and scan first, then clock, tf,
ground truth) to receiving the ``cmd_vel`` computed from it, i.e. localization + detector + planner +
policy and 4–5 zenoh hops (every one through the launcher's router). The RTF is simulated time over
wall time of the run phase (start-up excluded).

``--hops`` also runs the recorder and splits the path per stage from the MCAP: the recorder's receive
time (``log_time``) of ``scan``, ``amcl_pose``, ``subgoal``, ``humans`` (joined on their header stamp)
and ``cmd_vel`` (the i-th command answers the i-th scan). Each stage is "node compute + one hop", seen
from one more hop away (the recorder's), so the stages add up to the scan → cmd_vel time; the recorder
itself costs CPU, so the RTF of a ``--hops`` run is lower.

    .venv/bin/python tools/bench/stack_rtf.py [--episodes 2] [--humans 15] [--mode lockstep|pipelined]
        [--checkpoint straight-line] [--head] [--hops]
    .venv/bin/python tools/bench/stack_rtf.py --mode realtime --realtime-factor 1 --episodes 1

In realtime mode the sim paces the steps by wall time (as on the robot: the machine idles between
scans) and matches each scan with the first command that arrives before the next scan.
"""

from __future__ import annotations

import argparse
import os
import struct
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from mesa_deploy.nodes.sim import first_in_window
from mesa_deploy.nodes.stack import StackConfig, StackRun
from mesa_deploy.physics.scenario import load_sim

ROOT = Path(__file__).resolve().parents[2]


def crowded_corridor(path: Path, humans: int) -> None:
    """sim/corridor.yaml with flows dense enough to keep ``humans`` present (and humans seeing the robot)."""
    data = yaml.safe_load((ROOT / "sim" / "corridor.yaml").read_text())
    data["map"] = str(ROOT / "maps" / "corridor.yaml")
    data["humans"]["max_humans"] = humans
    data["humans"]["robot_visible"] = True
    for flow in data["humans"]["flows"]:
        flow["groups_per_min"] = 30.0
        flow["initial_groups"] = 5
    path.write_text(yaml.safe_dump(data))


def hop_breakdown(mcap_path: Path, by_window: bool = False) -> dict[str, np.ndarray]:
    """Per-scan stage times [ms] from a recording (see module doc): scan→amcl_pose, amcl_pose→subgoal,
    amcl_pose→humans, last input→cmd_vel, scan→cmd_vel, and cmd_vel→next scan (the sim's step)."""
    from mcap.reader import make_reader

    recv: dict[str, dict[int, int]] = {t: {} for t in ("scan", "amcl_pose", "subgoal", "humans")}
    cmd: list[int] = []
    with open(mcap_path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages(log_time_order=True):
            topic = channel.topic.lstrip("/")
            if topic == "cmd_vel":
                cmd.append(message.log_time)
            elif topic in recv:
                sec, nsec = struct.unpack_from(
                    "<iI", message.data, 4
                )  # std_msgs/Header stamp after the CDR header
                recv[topic].setdefault(sec * 1_000_000_000 + nsec, message.log_time)
    scans = sorted(recv["scan"].items())
    if (
        by_window
    ):  # realtime: scan i's command is the first one received before scan i + 1 (see the sim's CommandLog)
        times = np.asarray(cmd, dtype=np.int64)
        j, ok = first_in_window(times, np.asarray([t for _, t in scans], dtype=np.int64))
        scans = [sc for sc, keep in zip(scans, ok) if keep]
        cmd = times[j[ok]].tolist()
    rows = []
    for i, (stamp, t_scan) in enumerate(scans[: len(cmd)]):
        t = [recv[k].get(stamp) for k in ("amcl_pose", "subgoal", "humans")]
        if None in t:
            continue
        t_pose, t_sub, t_hum = t  # type: ignore[misc]
        t_next = scans[i + 1][1] if i + 1 < len(scans) else None
        rows.append((t_pose - t_scan, t_sub - t_pose, t_hum - t_pose, cmd[i] - max(t_sub, t_hum), cmd[i] - t_scan,
                     (t_next - cmd[i]) if t_next is not None else np.nan))  # fmt: skip
    a = np.asarray(rows, dtype=np.float64).reshape(-1, 6) * 1e-6
    names = ("scan -> amcl_pose (localization)", "amcl_pose -> subgoal (planner)", "amcl_pose -> humans (detector)",
             "last input -> cmd_vel (policy)", "scan -> cmd_vel (total)", "cmd_vel -> next scan (sim step)")  # fmt: skip
    return {n: a[:, k] for k, n in enumerate(names)}


class CpuMeter(threading.Thread):
    """CPU time [s] each node process and this launcher (with the zenoh hub's threads) spent in the run
    phase: ``/proc/<pid>/stat`` user + system time, read every ``period_s`` from the first ground-truth
    stamp (start-up excluded) until the processes exit (the last reading per process counts; the
    launcher's includes its shutdown). It adds up every process's work, off the scan → cmd_vel path
    too; it moves with the VM's speed like the latency (9.6-11.7 ms per step for the same code over one
    10-pair comparison)."""

    def __init__(self, run: StackRun, period_s: float = 0.2) -> None:
        super().__init__(daemon=True)
        self.run_, self.period_s = run, period_s
        self.first: dict[tuple[str, int], float] = {}
        self.last: dict[tuple[str, int], float] = {}
        self.done = threading.Event()

    @staticmethod
    def _cpu_s(pid: int) -> float | None:
        try:
            fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            return None
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # utime, stime

    def run(self) -> None:
        while not self.done.is_set() and not (getattr(self.run_, "sup", None) and self.run_._last_stamp):
            time.sleep(0.01)
        self.first[("launcher + hub", os.getpid())] = time.process_time()
        while not self.done.is_set():
            for name in self.run_.sup.nodes:
                pid = self.run_.sup.pid(name)
                cpu = self._cpu_s(pid) if pid else None
                if cpu is not None:
                    self.first.setdefault((name, pid), cpu)
                    self.last[(name, pid)] = cpu
            time.sleep(self.period_s)

    def per_process(self) -> dict[str, float]:
        self.done.set()
        self.join(2.0)
        self.last[("launcher + hub", os.getpid())] = time.process_time()
        out: dict[str, float] = {}
        for key, start in self.first.items():
            out[key[0]] = out.get(key[0], 0.0) + self.last.get(key, start) - start
        return out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=2)
    p.add_argument("--humans", type=int, default=15)
    p.add_argument(
        "--checkpoint", default=None, help="policy (default mesa-tb3; 'straight-line' needs no network)"
    )
    p.add_argument("--head", action="store_true")
    p.add_argument("--record", action="store_true", help="also run the recorder")
    p.add_argument(
        "--hops", action="store_true", help="record and print the per-stage breakdown (implies --record)"
    )
    p.add_argument("--mode", choices=("lockstep", "pipelined", "realtime"), default="lockstep")
    p.add_argument(
        "--realtime-factor",
        type=float,
        default=1.0,
        help="realtime mode: sim seconds per wall second (latency then measured per scan window)",
    )
    p.add_argument(
        "--policy-threads", type=int, default=1, help="the policy node's torch threads (--threads)"
    )
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        scen = Path(tmp) / "crowded.yaml"
        crowded_corridor(scen, args.humans)
        period_s = load_sim(scen).physics.control_period_s  # one control step of the scenario that runs
        cfg = StackConfig(map="corridor", scenario=str(scen), episodes=args.episodes, seed=100, mode=args.mode,
                          realtime_factor=args.realtime_factor,
                          checkpoint=args.checkpoint, head=args.head, run_dir=Path(tmp) / "run",
                          record=Path(tmp) / "run.mcap" if args.record or args.hops else None,
                          extra_args={"policy": ["--threads", str(args.policy_threads)]})  # fmt: skip
        run = StackRun(cfg, log=print)
        meter = CpuMeter(run)
        meter.start()
        code = run.run()
        cpu = meter.per_process()
        hops = hop_breakdown(Path(tmp) / "run.mcap", args.mode == "realtime") if args.hops else None
    sim_s = sum(float(v["time_s"]) for v in run.episode_events if v.get("event") == "end")
    lat50 = [float(v["latency_p50_ms"]) for v in run.episode_events if "latency_p50_ms" in v]
    lat99 = [float(v["latency_p99_ms"]) for v in run.episode_events if "latency_p99_ms" in v]
    latmax = [float(v["latency_max_ms"]) for v in run.episode_events if "latency_max_ms" in v]
    unanswered = [int(v["unanswered_scans"]) for v in run.episode_events if "unanswered_scans" in v]
    print(
        f"\nmode {args.mode}; policy threads {args.policy_threads}; exit code {code}; cpu count {os.cpu_count()}, "
        f"load average {os.getloadavg()[0]:.2f}"
    )
    print(
        f"start-up {run.startup_s:.1f} s; run {run.run_wall_s:.1f} s wall for {sim_s:.1f} s simulated "
        f"-> real-time factor {sim_s / max(run.run_wall_s, 1e-9):.1f}x"
    )
    if lat50:
        print(
            f"scan -> cmd_vel latency per episode: p50 {np.round(lat50, 2).tolist()} ms, "
            f"p99 {np.round(lat99, 2).tolist()} ms, max {np.round(latmax, 2).tolist()} ms"
            + (f"; scans unanswered within their period {unanswered}" if args.mode == "realtime" else "")
        )
    steps = sim_s / period_s
    print(f"CPU in the run phase per control step ({period_s:g} s simulated) [ms]: total "
          f"{sum(cpu.values()) / steps * 1e3:.2f}; " + ", ".join(f"{k} {v / steps * 1e3:.2f}" for k, v in
          sorted(cpu.items(), key=lambda kv: -kv[1])))  # fmt: skip
    if hops:
        print(
            f"per stage over {len(next(iter(hops.values())))} scans (recorder receive times) [ms]: p50 / p99"
        )
        for name, v in hops.items():
            v = v[np.isfinite(v)]
            print(f"  {name:36s} {np.percentile(v, 50):7.2f} {np.percentile(v, 99):7.2f}")
        total = hops["scan -> cmd_vel (total)"]
        order = np.argsort(-total)[:12]
        short = ("loc", "plan", "det", "policy", "total", "sim")
        print("the 12 slowest scans (index in the run) [ms]: " + " ".join(f"{n:>7s}" for n in short))
        for i in order:
            print(
                f"  scan {i:4d}                                  "
                + " ".join(f"{hops[n][i]:7.2f}" for n in hops)
            )
    return code


if __name__ == "__main__":
    sys.exit(main())
