"""The hardware profile on loopback: TLS + user/password + access control, certificates made at run time.

The robot side is a zenoh router opened from ``configs/zenoh-bridge-ros2dds.json5`` (the config the
robot's zenoh-bridge-ros2dds runs with; only its file names and address are pointed at the
test's temporary files), the laptop side is the launcher's hub and a node opened from
``configs/zenoh-robot.json5`` through :class:`ZenohSettings`, exactly as ``mesa-deploy robot
--zenoh-config`` does. Shown: (a) right user/password over TLS delivers samples both ways on
stack keys, (b) a wrong password gets no session, (c) a key outside the allow-list is not
delivered even with the right password, (d) a plain-TCP client cannot talk to the TLS listener.
Also: the profile loader (variables, relative names, missing files, namespace) and that the
repository holds no private key or password.
"""

from __future__ import annotations

import datetime
import ipaddress
import json
import secrets
import subprocess
import threading
import time
from pathlib import Path

import pytest
import zenoh
from cryptography import x509  # dev extra (pyproject.toml): the test must run, never skip
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from mesa_deploy.bus import Bus, ZenohSettings, free_loopback_port, hub_settings, node_settings
from mesa_deploy.bus.config import load_zenoh_file, stack_key_exprs
from mesa_deploy.bus.messages import CmdVel, LaserScan, encode
from mesa_deploy.bus.run_auth import RunCredentials
from mesa_deploy.errors import ConfigError

ROOT = Path(__file__).resolve().parents[2]
LAPTOP_PROFILE = ROOT / "configs" / "zenoh-robot.json5"
ROBOT_PROFILE = ROOT / "configs" / "zenoh-bridge-ros2dds.json5"
USER = "mesa-laptop"


# ------------------------------------------------------------------ certificates (run time only)
def _name(cn: str) -> x509.Name:
    return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, cn)])


def _write_key(key: ec.EllipticCurvePrivateKey, path: Path) -> None:
    path.write_bytes(key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                       serialization.NoEncryption()))  # fmt: skip
    path.chmod(0o600)


def make_pki(d: Path) -> Path:
    """A CA and two leaf certificates (robot: server, CN robot; laptop: client, CN mesa-laptop), both
    valid for 127.0.0.1 and localhost, written as ca.pem, robot.pem/robot-key.pem, laptop.pem/laptop-key.pem."""
    now = datetime.datetime.now(datetime.UTC)
    life = {
        "not_valid_before": now - datetime.timedelta(minutes=5),
        "not_valid_after": now + datetime.timedelta(hours=2),
    }
    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca = (x509.CertificateBuilder().subject_name(_name("mesa test CA")).issuer_name(_name("mesa test CA"))
          .public_key(ca_key.public_key()).serial_number(x509.random_serial_number())
          .not_valid_before(life["not_valid_before"]).not_valid_after(life["not_valid_after"])
          .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
          .add_extension(x509.KeyUsage(digital_signature=True, key_cert_sign=True, crl_sign=True, content_commitment=False,
                                       key_encipherment=False, data_encipherment=False, key_agreement=False,
                                       encipher_only=False, decipher_only=False), critical=True)
          .add_extension(x509.SubjectKeyIdentifier.from_public_key(ca_key.public_key()), critical=False)
          .sign(ca_key, hashes.SHA256()))  # fmt: skip
    d.mkdir(parents=True, exist_ok=True)
    (d / "ca.pem").write_bytes(ca.public_bytes(serialization.Encoding.PEM))
    san = x509.SubjectAlternativeName(
        [x509.DNSName("localhost"), x509.IPAddress(ipaddress.ip_address("127.0.0.1"))]
    )
    for stem, cn, usage in (
        ("robot", "robot", ExtendedKeyUsageOID.SERVER_AUTH),
        ("laptop", USER, ExtendedKeyUsageOID.CLIENT_AUTH),
    ):
        key = ec.generate_private_key(ec.SECP256R1())
        cert = (x509.CertificateBuilder().subject_name(_name(cn)).issuer_name(ca.subject).public_key(key.public_key())
                .serial_number(x509.random_serial_number())
                .not_valid_before(life["not_valid_before"]).not_valid_after(life["not_valid_after"])
                .add_extension(san, critical=False)
                .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
                .add_extension(x509.ExtendedKeyUsage([usage]), critical=False)
                .add_extension(x509.AuthorityKeyIdentifier.from_issuer_public_key(ca_key.public_key()), critical=False)
                .sign(ca_key, hashes.SHA256()))  # fmt: skip
        (d / f"{stem}.pem").write_bytes(cert.public_bytes(serialization.Encoding.PEM))
        _write_key(key, d / f"{stem}-key.pem")
    return d


