"""Bus tracing (MESA_BUS_TRACE): what a process logs, and that it stays off by default."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from mesa_deploy.bus.trace import ENV, read_traces

pytest.importorskip("zenoh")
HERE = Path(__file__).resolve().parent


def _run(tmp_path: Path, trace: bool) -> dict[str, list[tuple]]:
    env = {k: v for k, v in os.environ.items() if k != ENV}
    if trace:
        env[ENV] = str(tmp_path / "trace")
    subprocess.run([sys.executable, str(HERE / "trace_peer.py")], env=env, check=True, timeout=60)
    return read_traces(tmp_path / "trace") if (tmp_path / "trace").is_dir() else {}


def test_trace_logs_every_send_and_receive_with_its_stamp_and_ordered_times(tmp_path):
    traces = _run(tmp_path, trace=True)
    assert list(traces) == ["trace_peer"]
    events = traces["trace_peer"]
    sent = [e for e in events if e[0] == "pub" and e[1] == "scan"]
    got = {}
    for e in events:
        if e[0] == "rx" and e[1] == "scan":
            got.setdefault(e[2], e)
    assert {e[2] for e in sent} == {101, 102, 103} and set(got) == {101, 102, 103}
    for _, _, _, t_encode, t_put, t_sent in sent:
        assert t_encode <= t_put <= t_sent
    first_sent = {}
    for e in sent:
        first_sent.setdefault(e[2], e)
    for stamp, (_, _, _, t_rx, t_done) in got.items():
        # received after its first send started, and the callback returned after it was received
        assert first_sent[stamp][4] <= t_rx <= t_done
    # the process's garbage collections, the child's explicit gen0 and gen2 among them, with ordered times
    gcs = [e for e in events if e[0] == "gc"]
    assert {"gen0", "gen2"} <= {e[1] for e in gcs}
    assert all(e[2] >= 0 and 0 < e[3] <= e[4] for e in gcs)


def test_no_trace_without_the_environment_variable(tmp_path):
    assert _run(tmp_path, trace=False) == {}
    assert not (tmp_path / "trace").exists()
