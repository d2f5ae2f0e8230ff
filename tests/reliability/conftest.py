"""Shared machinery of the fault tests: a realtime stack run, a listener session, a node killer, and the
measurements (last fresh input → first zero ``cmd_vel``, data lost by a killed recorder).

Why realtime mode: in lockstep (and pipelined) the sim waits for every command, so a stalled pipeline
freezes the world and nothing is ever "stale" — the policy's watchdog is even off (``--lockstep``).
At ``--realtime-factor 1`` the sim steps on wall time with the newest command, as a robot does, so a
killed node really leaves the robot without fresh inputs; and sim time runs at wall speed, so the
policy's 0.5 s wall-clock stale rule and the robot's 0.5 s (sim-time) ``cmd_vel`` timeout mean the
same thing.

Clocks: every time below is ``time.monotonic()`` of this test process (the listener's receive time,
the kill time). The stop bound is measured on that clock: last sample of the killed node's output
received → first zero ``cmd_vel`` received, both over the same loopback hop.
"""

from __future__ import annotations

import math
import os
import random
import signal
import threading
import time
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from mesa_deploy.bus import Bus, ZenohSettings
from mesa_deploy.nodes.stack import StackConfig, StackRun

HERE = Path(__file__).parent
REPO = HERE.parents[1]
SHORT_SCENARIO = HERE.parent / "nodes" / "short_corridor.yaml"
# tests/nodes/short_corridor.yaml, 3.5 m instead of 2 m and a long time limit: room for several kills
FAULT_SCENARIO_TEXT = (SHORT_SCENARIO.read_text()
                       .replace("../../maps/corridor.yaml", str(REPO / "maps" / "corridor.yaml"))
                       .replace("time_limit_s: 30.0", "time_limit_s: 150.0")
                       .replace("start: [4.0, 0.0, 0.0]", "start: [3.0, 0.0, 0.0]")
                       .replace("goal: [6.0, 0.0]", "goal: [6.5, 0.0]"))  # fmt: skip
STOP_BOUND_S = 0.5  # the policy publishes a stop at most this long after its inputs went quiet
# Allowance for scheduling and transport on a contended 2-core CI machine (two hops through zenoh,
# seven busy processes); the measured figures are reported in docs/reliability.md.
STOP_SLACK_S = 0.25
V_MAX_MPS, W_MAX_RADPS = 0.22, 2.84  # TurtleBot3 burger limits
OUTPUT_TOPIC = {"sim": "scan", "localization": "amcl_pose", "detector": "humans", "planner": "subgoal",
                "policy": "cmd_vel"}  # fmt: skip
IN_FLIGHT_S = 0.3  # a killed process sends nothing, but its last samples may still be on the way


def write_scenario(directory: Path, goal_x_m: float = 6.5) -> Path:
    """The fault corridor (start x = 3 m) with its goal at ``goal_x_m`` on the corridor axis."""
    text = FAULT_SCENARIO_TEXT.replace("goal: [6.5, 0.0]", f"goal: [{goal_x_m}, 0.0]")
    assert "150.0" in text and f"[{goal_x_m}, 0.0]" in text and str(REPO) in text
    path = directory / f"fault_corridor_{goal_x_m}.yaml"
    path.write_text(text)
    return path


@pytest.fixture(scope="session")
def scenario_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("scenario")


@pytest.fixture(scope="session")
def fault_scenario(scenario_dir) -> Path:
    return write_scenario(scenario_dir)


def realtime_config(tmp: Path, name: str, scenario: Path, seed: int = 5, **kw) -> StackConfig:
    return StackConfig(map="corridor", scenario=str(scenario), episodes=1, seed=seed, mode="realtime",
                       realtime_factor=1.0, record=tmp / f"{name}.mcap", checkpoint="straight-line",
                       run_dir=tmp / name, zenoh=ZenohSettings(), **kw)  # fmt: skip


@dataclass
class Sample:
    t: float  # receive time (time.monotonic())
    stamp_ns: int  # header stamp (0 for cmd_vel: a Humble Twist has none)
    v: float = 0.0  # cmd_vel: command; odom, ground_truth/pose: forward speed [m/s]
    w: float = 0.0