@pytest.fixture(scope="module")
def pki(tmp_path_factory) -> dict:
    d = make_pki(tmp_path_factory.mktemp("pki"))
    password = secrets.token_urlsafe(16)
    (d / "users.txt").write_text(f"{USER}:{password}\n")
    (d / "users.txt").chmod(0o600)
    return {"dir": d, "password": password}


@pytest.fixture
def laptop_env(pki, monkeypatch):
    monkeypatch.setenv("MESA_ZENOH_CERTS", str(pki["dir"]))
    monkeypatch.setenv("MESA_ZENOH_USER", USER)
    monkeypatch.setenv("MESA_ZENOH_PASSWORD", pki["password"])
    return pki


def open_robot(pki: dict, port: int):
    """The robot's side: the bridge's profile as a zenoh router, files pointed at the test's PKI."""
    conf = zenoh.Config.from_file(str(ROBOT_PROFILE))
    d = pki["dir"]
    conf.insert_json5("listen/endpoints", json.dumps([f"tls/127.0.0.1:{port}"]))
    for field, name in (("root_ca_certificate", "ca.pem"), ("listen_certificate", "robot.pem"),
                        ("listen_private_key", "robot-key.pem")):  # fmt: skip
        conf.insert_json5(f"transport/link/tls/{field}", json.dumps(str(d / name)))
    conf.insert_json5("transport/auth/usrpwd/dictionary_file", json.dumps(str(d / "users.txt")))
    return zenoh.open(conf)


def client_conf(pki: dict, endpoint: str, password: str, acl: bool = False):
    """A bare client of the robot (no laptop ACL in the way), failing after 2 s without a session."""
    conf = ZenohSettings(
        mode="client", connect=(endpoint,), config_file=str(LAPTOP_PROFILE)
    ).to_zenoh_config()
    if not acl:
        conf.insert_json5("access_control/enabled", "false")
    conf.insert_json5("transport/auth/usrpwd/password", json.dumps(password))
    conf.insert_json5("connect/timeout_ms", "2000")
    return conf


class Keys:
    """Thread-safe record of the keys a subscriber saw."""

    def __init__(self) -> None:
        self.seen: list[str] = []
        self._cv = threading.Condition()

    def __call__(self, sample) -> None:
        with self._cv:
            self.seen.append(str(sample.key_expr))
            self._cv.notify_all()

    def wait_for(self, key: str, timeout_s: float) -> bool:
        with self._cv:
            return self._cv.wait_for(lambda: key in self.seen, timeout=timeout_s)


def subscribe_each(session, keys: list[str], rec: Keys) -> list:
    """One subscriber per key, as the bridge and the nodes declare them (a ``**`` subscription is
    itself a declaration the allow-list refuses to pass on)."""
    return [session.declare_subscriber(k, rec) for k in keys]


