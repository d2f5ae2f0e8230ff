"""MCAP recorder: readable by rosbags AnyReader and mcap_ros2; survives SIGKILL; recover/inspect."""

from __future__ import annotations

import argparse
import io
import os
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.records import Chunk, Schema
from mcap.stream_reader import StreamReader
from rosbags.highlevel import AnyReader

from mesa_deploy.bus import Bus, cli_inspect, cli_recover, free_loopback_port, hub_settings, node_settings
from mesa_deploy.bus.codec import get_codec
from mesa_deploy.bus.mcap_tools import McapFileError, inspect, iter_valid_records, recover
from mesa_deploy.bus.messages import CmdVel, LaserScan, TrackedHumans, encode
from mesa_deploy.bus.recorder import BusRecorder, McapRecorder, RecorderConfig
from mesa_deploy.errors import MesaError

with warnings.catch_warnings():  # mcap_ros2 warns about mcap_ros1 at import time
    warnings.simplefilter("ignore", DeprecationWarning)
    from mcap_ros2.reader import read_ros2_messages

ROOT = Path(__file__).resolve().parents[2]


def scan(i: int) -> LaserScan:
    return LaserScan(stamp_ns=i, frame_id="base_scan", range_max_m=3.5, ranges_m=np.full(360, i, np.float32))


def humans(i: int) -> TrackedHumans:
    return TrackedHumans(i, "map", [i], [[i, -i]], [[0.5, 0.0]], [0.3])


def write_sample(path_or_stream, n: int = 30, **cfg) -> None:
    """n scans, n humans, n cmd_vel at 10 Hz log time."""
    with McapRecorder(path_or_stream, config=RecorderConfig(**cfg)) as rec:
        for i in range(n):
            t = 1_000_000_000 + i * 100_000_000
            rec.write("/scan", LaserScan.MSGTYPE, encode(scan(i)), t)
            rec.write("/humans", TrackedHumans.MSGTYPE, encode(humans(i)), t)
            rec.write("/cmd_vel", CmdVel.MSGTYPE, encode(CmdVel(0.1 * i, -0.1 * i)), t)


def read_both(path: Path) -> tuple[dict, dict]:
    """Per-topic message lists from rosbags AnyReader and from mcap_ros2."""
    by_rosbags: dict[str, list] = {}
    with AnyReader([path], default_typestore=get_codec().typestore) as reader:
        for con, _t, raw in reader.messages():
            by_rosbags.setdefault(con.topic, []).append(reader.deserialize(raw, con.msgtype))
    by_mcap: dict[str, list] = {}
    for m in read_ros2_messages(str(path)):
        by_mcap.setdefault(m.channel.topic, []).append(m.ros_msg)
    return by_rosbags, by_mcap


def test_recording_reads_back_with_both_readers(tmp_path):
    path = tmp_path / "run.mcap"
    write_sample(path)
    rb, mc = read_both(path)
    assert {k: len(v) for k, v in rb.items()} == {"/scan": 30, "/humans": 30, "/cmd_vel": 30}
    assert {k: len(v) for k, v in mc.items()} == {"/scan": 30, "/humans": 30, "/cmd_vel": 30}
    assert [int(m.ranges[0]) for m in rb["/scan"]] == list(range(30))
    assert [int(m.ranges[0]) for m in mc["/scan"]] == list(range(30))
    assert (
        mc["/humans"][7].humans[0].id == 7 and mc["/humans"][7].humans[0].position.y == -7.0
    )  # own msg type
    assert rb["/cmd_vel"][3].linear.x == pytest.approx(0.3)
    summary = inspect(path)
    assert summary.complete and summary.profile == "ros2" and summary.message_count == 90
    assert summary.topics["/humans"].msgtype == "mesa_msgs/msg/TrackedHumans"
    assert summary.topics["/scan"].rate_hz == pytest.approx(10.0)
    assert summary.duration_s == pytest.approx(2.9)


