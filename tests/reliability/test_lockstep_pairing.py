"""Lockstep pairs each ``cmd_vel`` with the scan it answers by stamp (real sim process on loopback).

The test plays the pipeline: it answers every scan of a real ``mesa_deploy.nodes.sim`` process with a
command that depends on the scan's index, tagged with the scan's stamp as the policy node tags it.
In a second run a stranger's session also sends, before each answer, an untagged command and a
command tagged with a stamp the sim never published, and the pipeline replays its previous answer
(what a resend makes a node do). Pairing by count would take those for answers; by stamp the robot's
ground-truth path is the same, sample for sample, and the sim reports what it dropped.
"""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from mesa_deploy.bus import Bus, free_loopback_port, hub_settings, node_settings
from mesa_deploy.bus.config import settings_to_argv
from mesa_deploy.bus.messages import CmdVel, DiagnosticArray, LaserScan, Odometry
from mesa_deploy.bus.stamp_tag import attachment_stamp, stamp_attachment
from mesa_deploy.nodes.lockstep import AnswerBook, ResendTimer

HERE = Path(__file__).resolve().parent
pytestmark = pytest.mark.timeout(180)


def _command(k: int) -> tuple[float, float]:
    return 0.05 + 0.04 * (k % 4), 0.6 * ((k % 5) - 2)  # a different command at every step


def _run(forge: bool, sim_args: tuple[str, ...] = (), answer: bool = True,
         rc: int = 0) -> tuple[dict[int, tuple[float, float, float]], dict[str, str], str]:  # fmt: skip
    port = free_loopback_port()
    poses: dict[int, tuple[float, float, float]] = {}
    ends: list[dict[str, str]] = []
    times: list[float] = []  # first scan, end status [s monotonic]
    done = threading.Event()
    with (
        Bus(hub_settings(port)) as _hub,
        Bus(node_settings(port)) as me,
        Bus(node_settings(port)) as stranger,
    ):
        pub, forged = me.publisher("cmd_vel"), stranger.publisher("cmd_vel")
        stamps: list[int] = []
        lock = threading.Lock()

        def on_scan(scan: LaserScan) -> None:
            if not times:
                times.append(time.monotonic())
            if not answer:
                return
            with lock:
                if scan.stamp_ns in stamps:  # a resend: answer it again, as the nodes do
                    k = stamps.index(scan.stamp_ns)
                else:
                    k = len(stamps)
                    stamps.append(scan.stamp_ns)
                if forge:
                    forged.publish(
                        CmdVel(-0.2, 2.5, scan.stamp_ns)
                    )  # untagged (Humble Twist: no stamp at all)
                    forged.publish(CmdVel(-0.2, -2.5), attachment=stamp_attachment(scan.stamp_ns + 1))
                    if k:  # a replay of the previous answer
                        pub.publish(CmdVel(*_command(k - 1)), attachment=stamp_attachment(stamps[k - 1]))
                pub.publish(CmdVel(*_command(k), scan.stamp_ns), attachment=stamp_attachment(scan.stamp_ns))

        def on_truth(o: Odometry) -> None:
            q = o.pose.orientation
            poses[o.stamp_ns] = (o.pose.position_m.x, o.pose.position_m.y, q.z * q.w)

        def on_diag(d: DiagnosticArray) -> None:
            for st in d.statuses:
                if st.name == "sim/episode" and (st.message == "end" or st.level == st.ERROR):
                    ends.append(dict(st.values))
                    times.append(time.monotonic())
                    done.set()

        me.subscribe("scan", on_scan)
        me.subscribe("ground_truth/pose", on_truth)
        me.subscribe("diagnostics", on_diag)
        argv = [sys.executable, "-m", "mesa_deploy.nodes.sim", "--scenario", str(HERE / "lockstep_short.yaml"),
                "--episodes", "1", *sim_args, *settings_to_argv(node_settings(port))]  # fmt: skip
        proc = subprocess.run(argv, capture_output=True, text=True, timeout=150, check=False)
        assert proc.returncode == rc, proc.stderr[-3000:]
        assert done.wait(5)
    ends[0]["_run_s"] = str(times[-1] - times[0])
    return poses, ends[0], proc.stderr


@pytest.fixture(scope="module")
def clean_run() -> tuple[dict[int, tuple[float, float, float]], dict[str, str], str]:
    return _run(forge=False)