class Listener:
    """A bus session of its own on the run's hub: receive time and stamp of every sample of ``topics``."""

    TOPICS = ("scan", "odom", "amcl_pose", "humans", "subgoal", "cmd_vel", "ground_truth/pose", "clock")

    def __init__(self, settings: ZenohSettings) -> None:
        """``settings``: ``StackRun.client_settings()`` (the run's hub takes only its own credential)."""
        self.samples: dict[str, list[Sample]] = defaultdict(list)
        self._lock = threading.Lock()
        # ordered, as every node's session: receive times then follow the order samples came over this
        # session's one link to the hub, so a command computed from a sample is never stamped before that
        # sample (with a Python thread per topic, a late `humans` thread made a fresh decision look like
        # one taken while the input was still stale)
        self.bus = Bus(settings, ordered=True)
        self.ready = threading.Event()  # subscribed (the hub exists only once the run has started)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._connect, daemon=True)

    def _connect(self) -> None:
        while not self._stop.is_set():
            try:
                self.bus.open()  # a zenoh client fails to open while its router is not up yet
            except Exception:  # noqa: BLE001 - BusError: retry
                self._stop.wait(0.1)
                continue
            for topic in self.TOPICS:
                self.bus.subscribe(topic, lambda rec, topic=topic: self._add(topic, rec))
            self.ready.set()
            return

    def __enter__(self) -> Listener:  # noqa: PYI034
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(30)
        self.bus.close()

    def _add(self, topic: str, rec: object) -> None:
        t = time.monotonic()
        s = Sample(t, int(getattr(rec, "stamp_ns", 0) or 0))
        if topic == "cmd_vel":
            s.v, s.w = float(rec.v_mps), float(rec.w_radps)  # type: ignore[attr-defined]
        elif topic in ("odom", "ground_truth/pose"):
            s.v, s.w = float(rec.linear_mps.x), float(rec.angular_radps.z)  # type: ignore[attr-defined]
        with self._lock:
            self.samples[topic].append(s)

    def get(self, topic: str) -> list[Sample]:
        with self._lock:
            return list(self.samples[topic])


@dataclass
class Kill:
    name: str
    pid: int
    t: float  # time.monotonic() of the SIGKILL
    sim_stamp_ns: int  # newest ground-truth stamp when it was sent


@dataclass
class Killer:
    """Kills nodes one after another, each at a seeded random moment after the stack recovered from
    the previous kill (restarted node ready again and the robot driven again)."""

    run: StackRun
    listener: Listener
    names: list[str]
    seed: int
    first_after_s: float = 2.0  # sim seconds into the episode before the first kill can come
    wait_range_s: tuple[float, float] = (0.5, 2.0)  # random extra sim seconds before each kill
    kills: list[Kill] = field(default_factory=list)
    error: str = ""

    def start(self) -> threading.Thread:
        t = threading.Thread(target=self._main, daemon=True)
        t.start()
        return t

    def _wait(self, cond, timeout_s: float = 120.0) -> bool:
        deadline = time.monotonic() + timeout_s
        while not cond():
            if (
                time.monotonic() > deadline
                or self.run.stop.is_set()
                or getattr(self.run, "sup", None)
                and self.run.sup.done
            ):
                return False
            time.sleep(0.01)
        return True

    def _main(self) -> None:
        rng = random.Random(self.seed)
        if not self._wait(
            lambda: self.listener.ready.is_set() and hasattr(self.run, "sup") and self.run._last_stamp > 0
        ):
            self.error = "the run never started"
            return
        base = self.run._last_stamp + int(self.first_after_s * 1e9)
        for name in self.names:
            at = base + int(rng.uniform(*self.wait_range_s) * 1e9)
            if not self._wait(lambda at=at: self.run._last_stamp >= at):
                self.error = f"episode ended before {name} could be killed"
                return
            pid = self.run.sup.pid(name)
            assert pid is not None
            k = Kill(name, pid, time.monotonic(), self.run._last_stamp)
            os.kill(pid, signal.SIGKILL)
            self.kills.append(k)
            ready = self.run.ready_dir / name
            # recovered: the new process is up and ready, and the robot got a moving command after that
            if not self._wait(lambda name=name, pid=pid, ready=ready: self.run.sup.nodes[name].restarts >= 1
                              and self.run.sup.pid(name) != pid and ready.exists()):  # fmt: skip
                self.error = f"{name} was not restarted"
                return
            t_ready = time.monotonic()
            if not self._wait(
                lambda t_ready=t_ready: any(
                    s.t > t_ready and s.v != 0.0 for s in self.listener.get("cmd_vel")[-20:]
                )
            ):
                self.error = f"the robot did not drive again after {name} restarted"
                return
            base = self.run._last_stamp