def put_until(session, key: str, payload: bytes, keys: Keys, timeout_s: float = 10.0) -> bool:
    """Publish until ``key`` arrives (declarations propagate asynchronously)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        session.put(key, payload)
        if keys.wait_for(key, 0.1):
            return True
    return False


# ------------------------------------------------------------------ (a)-(d) on loopback
@pytest.mark.slow
def test_profiles_deliver_stack_keys_over_tls_both_ways_and_nothing_else(laptop_env, tmp_path):
    """(a) + (c) through the real laptop topology: hub (router, laptop profile + the run's overlay)
    --tls--> robot (bridge profile), node = client of the hub with the policy's run credential, as
    ``mesa-deploy robot`` starts them. Stack keys pass both ways; other keys do not."""
    robot_port, hub_port = free_loopback_port(), free_loopback_port()
    robot = open_robot(laptop_env, robot_port)
    try:
        at_robot = Keys()
        forbidden = ["secret/cmd", "cmd_vel_other", "robot2/cmd_vel"]
        subs = subscribe_each(robot, ["cmd_vel", "diagnostics", *forbidden], at_robot)
        base = ZenohSettings(config_file=str(LAPTOP_PROFILE))
        cred = RunCredentials.generate()
        cred.write(tmp_path, base)
        hub = hub_settings(hub_port, cred.hub_base(base, tmp_path)).replace(
            connect=(f"tls/127.0.0.1:{robot_port}",)
        )
        with (
            Bus(hub) as hub_bus,
            Bus(node_settings(hub_port, cred.node_base(base, tmp_path, "policy"))) as node,
        ):
            at_node = Keys()
            subs += subscribe_each(
                node.session, ["scan", "odom", *[k.replace("cmd", "scan") for k in forbidden]], at_node
            )
            assert node.wait_for_peers(1, timeout_s=10)
            assert hub_bus.wait_for_peers(1, timeout_s=10)  # the robot (a router; clients are not listed)
            assert len(list(hub_bus.session.info.routers_zid())) == 1
            cmd = encode(CmdVel(0.1, 0.0))
            assert put_until(node.session, "cmd_vel", cmd, at_robot)  # laptop -> robot
            assert put_until(robot, "scan", encode(LaserScan(stamp_ns=1)), at_node)  # robot -> laptop
            for key in forbidden:
                node.session.put(key, cmd)
                robot.put(key.replace("cmd", "scan"), b"x")
            # sent after the others on the same links: once these are in, the others had their chance
            assert put_until(node.session, "diagnostics", b"x", at_robot) and put_until(
                robot, "odom", b"x", at_node
            )
            time.sleep(0.3)
            assert not [k for k in at_robot.seen if k not in stack_key_exprs()], at_robot.seen
            assert not [k for k in at_node.seen if k not in stack_key_exprs()], at_node.seen
    finally:
        robot.close()


class Payloads:
    """Thread-safe record of (key, payload) pairs a subscriber saw."""

    def __init__(self) -> None:
        self.seen: list[tuple[str, bytes]] = []
        self._lock = threading.Lock()

    def __call__(self, sample) -> None:
        with self._lock:
            self.seen.append((str(sample.key_expr), sample.payload.to_bytes()))

    def keys_from(self, payload: bytes) -> set[str]:
        with self._lock:
            return {k for k, p in self.seen if p == payload}


COMMAND_KEYS = ["cmd_vel", "mesa/cmd_vel", "goal_pose", "initialpose"]


@pytest.mark.slow
def test_only_the_policy_gets_a_command_through_the_hub(laptop_env, tmp_path):
    """``mesa-deploy robot``'s hub with the laptop profile and the run's overlay: a second user of the
    run's dictionary (the ``node`` role: map, localization, detector, planner, recorder) gets every
    stack key through to the robot except ``cmd_vel`` / ``mesa/cmd_vel`` / ``goal_pose`` /
    ``initialpose``; the policy's user gets its command through (not a pose); the laptop's own user
    of ``users.txt`` with the right password gets no session on the hub at all."""
    robot_port, hub_port = free_loopback_port(), free_loopback_port()
    robot = open_robot(laptop_env, robot_port)
    try:
        at_robot = Payloads()
        subs = [robot.declare_subscriber(k, at_robot) for k in [*COMMAND_KEYS, "diagnostics"]]
        base = ZenohSettings(config_file=str(LAPTOP_PROFILE))
        cred = RunCredentials.generate()
        cred.write(tmp_path, base, cmd_topic="mesa/cmd_vel")
        hub = hub_settings(hub_port, cred.hub_base(base, tmp_path)).replace(
            connect=(f"tls/127.0.0.1:{robot_port}",)
        )
        with Bus(hub) as hub_bus, Bus(node_settings(hub_port, cred.node_base(base, tmp_path, "node"))) as other, \
             Bus(node_settings(hub_port, cred.node_base(base, tmp_path, "policy"))) as policy:  # fmt: skip
            assert hub_bus.wait_for_peers(1, timeout_s=10)
            laptop_user = ZenohSettings(mode="client", connect=(f"tcp/127.0.0.1:{hub_port}",),
                                        config_file=str(LAPTOP_PROFILE)).to_zenoh_config()  # fmt: skip
            laptop_user.insert_json5("connect/timeout_ms", "2000")
            with pytest.raises(Exception, match="Unable to connect"):
                zenoh.open(laptop_user)
            deadline = time.monotonic() + 10
            while time.monotonic() < deadline and not {"diagnostics", "mesa/cmd_vel"} <= (
                    at_robot.keys_from(b"other") | at_robot.keys_from(b"policy")):  # fmt: skip
                for key in [*COMMAND_KEYS, "diagnostics"]:
                    other.session.put(key, b"other")
                    policy.session.put(key, b"policy")
                time.sleep(0.05)
            for _ in range(10):  # the links have carried the allowed keys: the rest had their chance
                for key in COMMAND_KEYS:
                    other.session.put(key, b"other")
                    policy.session.put(key, b"policy")
                time.sleep(0.02)
            time.sleep(0.3)
            assert at_robot.keys_from(b"other") == {"diagnostics"}, at_robot.keys_from(b"other")
            assert at_robot.keys_from(b"policy") == {"cmd_vel", "mesa/cmd_vel", "diagnostics"}
        del subs
    finally:
        robot.close()


@pytest.mark.slow
def test_robot_acl_alone_blocks_other_keys_with_the_right_password(laptop_env):
    """(c) at the robot: a client with the right user/password over TLS and no ACL of its own."""
    port = free_loopback_port()
    robot = open_robot(laptop_env, port)
    try:
        at_robot = Keys()
        robot.declare_subscriber("**", at_robot)
        laptop = zenoh.open(client_conf(laptop_env, f"tls/127.0.0.1:{port}", laptop_env["password"]))
        try:
            assert len(list(laptop.info.routers_zid())) == 1
            assert put_until(laptop, "cmd_vel", b"x", at_robot)
            for key in ("secret/key", "cmd_vel/extra", "@/admin"):
                laptop.put(key, b"x")
            assert put_until(laptop, "goal_pose", b"x", at_robot)  # sent after them on the same link
            time.sleep(0.3)
            assert sorted(set(at_robot.seen)) == ["cmd_vel", "goal_pose"]
        finally:
            laptop.close()
    finally:
        robot.close()


@pytest.mark.slow
def test_wrong_password_and_plain_tcp_get_no_session(laptop_env):
    """(b) wrong password over TLS, (d) right password over plain TCP: zenoh.open fails (a client
    needs a session to open) and nothing reaches the robot; the right password opens (control)."""
    port = free_loopback_port()
    robot = open_robot(laptop_env, port)
    try:
        at_robot = Keys()
        robot.declare_subscriber("**", at_robot)
        for endpoint, password in ((f"tls/127.0.0.1:{port}", "wrong-" + laptop_env["password"]),
                                   (f"tcp/127.0.0.1:{port}", laptop_env["password"])):  # fmt: skip
            with pytest.raises(Exception, match="Unable to connect"):
                zenoh.open(client_conf(laptop_env, endpoint, password))
        ok = zenoh.open(client_conf(laptop_env, f"tls/127.0.0.1:{port}", laptop_env["password"]))
        ok.close()
        # the launcher's hub is a router: it does not fail, it just never gets the robot
        hub_port = free_loopback_port()
        bad = ZenohSettings(config_file=str(LAPTOP_PROFILE))
        hub = hub_settings(hub_port, bad).replace(connect=(f"tls/127.0.0.1:{port}",))
        conf = hub.to_zenoh_config()
        conf.insert_json5("transport/auth/usrpwd/password", json.dumps("wrong"))
        s = zenoh.open(conf)
        try:
            deadline = time.monotonic() + 3
            while time.monotonic() < deadline:
                s.put("cmd_vel", b"x")
                time.sleep(0.1)
            assert list(s.info.routers_zid()) == [] and at_robot.seen == []
        finally:
            s.close()
    finally:
        robot.close()


# ------------------------------------------------------------------ the loader
def test_profile_loads_with_variables_and_resolves_files(laptop_env):
    conf = load_zenoh_file(LAPTOP_PROFILE)
    tls = json.loads(conf.get_json("transport/link/tls"))
    assert tls["root_ca_certificate"] == str(laptop_env["dir"] / "ca.pem")
    assert tls["connect_certificate"] == str(laptop_env["dir"] / "laptop.pem")
    assert json.loads(conf.get_json("transport/auth/usrpwd/user")) == USER
    assert json.loads(conf.get_json("transport/auth/usrpwd/password")) == laptop_env["password"]
    s = ZenohSettings(config_file=str(LAPTOP_PROFILE))
    assert json.loads(s.to_zenoh_config().get_json("scouting/gossip/enabled")) is False
    assert json.loads(s.to_zenoh_config().get_json("listen/endpoints")) == ["tcp/127.0.0.1:0"]


def test_profile_allow_lists_are_the_topic_table():
    for path, rule in ((LAPTOP_PROFILE, "stack-keys"), (ROBOT_PROFILE, "stack-keys")):
        rules = json.loads(zenoh.Config.from_file(str(path)).get_json("access_control/rules"))
        keys = next(r["key_exprs"] for r in rules if r["id"] == rule)
        assert sorted(keys) == sorted(stack_key_exprs()), path
        assert (
            json.loads(zenoh.Config.from_file(str(path)).get_json("access_control/default_permission"))
            == "deny"
        )


def test_namespace_prefixes_acl_keys(laptop_env):
    rules = json.loads(load_zenoh_file(LAPTOP_PROFILE, "tb3_1").get_json("access_control/rules"))
    stack = next(r for r in rules if r["id"] == "stack-keys")
    assert sorted(stack["key_exprs"]) == sorted(stack_key_exprs("tb3_1"))
    acl = RunCredentials.generate().hub_acl(ZenohSettings(config_file=str(LAPTOP_PROFILE), namespace="tb3_1"),
                                            cmd_topic="mesa/cmd_vel")  # fmt: skip
    by_id = {r["id"]: r for r in acl["rules"]}
    assert by_id["stack-keys"]["key_exprs"] == stack["key_exprs"]  # the profile's robot link, namespaced
    assert by_id["run-not-node"]["key_exprs"] == ["tb3_1/cmd_vel", "tb3_1/goal_pose", "tb3_1/initialpose",
                                                  "tb3_1/mesa/cmd_vel"]  # fmt: skip
    assert by_id["run-not-policy"]["key_exprs"] == ["tb3_1/goal_pose", "tb3_1/initialpose"]
    assert acl["default_permission"] == "deny"


def test_unset_variable_names_file_field_and_variable_not_the_password(laptop_env, monkeypatch):
    monkeypatch.delenv("MESA_ZENOH_CERTS")
    with pytest.raises(
        ConfigError,
        match=r"zenoh-robot.json5: transport/link/tls/root_ca_certificate = "
        r"'\$\{MESA_ZENOH_CERTS\}/ca.pem' needs environment variable MESA_ZENOH_CERTS",
    ):
        load_zenoh_file(LAPTOP_PROFILE)
    monkeypatch.setenv("MESA_ZENOH_CERTS", str(laptop_env["dir"]))
    monkeypatch.delenv("MESA_ZENOH_PASSWORD")
    with pytest.raises(
        ConfigError, match=r"usrpwd/password = <hidden> needs environment variable MESA_ZENOH_PASSWORD"
    ):
        load_zenoh_file(LAPTOP_PROFILE)


def test_missing_certificate_and_relative_names(laptop_env, tmp_path):
    (laptop_env["dir"] / "laptop.pem").rename(tmp_path / "laptop.pem")
    try:
        with pytest.raises(
            ConfigError,
            match=r"zenoh-robot.json5: transport/link/tls/connect_certificate = "
            r"'\$\{MESA_ZENOH_CERTS\}/laptop.pem': file .*laptop.pem not found",
        ):
            ZenohSettings(config_file=str(LAPTOP_PROFILE)).to_zenoh_config()
    finally:
        (tmp_path / "laptop.pem").rename(laptop_env["dir"] / "laptop.pem")
    (tmp_path / "certs").mkdir()
    (tmp_path / "certs" / "ca.pem").write_bytes((laptop_env["dir"] / "ca.pem").read_bytes())
    f = tmp_path / "z.json5"
    f.write_text('{ transport: { link: { tls: { root_ca_certificate: "certs/ca.pem" } } } }')
    conf = load_zenoh_file(f)
    assert json.loads(conf.get_json("transport/link/tls/root_ca_certificate")) == str(
        tmp_path / "certs" / "ca.pem"
    )
    f.write_text('{ connect: { endpoints: ["tls/127.0.0.1:7447"] } }')
    with pytest.raises(
        ConfigError,
        match="z.json5: connect/endpoints has a tls/ endpoint but "
        "transport/link/tls/root_ca_certificate is not set",
    ):
        ZenohSettings(config_file=str(f)).to_zenoh_config()


def test_cli_config_flag_loads_the_profile(laptop_env):
    import argparse

    from mesa_deploy.bus import add_zenoh_arguments, settings_from_args

    p = argparse.ArgumentParser()
    add_zenoh_arguments(p)
    s = settings_from_args(p.parse_args(["--config", str(LAPTOP_PROFILE), "--connect", "tls/192.168.1.20:7447",
                                         "--mode", "client"]))  # fmt: skip
    conf = s.to_zenoh_config()
    assert json.loads(conf.get_json("connect/endpoints")) == ["tls/192.168.1.20:7447"]
    assert json.loads(conf.get_json("access_control/enabled")) is True


# ------------------------------------------------------------------ no secret in the repository
PRIVATE_KEY_MARK = "-----BEGIN " + "PRIVATE KEY-----"  # split so this file does not match itself
PEM_KEY_MARKS = (PRIVATE_KEY_MARK, "-----BEGIN EC " + "PRIVATE KEY-----", "-----BEGIN RSA " + "PRIVATE KEY-----",
                 "-----BEGIN OPENSSH " + "PRIVATE KEY-----", "-----BEGIN ENCRYPTED " + "PRIVATE KEY-----")  # fmt: skip


def _tracked_files() -> list[Path]:
    try:
        out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    return [ROOT / p for p in out.decode().split("\0") if p]


def test_no_private_key_or_password_in_the_repository():
    files = _tracked_files()
    for path in files:
        if not path.is_file() or path.stat().st_size > 5_000_000:
            continue
        data = path.read_bytes()
        for mark in PEM_KEY_MARKS:
            assert mark.encode() not in data, f"{path}: contains a private key"
        assert path.suffix not in (".key", ".p12", ".pfx"), f"{path}: key material file"
    for path in sorted((ROOT / "configs").glob("zenoh*.json5")):
        conf = zenoh.Config.from_file(str(path))
        pw = json.loads(conf.get_json("transport/auth/usrpwd/password"))
        assert pw is None or pw.startswith("${"), (
            f"{path}: transport/auth/usrpwd/password must come from the environment"
        )
        assert json.loads(conf.get_json("transport/auth/pubkey/private_key_pem")) is None, (
            f"{path}: inline key"
        )
