"""The launcher's hub takes only the run's own sessions, and only the policy's command and the sim's
pose inputs: a stranger's ``cmd_vel`` / ``goal_pose`` never arrives, nor another node's.

Real zenoh sessions on loopback: the hub and nodes configured as the launcher configures them
(:class:`~mesa_deploy.bus.run_auth.RunCredentials`), and strangers — no credential, a wrong
password, peer mode — that try to open a session to the hub's port and publish; then the run's own
roles, each publishing every guarded key.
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
from mesa_deploy.bus.run_auth import ROLES, RunCredentials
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
    other = RunCredentials.generate()
    assert cred.user("node") != other.user("node") and cred.password("node") != other.password("node")
    assert len({cred.password(r) for r in ROLES}) == len(ROLES) and len(cred.password("policy")) >= 32
    files = cred.write(tmp_path)
    for role in ROLES:
        text = files[role].read_text()
        assert cred.user(role) in text and cred.password(role) in text
        assert not [r for r in ROLES if r != role and cred.password(r) in text]  # a role holds only its own
    d = tmp_path / "zenoh"
    assert stat.S_IMODE(d.stat().st_mode) == 0o700
    assert {p.name: stat.S_IMODE(p.stat().st_mode) for p in d.iterdir()} == {
        "users.txt": 0o600,
        "hub.json5": 0o600,
        **{f"{r}.json5": 0o600 for r in ROLES},
    }
    assert (d / "users.txt").read_text() == "".join(f"{cred.user(r)}:{cred.password(r)}\n" for r in ROLES)
    assert not [r for r in ROLES if cred.password(r) in repr(cred) + files["hub"].read_text()]


def test_a_strangers_cmd_vel_and_goal_pose_are_refused(tmp_path):
    cred = RunCredentials.generate()
    cred.write(tmp_path)
    port = free_loopback_port()
    got: dict[str, list] = {"cmd_vel": [], "goal_pose": []}
    node = cred.node_base(ZenohSettings(), tmp_path, "node")
    lock = threading.Lock()

    def add(topic: str, rec: object) -> None:
        with lock:
            got[topic].append(rec)

    with Bus(hub_settings(port, cred.hub_base(ZenohSettings(), tmp_path))) as _hub, \
         Bus(node_settings(port, node)) as sim:  # fmt: skip
        for topic in got:
            sim.subscribe(topic, lambda rec, topic=topic: add(topic, rec))
        strangers = {"no credential": _stranger_conf(port),
                     "wrong password": _stranger_conf(port, user=cred.user("policy"), password=cred.password("policy") + "x"),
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
        # the run's own policy and sim get through: the refusals above are not a broken hub
        with Bus(node_settings(port, cred.node_base(ZenohSettings(), tmp_path, "policy"))) as policy, \
             Bus(node_settings(port, cred.node_base(ZenohSettings(), tmp_path, "sim"))) as sim_node:  # fmt: skip
            deadline = time.monotonic() + 10
            pub, goal = policy.publisher("cmd_vel"), sim_node.publisher("goal_pose")
            while (not got["cmd_vel"] or not got["goal_pose"]) and time.monotonic() < deadline:
                pub.publish(CmdVel(0.1, 0.0))
                goal.publish(PoseStamped(1, "map", Pose.from_xy_yaw(1.0, 2.0, 0.0)))
                time.sleep(0.05)
        time.sleep(0.3)
    assert got["cmd_vel"] and all(c.v_mps == pytest.approx(0.1) for c in got["cmd_vel"])
    assert got["goal_pose"] and all(g.pose.position_m.x == 1.0 for g in got["goal_pose"])


def test_every_run_gets_credentials_per_role_and_robot_mode_keeps_the_users_config(tmp_path):
    sim = StackRun(
        StackConfig(map="corridor", scenario="corridor", run_dir=tmp_path / "a"), log=lambda s: None
    )
    assert sim.credentials is not None
    assert sim.client_settings().config_overlay == str(tmp_path / "a" / "zenoh" / "node.json5")
    argv = {s.name: s.argv() for s in sim.launcher.specs()}
    for name, role in (("policy", "policy"), ("sim", "sim"), ("planner", "node"), ("map", "node")):
        assert argv[name][argv[name].index("--config-overlay") + 1] == str(
            tmp_path / "a" / "zenoh" / f"{role}.json5"
        )
    profile = str(tmp_path / "profile.json5")
    robot = StackRun(StackConfig(map="corridor", scenario=None, run_dir=tmp_path / "b",
                                 zenoh=ZenohSettings(config_file=profile)), log=lambda s: None)  # fmt: skip
    assert robot.credentials is not None and robot.client_settings().config_file == profile
    assert robot.client_settings().config_overlay == str(tmp_path / "b" / "zenoh" / "node.json5")


class Got:
    """(key, payload) pairs a subscriber saw, thread-safe."""

    def __init__(self) -> None:
        self.seen: set[tuple[str, bytes]] = set()
        self._lock = threading.Lock()

    def __call__(self, sample) -> None:
        with self._lock:
            self.seen.add((str(sample.key_expr), sample.payload.to_bytes()))

    def snapshot(self) -> set[tuple[str, bytes]]:
        with self._lock:
            return set(self.seen)


GUARDED = ("cmd_vel", "mesa/cmd_vel", "goal_pose", "initialpose")


@pytest.mark.parametrize("robot_mode", [False, True], ids=["sim", "robot-without-profile"])
def test_only_the_owner_role_publishes_commands_and_pose_inputs(tmp_path, robot_mode):
    """Every role publishes every guarded key through the hub; only the owner's arrive: the command
    (``cmd_vel`` and the ``--cmd-topic`` ``mesa/cmd_vel``) from the policy, ``goal_pose`` /
    ``initialpose`` from the sim; ``scan`` from anyone. ``robot-without-profile``: the hub also
    connects to a plain-TCP router (a bridge without authentication) where the samples are read."""
    cred = RunCredentials.generate()
    cred.write(tmp_path, cmd_topic="mesa/cmd_vel")
    port, robot_port = free_loopback_port(), free_loopback_port()
    got = Got()
    robot = None
    if robot_mode:
        robot = zenoh.open(
            ZenohSettings(mode="router", listen=(f"tcp/127.0.0.1:{robot_port}",)).to_zenoh_config()
        )
        subs = [robot.declare_subscriber(k, got) for k in (*GUARDED, "scan")]
    hub = hub_settings(port, cred.hub_base(ZenohSettings(), tmp_path))
    if robot_mode:
        hub = hub.replace(connect=(f"tcp/127.0.0.1:{robot_port}",))
    try:
        with Bus(hub) as hub_bus, Bus(node_settings(port, cred.node_base(ZenohSettings(), tmp_path, "node"))) as n, \
             Bus(node_settings(port, cred.node_base(ZenohSettings(), tmp_path, "sim"))) as s, \
             Bus(node_settings(port, cred.node_base(ZenohSettings(), tmp_path, "policy"))) as p:  # fmt: skip
            if not robot_mode:
                subs = [hub_bus.session.declare_subscriber(k, got) for k in (*GUARDED, "scan")]
            sessions = {"node": n.session, "sim": s.session, "policy": p.session}
            want = {("cmd_vel", b"policy"), ("mesa/cmd_vel", b"policy"), ("goal_pose", b"sim"),
                    ("initialpose", b"sim"), ("scan", b"node"), ("scan", b"sim"), ("scan", b"policy")}  # fmt: skip
            deadline = time.monotonic() + 10
            while not want <= got.snapshot() and time.monotonic() < deadline:
                for role, session in sessions.items():
                    for key in (*GUARDED, "scan"):
                        session.put(key, role.encode())
                time.sleep(0.05)
            time.sleep(0.3)
            assert got.snapshot() == want, sorted(got.snapshot() ^ want)
        del subs
    finally:
        if robot is not None:
            robot.close()
