"""Supervisor with small stand-in processes: restart on crash, final node ends the run, hang detection,
configuration errors fail at once, shutdown escalates to SIGKILL."""

from __future__ import annotations

import sys
import time

from mesa_deploy.nodes.supervisor import NodeSpec, Supervisor

PY = sys.executable


def script(code: str) -> list[str]:
    return [PY, "-c", code]


def run_until_done(sup: Supervisor, timeout_s: float = 20.0, beat: tuple[str, ...] = ()) -> None:
    deadline = time.monotonic() + timeout_s
    while not sup.done and time.monotonic() < deadline:
        for name in beat:
            sup.heartbeat(name)
        sup.poll()
        time.sleep(0.02)


def one_node(tmp_path, name: str, code: str, **options) -> Supervisor:
    """A supervisor of one scripted node, quiet and with fast restarts (``options`` override)."""
    options = {"restart_delay_s": 0.01, "log": lambda s: None, **options}
    return Supervisor([NodeSpec(name, lambda: script(code))], tmp_path / "logs", **options)


def test_a_crashing_node_is_restarted_and_the_final_node_ends_the_run(tmp_path):
    marker = tmp_path / "crashed"
    # crashes on its first run (no marker yet), then stays up
    flaky = script(
        f"import pathlib,sys,time; p=pathlib.Path({str(marker)!r});"
        "sys.exit(1) if not p.exists() and not p.touch() else time.sleep(60)"
    )
    final = script("import time; time.sleep(1.0)")
    sup = Supervisor(
        [NodeSpec("flaky", lambda: flaky), NodeSpec("sim", lambda: final, final=True)],
        tmp_path / "logs",
        restart_delay_s=0.05,
        log=lambda s: None,
    )
    sup.start()
    run_until_done(sup, beat=("flaky", "sim"))
    codes = sup.shutdown()
    assert sup.finished and not sup.failed
    assert sup.nodes["flaky"].restarts == 1 and sup.nodes["flaky"].exits == [1]
    assert codes["sim"] == 0 and codes["flaky"] is not None  # the survivor was stopped


def test_restarts_are_bounded(tmp_path):
    sup = one_node(tmp_path, "bad", "import sys; sys.exit(5)", max_restarts=2)
    sup.start()
    run_until_done(sup)
    sup.shutdown()
    assert sup.failed.startswith("bad exited with code 5") and sup.nodes["bad"].restarts == 2
    assert sup.nodes["bad"].exits == [5, 5, 5]


def test_configuration_error_is_not_retried(tmp_path):
    sup = one_node(tmp_path, "cfg", "import sys; sys.exit(2)")
    sup.start()
    run_until_done(sup)
    assert "configuration error" in sup.failed and sup.nodes["cfg"].restarts == 0


def test_a_silent_node_is_killed_and_restarted(tmp_path):
    sup = one_node(
        tmp_path,
        "hung",
        "import time; time.sleep(60)",
        health_timeout_s=0.3,
        startup_grace_s=0.0,
        max_restarts=1,
    )
    sup.start()
    run_until_done(sup, timeout_s=10)
    sup.shutdown()
    assert sup.nodes["hung"].exits[0] == -9  # SIGKILL
    assert sup.failed  # killed twice: the second time exceeds max_restarts=1


def test_shutdown_kills_a_node_that_ignores_sigterm(tmp_path):
    stubborn = script(
        "import signal,time,pathlib; signal.signal(signal.SIGTERM, signal.SIG_IGN);"
        f"pathlib.Path({str(tmp_path / 'up')!r}).touch(); time.sleep(60)"
    )
    sup = Supervisor(
        [NodeSpec("stubborn", lambda: stubborn, ready_file=tmp_path / "up")],
        tmp_path / "logs",
        stop_timeout_s=0.5,
        log=lambda s: None,
    )
    sup.start()
    assert sup.wait_ready(10)
    t0 = time.monotonic()
    codes = sup.shutdown()
    assert codes["stubborn"] == -9 and time.monotonic() - t0 < 5


def test_nodes_stop_when_their_supervisor_is_killed(tmp_path):
    """A launcher killed with SIGKILL cannot stop its children; they notice the parent change and exit."""
    import os
    import signal
    import subprocess

    ready = tmp_path / "ready"
    launcher = (
        "import sys, time, pathlib\n"
        "from mesa_deploy.nodes.supervisor import NodeSpec, Supervisor\n"
        f"spec = NodeSpec('map', lambda: [sys.executable, '-m', 'mesa_deploy.nodes.map', '--map', 'corridor',"
        f" '--diag-period', '0.1', '--ready-file', {str(ready)!r}], ready_file=pathlib.Path({str(ready)!r}))\n"
        f"sup = Supervisor([spec], pathlib.Path({str(tmp_path / 'logs')!r}), log=print)\n"
        "sup.start(); sup.wait_ready(60)\n"
        "print(sup.pid('map'), flush=True); time.sleep(60)\n"
    )
    proc = subprocess.Popen([PY, "-c", launcher], stdout=subprocess.PIPE, text=True)
    child = int(proc.stdout.readline())
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline:
        try:
            os.kill(child, 0)
        except ProcessLookupError:
            break
        time.sleep(0.1)
    else:
        os.kill(child, signal.SIGKILL)
        raise AssertionError("the node outlived its killed supervisor")