def test_file_format_is_ros2_profile_ros2msg_cdr_zstd():
    buf = io.BytesIO()
    write_sample(buf, n=5, flush_period_s=0.0)
    buf.seek(0)
    recs = list(StreamReader(buf, emit_chunks=True).records)
    schemas = [r for r in recs if isinstance(r, Schema)]
    assert {s.encoding for s in schemas} == {"ros2msg"}
    tracked = next(s for s in schemas if s.name == "mesa_msgs/msg/TrackedHumans")
    assert (
        b"mesa_msgs/TrackedHuman[] humans" in tracked.data and b"MSG: mesa_msgs/TrackedHuman" in tracked.data
    )
    assert {r.compression for r in recs if isinstance(r, Chunk)} == {"zstd"}
    buf.seek(0)
    channels = [r for r in StreamReader(buf).records if type(r).__name__ == "Channel"]
    assert {c.message_encoding for c in channels} == {"cdr"}
    assert (
        "reliability: 2" in next(c for c in channels if c.topic == "/scan").metadata["offered_qos_profiles"]
    )


def test_open_chunk_reaches_the_file_within_the_flush_period(tmp_path):
    path = tmp_path / "live.mcap"
    rec = McapRecorder(path, config=RecorderConfig(flush_period_s=0.2))
    try:
        rec.write("/scan", LaserScan.MSGTYPE, encode(scan(1)))
        deadline = time.monotonic() + 5
        n = 0
        while n == 0 and time.monotonic() < deadline:  # the flusher thread, not a new write, must do it
            time.sleep(0.05)
            n = sum(1 for r in iter_valid_records(path) if type(r).__name__ == "Message")
        assert n == 1
    finally:
        rec.close()
    assert inspect(path).complete


@settings(max_examples=15, deadline=None)
@given(frac=st.floats(0.0, 1.0))
def test_recover_any_truncation_gives_a_complete_readable_file(tmp_path_factory, frac):
    tmp = tmp_path_factory.mktemp("trunc")
    full = tmp / "full.mcap"
    write_sample(full, n=40, chunk_size_bytes=4000)  # many chunks
    data = full.read_bytes()
    cut = tmp / "cut.mcap"
    cut.write_bytes(data[: max(8, int(len(data) * frac))])
    out = tmp / "fixed.mcap"
    got = recover(cut, out)
    again = inspect(out)
    assert again.complete and again.message_count == got.message_count
    assert got.message_count <= 120 and (frac < 1.0 or got.message_count == 120)
    if got.message_count:
        rb, mc = read_both(out)
        assert sum(map(len, rb.values())) == sum(map(len, mc.values())) == got.message_count
        assert [int(m.ranges[0]) for m in mc.get("/scan", [])] == list(range(len(mc.get("/scan", []))))


def test_bad_files_raise_mesa_error(tmp_path):
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not an mcap file at all")
    with pytest.raises(McapFileError, match=r"bad.mcap: not an MCAP file"):
        inspect(bad)
    with pytest.raises(McapFileError, match="cannot read"):
        inspect(tmp_path / "missing.mcap")
    with pytest.raises(McapFileError, match="not an MCAP file"):
        recover(bad, tmp_path / "out.mcap")
    assert not (tmp_path / "out.mcap").exists()
    good = tmp_path / "good.mcap"
    write_sample(good, n=2)
    with pytest.raises(McapFileError, match="is the input file"):
        recover(good, good)
    assert issubclass(McapFileError, MesaError)


def test_recover_refuses_a_hard_link_or_symlink_to_the_input(tmp_path):
    good = tmp_path / "good.mcap"
    write_sample(good, n=15)
    before = good.read_bytes()
    os.link(good, tmp_path / "hard.mcap")
    os.symlink(good, tmp_path / "soft.mcap")
    for alias in ("hard.mcap", "soft.mcap"):
        with pytest.raises(McapFileError, match="same inode"):
            recover(good, tmp_path / alias)
    assert good.read_bytes() == before and inspect(good).message_count == 45


