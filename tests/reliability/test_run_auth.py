"""The sim hub takes only the run's own sessions: a stranger's ``cmd_vel`` / ``goal_pose`` never arrives.

Real zenoh sessions on loopback: the hub and a node configured as the launcher configures them
(:class:`~mesa_deploy.bus.run_auth.RunCredentials`), and strangers — no credential, a wrong
password, peer mode — that try to open a session to the hub's port and publish.
"""

from __future__ import annotations

import json
import stat
import threading
import time

import pytest
import zenoh

from mesa_deploy.bus import Bus, ZenohSettings, free_loopback_port, hub_settings, node_settings
from mesa_deploy.bus.messages import CmdVel, Pose, PoseStamped
from mesa_deploy.bus.run_auth import RunCredentials
from mesa_deploy.nodes.stack import StackConfig, StackRun


def _stranger_conf(port: int, mode: str = "client", user: str | None = None, password: str | None = None):
    conf = ZenohSettings(mode=mode, connect=(f"tcp/127.0.0.1:{port}",)).to_zenoh_config()
    conf.insert_json5("connect/timeout_ms", "2000")
    if user is not None:
        conf.insert_json5("transport/auth/usrpwd/user", json.dumps(user))
        conf.insert_json5("transport/auth/usrpwd/password", json.dumps(password))
    return conf


def test_files_are_private_and_the_password_is_never_shown(tmp_path):
    cred = RunCredentials.generate()
    assert cred != RunCredentials.generate() and len(cred.password) >= 32
    hub, node = cred.write(tmp_path)
    assert cred.user in node.read_text() and cred.password in node.read_text()
    d = tmp_path / "zenoh"
    assert stat.S_IMODE(d.stat().st_mode) == 0o700
    assert {p.name: stat.S_IMODE(p.stat().st_mode) for p in d.iterdir()} == {
        "users.txt": 0o600, "hub.json5": 0o600, "node.json5": 0o600}
    assert (d / "users.txt").read_text() == f"{cred.user}:{cred.password}\n"
    assert cred.password not in repr(cred) and cred.password not in hub.read_text()


def test_a_strangers_cmd_vel_and_goal_pose_are_refused(tmp_path):
    cred = RunCredentials.generate()
    cred.write(tmp_path)
    port = free_loopback_port()
    got: dict[str, list] = {"cmd_vel": [], "goal_pose": []}
    lock = threading.Lock()

    def add(topic: str, rec: object) -> None:
        with lock:
            got[topic].append(rec)

    with Bus(hub_settings(port, cred.hub_base(ZenohSettings(), tmp_path))) as _hub, \
         Bus(node_settings(port, cred.node_base(ZenohSettings(), tmp_path))) as sim:  # fmt: skip
        for topic in got:
            sim.subscribe(topic, lambda rec, topic=topic: add(topic, rec))
        strangers = {"no credential": _stranger_conf(port),
                     "wrong password": _stranger_conf(port, user=cred.user, password=cred.password + "x"),
                     "peer, no credential": _stranger_conf(port, mode="peer")}  # fmt: skip
        opened = []
        for name, conf in strangers.items():
            try:
                s = zenoh.open(conf)
            except Exception:  # noqa: BLE001, S112 - zenoh.ZError: no session, as wanted
                continue
            opened.append(name)  # a peer opens alone; it must still get nothing to the hub
            for _ in range(20):
                s.put("cmd_vel", b"\x00\x01\x00\x00" + bytes(48))
                s.put("goal_pose", b"\x00\x01\x00\x00" + bytes(80))
                time.sleep(0.01)
            s.close()
        assert set(opened) <= {"peer, no credential"}
        # the run's own node (same credential) gets through: the refusals above are not a broken hub
        with Bus(node_settings(port, cred.node_base(ZenohSettings(), tmp_path))) as policy:
            deadline = time.monotonic() + 10
            pub, goal = policy.publisher("cmd_vel"), policy.publisher("goal_pose")
            while (not got["cmd_vel"] or not got["goal_pose"]) and time.monotonic() < deadline:
                pub.publish(CmdVel(0.1, 0.0))
                goal.publish(PoseStamped(1, "map", Pose.from_xy_yaw(1.0, 2.0, 0.0)))
                time.sleep(0.05)
        time.sleep(0.3)
    assert got["cmd_vel"] and all(c.v_mps == pytest.approx(0.1) for c in got["cmd_vel"])
    assert got["goal_pose"] and all(g.pose.position_m.x == 1.0 for g in got["goal_pose"])


def test_sim_mode_runs_get_a_credential_and_robot_mode_keeps_the_users_config(tmp_path):
    sim = StackRun(StackConfig(map="corridor", scenario="corridor", run_dir=tmp_path / "a"), log=lambda s: None)
    assert sim.credentials is not None
    assert sim.client_settings().config_file == str(tmp_path / "a" / "zenoh" / "node.json5")
    robot = StackRun(StackConfig(map="corridor", scenario=None, run_dir=tmp_path / "b"), log=lambda s: None)
    assert robot.credentials is None and robot.client_settings().config_file is None
