"""Helpers for the robot-side tests: the watchdog package on the path, a private ROS 2 domain on loopback."""

from __future__ import annotations

import os
import random
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
WATCHDOG_PKG = ROOT / "robot_side" / "mesa_cmd_watchdog"
for _p in (WATCHDOG_PKG, Path(__file__).resolve().parent):  # the watchdog package; helpers beside the tests
    if str(_p) not in sys.path:
        sys.path.insert(0, str(_p))


def ros_env() -> dict[str, str]:
    """DDS on this host only, in a domain of this test run (FastDDS, the Jazzy default)."""
    return {
        "ROS_DOMAIN_ID": str(random.Random(os.getpid()).randint(1, 100)),
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
        "ROS_LOCALHOST_ONLY": "1",
        "RMW_IMPLEMENTATION": "rmw_fastrtps_cpp",
        "PYTHONPATH": os.pathsep.join([str(WATCHDOG_PKG), os.environ.get("PYTHONPATH", "")]).rstrip(
            os.pathsep
        ),
    }


@pytest.fixture(scope="session")
def rclpy_env():
    """rclpy (the ``ros`` extra) with this run's environment; skips only if the extra is not installed."""
    pytest.importorskip("rclpy", reason="ROS 2 Jazzy wheels not installed (pip install -e '.[ros]')")
    env = ros_env()
    os.environ.update({k: v for k, v in env.items() if k != "PYTHONPATH"})
    return env