def _chunk_spans(data: bytes) -> list[tuple[int, int]]:
    """(start, end) of every chunk record of a good file."""
    from mesa_deploy.bus.mcap_tools import _parse

    spans, pos = [], 8
    while pos < len(data) - 8:
        end, _ = _parse(data, pos)
        if data[pos] == 6:
            spans.append((pos, end))
        if data[pos] == 2:  # footer
            break
        pos = end
    return spans


def test_recover_skips_a_corrupt_chunk_and_keeps_the_rest(tmp_path):
    full = tmp_path / "full.mcap"
    write_sample(full, n=200, chunk_size_bytes=4000)  # ~100 chunks of a few messages
    data = full.read_bytes()
    spans = _chunk_spans(data)
    assert len(spans) > 50
    for frac in (0.05, 0.5):
        start, end = next(sp for sp in spans if sp[1] > len(data) * frac)
        bad = bytearray(data)
        bad[(start + 60 + end) // 2] ^= 0x10  # one flipped bit in the chunk's compressed records
        path = tmp_path / f"flip{frac}.mcap"
        path.write_bytes(bytes(bad))
        got = recover(path, tmp_path / f"fixed{frac}.mcap")
        assert got.skipped_records == 1 and got.error and not inspect(path).complete
        assert 600 - 12 <= got.message_count < 600  # one chunk lost, nothing else
        rb, mc = read_both(tmp_path / f"fixed{frac}.mcap")
        assert sum(map(len, mc.values())) == sum(map(len, rb.values())) == got.message_count
        stamps = [int(m.ranges[0]) for m in mc["/scan"]]
        assert stamps == sorted(stamps) and stamps[-1] == 199  # everything after the damage is kept
    # a damaged length field (it runs past the end): the walk resumes at the next chunk that checks
    start, _ = spans[len(spans) // 10]
    bad = bytearray(data)
    bad[start + 6] ^= 0x01
    (tmp_path / "len.mcap").write_bytes(bytes(bad))
    got = recover(tmp_path / "len.mcap", tmp_path / "len_fixed.mcap")
    assert got.skipped_records == 1 and 600 - 12 <= got.message_count < 600
    # a length one byte short: lands inside the chunk; resumes at the next one
    bad = bytearray(data)
    bad[start + 1] = (bad[start + 1] - 1) % 256
    (tmp_path / "short.mcap").write_bytes(bytes(bad))
    got = recover(tmp_path / "short.mcap", tmp_path / "short_fixed.mcap")
    assert 600 - 12 <= got.message_count < 600


def test_recover_reports_an_unwritable_or_full_output_without_a_traceback(tmp_path):
    good = tmp_path / "good.mcap"
    write_sample(good, n=200)
    with pytest.raises(McapFileError, match="cannot write"):
        recover(good, tmp_path / "no" / "such" / "dir" / "out.mcap")
    # a full disk: the file size limit makes the write fail as ENOSPC would (EFBIG), in a child process
    code = (
        "import resource, signal, sys\n"
        "from mesa_deploy.cli import main\n"
        "signal.signal(signal.SIGXFSZ, signal.SIG_IGN)\n"
        "resource.setrlimit(resource.RLIMIT_FSIZE, (20000, 20000))\n"
        f"sys.exit(main(['recover', {str(good)!r}, {str(tmp_path / 'out.mcap')!r}]))\n"
    )
    p = subprocess.run([sys.executable, "-c", code], check=False, capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "error:" in p.stderr and "cannot write" in p.stderr, p.stderr
    assert "Traceback" not in p.stderr
    assert not (tmp_path / "out.mcap").exists() and [q.name for q in tmp_path.iterdir()] == ["good.mcap"]


def test_cli_inspect_and_recover(tmp_path, capsys):
    from mesa_deploy.cli import COMMANDS

    assert ("inspect", "mesa_deploy.bus.cli_inspect") in [(c, m) for c, m, _ in COMMANDS]
    assert ("recover", "mesa_deploy.bus.cli_recover") in [(c, m) for c, m, _ in COMMANDS]
    path = tmp_path / "run.mcap"
    write_sample(path, n=10)
    p = argparse.ArgumentParser()
    cli_inspect.add_arguments(p)
    assert cli_inspect.run(p.parse_args([str(path)])) == 0
    out = capsys.readouterr().out
    assert "/scan" in out and "sensor_msgs/msg/LaserScan" in out and "complete" in out and "10.00" in out
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(path.read_bytes()[:-200])
    assert cli_inspect.run(p.parse_args([str(cut)])) == 1  # truncated: non-zero, says so
    assert "TRUNCATED" in capsys.readouterr().out
    p = argparse.ArgumentParser()
    cli_recover.add_arguments(p)
    assert cli_recover.run(p.parse_args([str(cut), str(tmp_path / "fixed.mcap")])) == 0
    assert "recovered 30 messages" in capsys.readouterr().out


def test_bus_recorder_maps_keys_to_topics_and_types(tmp_path):
    import zenoh

    port = free_loopback_port()
    path = tmp_path / "bus.mcap"
    with Bus(hub_settings(port)) as rec_bus, Bus(node_settings(port)) as node:
        assert node.wait_for_peers(1)
        rec = McapRecorder(path, rec_bus.codec)
        sink = BusRecorder(rec_bus, rec)
        pub = node.publisher("scan")
        deadline = time.monotonic() + 10
        while rec.count == 0 and time.monotonic() < deadline:  # until the recorder's subscription is known
            pub.publish(scan(0))
            time.sleep(0.05)
        for i in range(1, 6):
            pub.publish(scan(i))
        node.publisher("humans").publish(humans(3))
        cdr = zenoh.Encoding.APPLICATION_CDR.with_schema("std_msgs/msg/String")
        node.session.put("debug/text", bytes(get_codec().encode("std_msgs/msg/String",
                         get_codec().new("std_msgs/msg/String", data="hi"))), encoding=cdr)  # fmt: skip
        node.session.put("mystery", b"\x00\x01\x00\x00abcd")  # no type anywhere: skipped
        deadline = time.monotonic() + 5
        while (rec.count < 8 or "mystery" not in sink.skipped) and time.monotonic() < deadline:
            time.sleep(0.02)
        rec.close()
    s = inspect(path)
    assert s.topics["/scan"].count >= 6 and s.topics["/humans"].count == 1
    assert s.topics["/debug/text"].msgtype == "std_msgs/msg/String"
    assert "/mystery" not in s.topics and sink.skipped == {"mystery": 1}


@pytest.mark.slow
def test_sigkilled_recorder_loses_at_most_about_a_second(tmp_path):
    port = free_loopback_port()
    out, ready = tmp_path / "killed.mcap", tmp_path / "ready"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen(
        [sys.executable, "-m", "mesa_deploy.bus.record", "--out", str(out), "--listen", f"tcp/127.0.0.1:{port}",
         "--ready-file", str(ready), "--flush-period", "0.5"],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
    )  # fmt: skip
    sent_at: dict[int, float] = {}
    try:
        deadline = time.monotonic() + 60
        while not ready.exists():
            assert proc.poll() is None, proc.stderr.read().decode()
            assert time.monotonic() < deadline, "recorder did not start"
            time.sleep(0.05)
        with Bus(node_settings(port)) as bus:
            assert bus.wait_for_peers(1, timeout_s=20)
            time.sleep(0.5)  # the recorder's `**` subscription reaches us
            pub = bus.publisher("odom")  # reliable topic: nothing is dropped on the way
            from mesa_deploy.bus.messages import Odometry

            i = 0
            t0 = time.monotonic()
            while time.monotonic() - t0 < 2.0:  # > 1 s of publishing at ~50 Hz
                pub.publish(Odometry(stamp_ns=i))
                sent_at[i] = time.monotonic()
                i += 1
                time.sleep(0.02)
            t_kill = time.monotonic()
            proc.send_signal(signal.SIGKILL)
            proc.wait(timeout=10)
    finally:
        proc.kill()
    assert proc.returncode == -signal.SIGKILL
    before = inspect(out)
    assert not before.complete  # no footer: it really was killed mid-file
    stamps = []
    with out.open("rb"):
        for m in _messages(out):
            stamps.append(get_codec().decode("nav_msgs/msg/Odometry", m.data).header.stamp.nanosec)
    assert stamps, "nothing reached the disk"
    lost_s = t_kill - sent_at[max(stamps)]
    print(
        f"recorded {len(stamps)} of {len(sent_at)} messages; last recorded was sent {lost_s:.3f} s before SIGKILL"
    )
    assert lost_s <= 1.0, f"lost the last {lost_s:.2f} s"
    assert stamps == list(range(len(stamps)))  # a prefix, in order, nothing missing
    fixed = tmp_path / "fixed.mcap"
    summary = recover(out, fixed)
    assert summary.message_count == len(stamps)
    rb, mc = read_both(fixed)
    assert len(rb["/odom"]) == len(mc["/odom"]) == len(stamps)
    assert [m.header.stamp.nanosec for m in mc["/odom"]] == stamps


def _messages(path: Path):
    return [r for r in iter_valid_records(path) if type(r).__name__ == "Message"]


@pytest.mark.slow
def test_sigterm_closes_the_recording_cleanly(tmp_path):
    port = free_loopback_port()
    out, ready = tmp_path / "clean.mcap", tmp_path / "ready"
    proc = subprocess.Popen(
        [sys.executable, "-m", "mesa_deploy.bus.record", "--out", str(out), "--connect", f"tcp/127.0.0.1:{port}",
         "--namespace", "robot1", "--ready-file", str(ready)],
        env=dict(os.environ, PYTHONPATH=str(ROOT)), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        from mesa_deploy.bus import ZenohSettings

        with Bus(hub_settings(port, ZenohSettings(namespace="robot1"))) as bus:
            deadline = time.monotonic() + 60
            while not ready.exists() and time.monotonic() < deadline:
                assert proc.poll() is None, proc.stderr.read()
                time.sleep(0.05)
            assert bus.wait_for_peers(1, timeout_s=20)
            pub = bus.publisher("cmd_vel")
            t0 = time.monotonic()
            while inspect(out).message_count < 5 and time.monotonic() - t0 < 20:
                for _ in range(5):
                    pub.publish(CmdVel(0.1, 0.0))
                    time.sleep(0.02)
            proc.send_signal(signal.SIGTERM)
            _out, err = proc.communicate(timeout=20)
    finally:
        proc.kill()
    assert proc.returncode == 0, err
    s = inspect(out)
    assert s.complete and s.message_count >= 5 and list(s.topics) == ["/cmd_vel"]  # namespace stripped
    assert f"recorded {s.message_count} messages" in err


def test_mesa_deploy_main_reports_bad_files_without_traceback(tmp_path, capsys, monkeypatch):
    from mesa_deploy import cli

    monkeypatch.setattr(cli, "COMMANDS", [r for r in cli.COMMANDS if r[0] in ("inspect", "recover")])
    bad = tmp_path / "x.mcap"
    bad.write_text("hello")
    assert cli.main(["inspect", str(bad)]) == 2
    assert capsys.readouterr().err.startswith(f"error: {bad}: not an MCAP file")
    assert cli.main(["recover", str(tmp_path / "none.mcap"), str(tmp_path / "out.mcap")]) == 2
    assert "cannot read" in capsys.readouterr().err


def test_bus_recorder_records_only_payloads_that_decode(tmp_path):
    """Garbage on ros2 channels is counted, not written: both ROS readers decode the whole file."""
    path = tmp_path / "garbage.mcap"
    rng = np.random.default_rng(3)
    good = encode(scan(1))
    with Bus(hub_settings(free_loopback_port())) as bus:
        rec = McapRecorder(path, bus.codec)
        sink = BusRecorder(bus, rec)
        for i in range(40):
            sink.feed("scan", encode(scan(i)), "")
            sink.feed("scan", rng.integers(0, 256, int(rng.integers(0, 3000)), dtype=np.uint8).tobytes(), "")
            sink.feed("scan", good[: len(good) // 2], "")  # truncated
            sink.feed("cmd_vel", b"\x00\x01\x00\x00" + bytes(47), "")  # one byte short of a Twist
            sink.feed("cmd_vel", encode(CmdVel(0.1, 0.0)), "")
        rec.close()
    assert sink.undecodable == {"/scan": 80, "/cmd_vel": 40} and "Twist" in sink.last_undecodable
    rb, mc = read_both(path)
    assert (
        {k: len(v) for k, v in rb.items()}
        == {k: len(v) for k, v in mc.items()}
        == {"/scan": 40, "/cmd_vel": 40}
    )


def test_bus_recorder_records_a_resent_stamped_sample_once(tmp_path):
    """A lockstep resend re-publishes identical stamped samples: recorded once. Unstamped samples
    (a Humble Twist without the answered-scan tag) are always recorded."""
    from mesa_deploy.bus.stamp_tag import stamp_attachment

    path = tmp_path / "dups.mcap"
    with Bus(hub_settings(free_loopback_port())) as bus:
        rec = McapRecorder(path, bus.codec)
        sink = BusRecorder(bus, rec)
        for i in range(1, 11):
            for _ in range(3):  # the original and two resends
                sink.feed("scan", encode(scan(i)), "")
                sink.feed("cmd_vel", encode(CmdVel(0.2, 0.0)), "", stamp_attachment(i))
            sink.feed("cmd_vel", encode(CmdVel(0.2, 0.0)), "")  # untagged, same payload: kept every time
        sink.feed("scan", encode(scan(3)), "")  # an older stamp again, still in the window: a duplicate
        rec.close()
    assert sink.duplicates == {"/scan": 21, "/cmd_vel": 20}
    rb, mc = read_both(path)
    assert (
        {k: len(v) for k, v in rb.items()}
        == {k: len(v) for k, v in mc.items()}
        == {"/scan": 10, "/cmd_vel": 20}
    )


def test_standby_holds_its_window_and_takes_over_in_order(tmp_path):
    """A standby recorder (nodes/recorder.py) writes nothing, holds the last ``hold_s`` of samples by
    receive time, and on take-over writes them (with those times) before what arrives live."""
    from mesa_deploy.bus import Bus, ZenohSettings
    from mesa_deploy.bus.mcap_tools import iter_valid_records
    from mesa_deploy.bus.messages import LaserScan, decode, encode
    from mesa_deploy.bus.recorder import McapRecorder
    from mesa_deploy.nodes.recorder import LatchedOnceRecorder

    with Bus(ZenohSettings(listen=())) as bus:
        sink = LatchedOnceRecorder(bus, None, hold_s=0.5)
        t0 = 1_000_000_000_000
        for i in range(10):  # 0.1 s apart: only the last 0.5 s (stamps 4..9) are still held at the end
            sink.feed("scan", encode(LaserScan(stamp_ns=i + 1)), "", None, t0 + i * 100_000_000)
        assert sink.standby and sink.recorder is None
        out = tmp_path / "standby.mcap"
        rec = McapRecorder(out, bus.codec)
        assert sink.take_over(rec) == 6 and not sink.standby
        sink.feed("scan", encode(LaserScan(stamp_ns=99)), "")
        rec.close()
    msgs = [r for r in iter_valid_records(out) if type(r).__name__ == "Message"]
    assert [decode(LaserScan, bytes(m.data)).stamp_ns for m in msgs] == [5, 6, 7, 8, 9, 10, 99]
    assert [m.log_time for m in msgs[:6]] == [t0 + i * 100_000_000 for i in range(4, 10)]