@dataclass
class StopGap:
    name: str
    last_input_t: float  # last sample of the killed node's output received
    first_zero_t: float  # first zero cmd_vel received after it (nan: none)
    fresh_t: float  # first sample of the output again (the restarted node)
    moving_while_stale: int  # non-zero cmd_vel between the first zero and fresh_t

    @property
    def gap_s(self) -> float:
        return self.first_zero_t - self.last_input_t


def stop_gap(listener: Listener, kill: Kill) -> StopGap:
    """Last fresh input → first zero cmd_vel for a killed node whose output the policy needs."""
    out = listener.get(OUTPUT_TOPIC[kill.name])
    before = [s.t for s in out if s.t < kill.t + IN_FLIGHT_S]
    after = [s.t for s in out if s.t >= kill.t + IN_FLIGHT_S]
    last = max(before)
    fresh = min(after) if after else math.inf
    cmds = [s for s in listener.get("cmd_vel") if last < s.t < fresh]
    zeros = [s.t for s in cmds if s.v == 0.0 and s.w == 0.0]
    first = min(zeros) if zeros else math.nan
    moving = sum(1 for s in cmds if zeros and s.t > first and (s.v != 0.0 or s.w != 0.0))
    return StopGap(kill.name, last, first, fresh, moving)


def sim_episode_end(run: StackRun) -> dict[str, str]:
    ends = [e for e in run.episode_events if e.get("event") == "end"]
    assert ends, run.episode_events
    return ends[-1]


@pytest.fixture
def report():
    """Collects 'name: value' lines printed at the end of a test (pytest -s shows them)."""
    lines: list[str] = []
    yield lines
    for line in lines:
        print(line)


def stamp_at(samples: list[Sample], t: float) -> int:
    """Sim stamp [ns] of the newest of ``samples`` (a stamped stream) received at or before ``t``."""
    before = [s for s in samples if s.t <= t]
    return before[-1].stamp_ns if before else samples[0].stamp_ns


@dataclass
class RecorderLoss:
    topic: str
    heard: int  # stamps the listener received before the kill
    lost: list[int]  # of those, the stamps missing from the recovered file
    tail_only: bool  # every lost stamp is newer than every recovered one (no holes)
    lost_s: float  # newest heard − newest recovered stamp [s]


def recorder_loss(listener: Listener, kill: Kill, recovered: dict[str, set[int]], topic: str) -> RecorderLoss:
    heard = {s.stamp_ns for s in listener.get(topic) if s.t < kill.t}
    rec = recovered.get("/" + topic, set())
    lost = sorted(heard - rec)
    newest_rec = max(rec) if rec else 0
    return RecorderLoss(topic, len(heard), lost, all(x > newest_rec for x in lost),
                        (max(heard) - newest_rec) / 1e9 if heard else 0.0)  # fmt: skip


def stamps_by_topic(path: Path) -> dict[str, set[int]]:
    """Header stamps per topic of an MCAP file (topics whose record has a ``stamp_ns``)."""
    from mesa_deploy.bus.mcap_tools import iter_valid_records
    from mesa_deploy.bus.messages import decode
    from mesa_deploy.bus.topics import topic_table

    table = topic_table()
    channels: dict[int, str] = {}
    out: dict[str, set[int]] = defaultdict(set)
    for rec in iter_valid_records(path):
        kind = type(rec).__name__
        if kind == "Channel":
            channels[rec.id] = rec.topic
        elif kind == "Message":
            topic = channels[rec.channel_id]
            row = table.get(topic.lstrip("/"))
            if row is not None and topic != "/diagnostics":
                stamp = getattr(decode(row.record, bytes(rec.data)), "stamp_ns", None)
                if stamp is not None:
                    out[topic].add(int(stamp))
    return out