@pytest.mark.slow
def test_forged_and_replayed_commands_do_not_shift_the_command_to_step_mapping(clean_run):
    clean, clean_end, clean_err = clean_run
    dirty, dirty_end, dirty_err = _run(forge=True)
    assert len(clean) >= 30 and clean.keys() == dirty.keys()
    for stamp in sorted(clean):
        assert dirty[stamp] == pytest.approx(clean[stamp], abs=1e-9), stamp
    moved = max(abs(p[0] - 4.0) for p in clean.values())
    assert moved > 0.1  # the commands did drive the robot (the comparison is not of a robot at rest)
    assert clean_end["cmd_duplicates"] == clean_end["cmd_unstamped"] == clean_end["cmd_unexpected"] == "0"
    steps = int(dirty_end["steps"])
    assert int(dirty_end["cmd_unstamped"]) >= steps and int(dirty_end["cmd_unexpected"]) >= steps
    assert int(dirty_end["cmd_duplicates"]) >= steps - 1
    assert "not paired with a scan and dropped" in dirty_err and "not paired" not in clean_err


def test_answer_book_pairs_by_stamp_and_classifies_the_rest():
    book = AnswerBook()
    book.expect(100)
    book.expect(200)
    assert book.add(0.1, 0.0, None) == "unstamped"
    assert book.add(0.2, 0.0, 300) == "unexpected"
    assert book.add(0.3, 0.1, 200) == "answer"
    assert book.add(0.4, 0.0, 200) == "duplicate"
    assert not book.wait(100, 0.01) and book.wait(200, 0.0) and book.get(200) == (0.3, 0.1)
    assert book.counters() == {"cmd_duplicates": 1, "cmd_unexpected": 1, "cmd_unstamped": 1}
    book.new_episode()
    assert book.add(0.3, 0.1, 200) == "unexpected"  # a late answer to the last episode


def test_stamp_tag_round_trip_and_foreign_attachments():
    assert attachment_stamp(stamp_attachment(1_700_000_000_123_456_789)) == 1_700_000_000_123_456_789
    assert attachment_stamp(stamp_attachment(-5)) == -5
    assert attachment_stamp(None) is None and attachment_stamp(b"") is None
    assert attachment_stamp(b"x" * 16) is None  # same size, another tag (e.g. someone else's metadata)
    assert attachment_stamp(stamp_attachment(7) + b"\0") is None


def test_resend_timer_follows_the_latency_and_backs_off():
    t = ResendTimer(min_s=0.05, max_s=2.0)
    assert t.timeout() == 2.0  # nothing measured: the start-up wait
    for _ in range(50):
        t.observe(0.010)
    assert t.timeout() == pytest.approx(0.05)  # steady 10 ms: the floor
    for _ in range(50):
        t.observe(0.300)
    assert 0.3 <= t.timeout() < 0.5
    base = t.timeout()
    assert [t.wait(n) for n in range(7)] == pytest.approx([base] * 5 + [2 * base, min(2.0, 4 * base)])
    t.observe(10.0)  # one huge latency is bounded by max_s
    assert t.timeout() == 2.0


@pytest.mark.slow
def test_lossy_lockstep_finishes_and_a_dead_pipeline_gives_up_with_the_reason(clean_run):
    """30 % of the commands lost on the sim's subscription: every step still gets its own answer
    (same path as the loss-free run), each loss costs about one answer latency, not 2 s."""
    clean, clean_end, _ = clean_run
    lossy, end, _ = _run(forge=False, sim_args=("--fault-drop", "0.3", "--fault-topics", "cmd_vel"))
    wall, clean_wall = float(end["_run_s"]), float(clean_end["_run_s"])
    assert lossy.keys() == clean.keys() and all(lossy[k] == pytest.approx(clean[k], abs=1e-9) for k in clean)
    steps, resends = int(end["steps"]), int(end["resends"])
    assert steps == 30 and resends >= 3  # seeded drops: some answers were lost and resent
    print(
        f"\nlockstep, 30 % cmd_vel loss: {steps} steps, {resends} resends, first scan to end {wall:.2f} s "
        f"(loss-free {clean_wall:.2f} s)"
    )
    assert wall < clean_wall + 0.5 * resends  # a fixed 2 s resend timeout would take 2 s per resend
    # nobody answers: gives up after --max-resends resends of the first answered step, says why
    _, status, err = _run(forge=False, answer=False, rc=3, sim_args=("--max-resends", "3"))
    assert "gave up: no cmd_vel answering the scan stamped" in err and "after 3 resends" in err
    assert "Traceback" not in err
    assert status["event"] == "gave_up" and "no cmd_vel answering" in status["reason"]
