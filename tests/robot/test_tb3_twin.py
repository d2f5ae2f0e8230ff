"""``mesa-deploy robot`` end to end against the TurtleBot3 twin (tests/robot/tb3_twin.py): to a goal on
Humble and Jazzy payloads with LDS-01 and LDS-02 scans in a namespace; a WiFi outage and a SIGKILL of
the policy node while driving, each with at most 0.1 m of blind travel (the watchdog's rule in front
of the firmware), where the bare firmware would have driven on."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from tb3_twin import TB3Twin, TwinConfig

from mesa_deploy.bus import free_loopback_port
from mesa_deploy.nav.map_file import load_map
from mesa_deploy.nodes.map import resolve_map

pytestmark = [pytest.mark.slow, pytest.mark.timeout(200)]
BLIND_MAX_M = 0.1  # issue requirement at 0.21 m/s


def _stack(port: int, cfg: TwinConfig, goal: tuple[float, float], run_dir: Path) -> subprocess.Popen:
    x, y, yaw = cfg.start
    return subprocess.Popen(
        [sys.executable, "-m", "mesa_deploy.cli", "robot", "--connect", f"tcp/127.0.0.1:{port}",
         "--namespace", cfg.namespace, "--ros-distro", cfg.distro, "--map", "corridor",
         "--start", str(x), str(y), str(yaw), "--goal", str(goal[0]), str(goal[1]),
         "--checkpoint", "straight-line", "--run-dir", str(run_dir)],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True,
    )  # fmt: skip


def _children(pid: int) -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                if int((d / "stat").read_text().rsplit(")", 1)[1].split()[1]) == pid:
                    out.append(int(d.name))
            except (OSError, IndexError, ValueError):
                pass
    return out


def _node_pid(stack_pid: int, node: str) -> int | None:
    for pid in _children(stack_pid):
        try:
            if f"mesa_deploy.nodes.{node}" in Path(f"/proc/{pid}/cmdline").read_bytes().decode():
                return pid
        except OSError:
            pass
    return None


def _wait(cond, timeout_s: float, proc: subprocess.Popen, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not cond():
        if proc.poll() is not None:
            pytest.fail(
                f"stack exited ({proc.returncode}) while waiting for {what}:\n{proc.stdout.read().decode()}"
            )
        if time.monotonic() > deadline:
            proc.kill()
            pytest.fail(f"timed out waiting for {what}:\n{proc.communicate()[0].decode()[-3000:]}")
        time.sleep(0.05)


def _finish(proc: subprocess.Popen, twin: TB3Twin) -> str:
    proc.send_signal(signal.SIGINT)
    try:
        out = proc.communicate(timeout=40)[0].decode()
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    time.sleep(0.3)
    assert proc.returncode == 130, out
    assert twin.direct_cmds == 0, "the stack wrote cmd_vel itself, bypassing the watchdog"
    assert twin.received and twin.received[-1][1:] == (0.0, 0.0), "the stack's last word is not a stop"
    return out


def _near(twin: TB3Twin, goal: tuple[float, float], tol_m: float) -> bool:
    return math.hypot(twin.pose[0] - goal[0], twin.pose[1] - goal[1]) < tol_m


@pytest.mark.parametrize("distro, lidar, offset_s", [("jazzy", "lds02", -250.0)])
def test_twin_drives_to_the_goal(rclpy_env, tmp_path, distro, lidar, offset_s):
    cfg = TwinConfig(distro=distro, lidar=lidar, clock_offset_s=offset_s)
    goal = (5.5, 0.0)
    port = free_loopback_port()
    with TB3Twin(cfg, load_map(resolve_map("corridor")), port) as twin:
        proc = _stack(port, cfg, goal, tmp_path / "run")
        _wait(lambda: _near(twin, goal, 0.3), 120, proc, "the goal")
        out = _finish(proc, twin)
    moving = [v for _, v, _ in twin.received if v != 0.0]
    assert len(moving) >= 20, out[-2000:]
    gaps = [b[0] - a[0] for a, b in zip(twin.received, twin.received[1:])]
    print(
        f"{len(twin.received)} commands, gap p50 {sorted(gaps)[len(gaps) // 2]:.3f} s max {max(gaps):.3f} s; "
        f"watchdog stops with the link up: {twin.wd.timeouts}"
    )
    # the policy re-sends its fresh decision every 0.1 s between scans (LDS-02 at 5-10 Hz, a loaded
    # computer): the robot-side watchdog's 0.3 s rule must not make the robot stutter with the link up
    assert sorted(gaps)[len(gaps) // 2] < 0.16, f"command gap p50 {sorted(gaps)[len(gaps) // 2]:.3f} s"


def test_twin_link_outage_and_policy_kill_stop_within_0_1_m(rclpy_env, tmp_path):
    cfg = TwinConfig(distro="humble", lidar="lds01", clock_offset_s=37.0)
    goal = (6.5, 0.0)
    port = free_loopback_port()
    report = []
    with TB3Twin(cfg, load_map(resolve_map("corridor")), port) as twin:
        proc = _stack(port, cfg, goal, tmp_path / "run")
        _wait(lambda: twin.moving_time() > 1.5, 120, proc, "1.5 s of driving")
        report.append(
            f"watchdog stops while the link was up: {twin.wd.timeouts} in {len(twin.received)} commands"
        )
        # WiFi outage of 2 s while driving
        _wait(lambda: twin.snapshot()[-1].v > 0.1, 30, proc, "driving at speed")
        t0 = time.monotonic()
        twin.link(False)
        time.sleep(2.0)
        twin.link(True)
        blind, stop_s = twin.blind_travel(t0)
        bare = twin.shadow_blind_travel(t0, t0 + 2.0)
        report.append(
            f"outage 2 s: blind travel {blind:.3f} m, stopped after {stop_s:.3f} s; bare firmware {bare:.3f} m"
        )
        assert blind <= BLIND_MAX_M, report
        assert bare > 0.3, report  # the firmware alone keeps driving (the failure this guards against)
        # SIGKILL of the policy node while driving
        m = twin.moving_time()
        _wait(lambda: twin.moving_time() > m + 1.0, 60, proc, "driving again after the outage")
        pid = _node_pid(proc.pid, "policy")
        assert pid is not None
        _wait(lambda: twin.snapshot()[-1].v > 0.1, 30, proc, "driving at speed")
        t1 = time.monotonic()
        os.kill(pid, signal.SIGKILL)
        _wait(lambda: twin.blind_travel(t1)[1] < math.inf, 5, proc, "the robot to stop after the kill")
        blind, stop_s = twin.blind_travel(t1)
        report.append(f"policy SIGKILL: blind travel {blind:.3f} m, stopped after {stop_s:.3f} s")
        assert blind <= BLIND_MAX_M, report
        # the supervisor restarts the policy; the robot reaches the goal
        _wait(lambda: _near(twin, goal, 0.3), 120, proc, "the goal after the restart")
        _finish(proc, twin)
    print("; ".join(report))
