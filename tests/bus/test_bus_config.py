"""Zenoh settings: loopback-only defaults, multicast and gossip off, explicit endpoints, config files,
CLI flags; the sockets real node processes open (launcher topology: router hub, client nodes)."""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from mesa_deploy.bus.config import (
    ZenohSettings,
    add_zenoh_arguments,
    endpoint_host,
    free_loopback_port,
    hub_settings,
    is_loopback_endpoint,
    node_settings,
    settings_from_args,
    settings_to_argv,
)  # fmt: skip
from mesa_deploy.bus.node_io import Bus
from mesa_deploy.errors import ConfigError

zenoh = pytest.importorskip("zenoh")


def parse(*argv: str) -> ZenohSettings:
    p = argparse.ArgumentParser()
    add_zenoh_arguments(p)
    return settings_from_args(p.parse_args(list(argv)))


def conf_json(settings: ZenohSettings, key: str):
    return json.loads(settings.to_zenoh_config().get_json(key))


def test_default_config_is_loopback_peer_without_multicast_or_gossip():
    s = ZenohSettings()
    assert conf_json(s, "mode") == "peer"
    assert conf_json(s, "listen/endpoints") == ["tcp/127.0.0.1:0"]
    assert conf_json(s, "connect/endpoints") == []
    assert conf_json(s, "scouting/multicast/enabled") is False
    assert conf_json(s, "scouting/gossip/enabled") is False
    # zenoh's own default would listen on every interface: we must override it
    assert json.loads(zenoh.Config().get_json("listen/endpoints"))["peer"] == ["tcp/[::]:0"]


def test_client_mode_listens_nowhere():
    assert conf_json(ZenohSettings(mode="client", connect=("tcp/127.0.0.1:7447",)), "listen/endpoints") == []


def test_launcher_topology_is_router_hub_and_client_nodes():
    base = ZenohSettings(namespace="tb3", distro="jazzy", gossip=True)  # hub/node never turn gossip on
    hub, node = hub_settings(7001, base), node_settings(7001, base)
    assert (hub.mode, hub.listen, hub.connect) == ("router", ("tcp/127.0.0.1:7001",), ())
    assert (node.mode, node.listen_endpoints, node.connect) == ("client", (), ("tcp/127.0.0.1:7001",))
    assert (node.namespace, node.distro) == ("tb3", "jazzy")
    for s in (hub_settings(7001), node_settings(7001)):
        assert conf_json(s, "scouting/multicast/enabled") is False
        assert conf_json(s, "scouting/gossip/enabled") is False
    assert conf_json(node_settings(7001), "connect/timeout_ms") == 30000  # waits for a hub started later
    p = argparse.ArgumentParser()
    add_zenoh_arguments(p)
    assert settings_from_args(p.parse_args(settings_to_argv(node_settings(7001)))).mode == "client"


@pytest.mark.parametrize(
    "ep, loop",
    [
        ("tcp/127.0.0.1:7447", True), ("tcp/127.5.6.7:1", True), ("udp/[::1]:7447", True),
        ("tcp/localhost:7447", True), ("tcp/127.0.0.1:0?iface=lo#rel=1", True), ("unixsock-stream//tmp/z.sock", True),
        ("tcp/0.0.0.0:7447", False), ("tcp/[::]:0", False), ("tcp/192.168.1.5:7447", False),
        ("tcp/robot.local:7447", False), ("serial//dev/ttyUSB0", False), ("tls/10.0.0.1:7447", False),
    ],
)  # fmt: skip
def test_is_loopback_endpoint(ep, loop):
    assert is_loopback_endpoint(ep) is loop


@given(st.integers(0, 255), st.integers(0, 255), st.integers(0, 255), st.integers(0, 65535))
def test_loopback_iff_127_slash_8(a, b, c, port):
    assert is_loopback_endpoint(f"tcp/{a}.{b}.{c}.1:{port}") is (a == 127)
    assert endpoint_host(f"tcp/{a}.{b}.{c}.1:{port}") == ("tcp", f"{a}.{b}.{c}.1")


def test_non_loopback_is_refused_unless_explicit():
    with pytest.raises(ConfigError, match=r"zenoh listen endpoint 'tcp/0.0.0.0:7447' is not on loopback"):
        ZenohSettings(listen=("tcp/0.0.0.0:7447",))
    with pytest.raises(ConfigError, match="connect endpoint 'tcp/10.1.2.3:7447'"):
        ZenohSettings(connect=("tcp/10.1.2.3:7447",))
    s = parse("--connect", "tcp/10.1.2.3:7447")  # typed on the command line: explicit
    assert s.allow_non_loopback and conf_json(s, "connect/endpoints") == ["tcp/10.1.2.3:7447"]
    with pytest.raises(ConfigError, match="not of the form"):
        ZenohSettings(connect=("nonsense",))
    with pytest.raises(ConfigError, match="mode 'server'"):
        ZenohSettings(mode="server")  # type: ignore[arg-type]


def test_cli_flags_round_trip_through_argv():
    s = parse("--connect", "tcp/127.0.0.1:7001", "--listen", "tcp/127.0.0.1:7002", "--namespace", "/robot1/",
              "--distro", "jazzy", "--mode", "client")  # fmt: skip
    assert (s.connect, s.listen, s.namespace, s.distro, s.mode) == (
        ("tcp/127.0.0.1:7001",),
        ("tcp/127.0.0.1:7002",),
        "robot1",
        "jazzy",
        "client",
    )
    p = argparse.ArgumentParser()
    add_zenoh_arguments(p)
    assert settings_from_args(p.parse_args(settings_to_argv(s))) == s
    d = parse()
    assert d == ZenohSettings(allow_non_loopback=False) and d.listen_endpoints == ("tcp/127.0.0.1:0",)
    assert d.mode is None and d.effective_mode == "peer"
    with pytest.raises(ConfigError, match="namespace 'bad ns'"):
        parse("--namespace", "bad ns")


def test_config_file_wins_but_unset_keys_stay_safe(tmp_path):
    f = tmp_path / "z.json5"
    f.write_text('{ mode: "peer", connect: { endpoints: ["tcp/127.0.0.1:7999"] } }')
    s = ZenohSettings(config_file=str(f))
    assert conf_json(s, "connect/endpoints") == ["tcp/127.0.0.1:7999"]
    assert conf_json(s, "listen/endpoints") == ["tcp/127.0.0.1:0"]  # not zenoh's [::]
    assert conf_json(s, "scouting/multicast/enabled") is False
    f.write_text(
        '{ listen: { endpoints: ["tcp/0.0.0.0:7447"] }, scouting: { multicast: { enabled: true } } }'
    )
    s = ZenohSettings(config_file=str(f))
    assert conf_json(s, "listen/endpoints") == ["tcp/0.0.0.0:7447"]  # the user's own file: as written
    assert conf_json(s, "scouting/multicast/enabled") is True
    s = ZenohSettings(config_file=str(f), listen=("tcp/127.0.0.1:7005",))  # flags override the file
    assert conf_json(s, "listen/endpoints") == ["tcp/127.0.0.1:7005"]
    f.write_text('{ mode: "client", connect: { endpoints: ["tcp/127.0.0.1:7999"] } }')
    assert conf_json(parse("--config", str(f)), "mode") == "client"  # no --mode: the file's
    assert conf_json(parse("--config", str(f)), "listen/endpoints") == []
    assert conf_json(parse("--config", str(f), "--mode", "peer"), "mode") == "peer"
    assert conf_json(hub_settings(7001, ZenohSettings(config_file=str(f))), "mode") == "router"


def test_bad_config_files_raise_config_error(tmp_path):
    with pytest.raises(ConfigError, match="zenoh config file not found"):
        ZenohSettings(config_file=str(tmp_path / "missing.json5")).to_zenoh_config()
    f = tmp_path / "bad.json5"
    f.write_text("{ bogus_key: 1 }")
    with pytest.raises(ConfigError, match=r"bad.json5: invalid zenoh config: .*bogus_key"):
        ZenohSettings(config_file=str(f)).to_zenoh_config()


def _own_socket_inodes(pid: int) -> set[str]:
    inodes = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            target = os.readlink(f"/proc/{pid}/fd/{fd}")
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    return inodes


def _ip(hexip: str) -> str:
    raw = bytes.fromhex(hexip)
    if len(raw) == 4:
        return socket.inet_ntop(socket.AF_INET, raw[::-1])
    # /proc stores IPv6 as four little-endian 32-bit words
    return socket.inet_ntop(socket.AF_INET6, b"".join(raw[i : i + 4][::-1] for i in range(0, 16, 4)))


def _sockets(pid: int) -> list[tuple[str, str, str, int, str, int]]:
    """(proto, state, local ip, local port, remote ip, remote port) of every inet socket of ``pid``.

    From /proc/<pid>/fd (socket inodes) and /proc/<pid>/net/{tcp,tcp6,udp,udp6}; state is the
    kernel's hex code ("0A" LISTEN, "01" ESTABLISHED, "07" UDP unconnected)."""
    inodes = _own_socket_inodes(pid)
    out = []
    for proto in ("tcp", "tcp6", "udp", "udp6"):
        with open(f"/proc/{pid}/net/{proto}") as fh:
            next(fh)
            for line in fh:
                cols = line.split()
                (lip, lport), (rip, rport), state, inode = (
                    cols[1].split(":"),
                    cols[2].split(":"),
                    cols[3],
                    cols[9],
                )
                if inode in inodes:
                    out.append((proto, state, _ip(lip), int(lport, 16), _ip(rip), int(rport, 16)))
    return out


def _listening_sockets(pid: int) -> list[tuple[str, str, int]]:
    """(proto, local ip, port) of every TCP socket in LISTEN and every UDP socket of ``pid``."""
    return [
        (p, lip, lport) for p, st, lip, lport, _r, _rp in _sockets(pid) if p.startswith("udp") or st == "0A"
    ]


def _is_loopback_ip(ip: str) -> bool:
    return ip.startswith(("127.", "::ffff:127.")) or ip in ("::1", "::ffff:127.0.0.1")


def test_open_sessions_listen_only_on_loopback_at_socket_level():
    port = free_loopback_port()
    before = set(_listening_sockets(os.getpid()))
    with Bus(hub_settings(port)) as hub, Bus(node_settings(port)) as node:
        assert node.wait_for_peers(1, timeout_s=10)
        opened = set(_listening_sockets(os.getpid())) - before
        assert opened == {("tcp", "127.0.0.1", port)}  # the hub's fixed port; a client node listens nowhere
        assert not [s for s in opened if s[0].startswith("udp")]  # no multicast scouting socket
        assert hub.session.info.zid() != node.session.info.zid()


ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_real_node_processes_listen_nowhere_and_talk_only_to_the_hub(tmp_path):
    """Two map-node processes started as the launcher starts them: no listener, no UDP socket (so no
    multicast membership and no multicast/gossip scouting), and exactly one TCP connection each, to
    the hub's loopback port (with gossip on, peers would also connect to each other)."""
    port = free_loopback_port()
    argv_bus = settings_to_argv(node_settings(port))
    assert argv_bus[:2] == ["--mode", "client"]
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
    procs = []
    with Bus(hub_settings(port)) as hub:
        try:
            for i in range(2):
                ready = tmp_path / f"ready{i}"
                cmd = [sys.executable, "-m", "mesa_deploy.nodes.map", "--map", "corridor",
                       "--ready-file", str(ready), *argv_bus]  # fmt: skip
                procs.append((subprocess.Popen(cmd, env=env, cwd=ROOT, stdout=subprocess.DEVNULL,
                                               stderr=subprocess.PIPE, text=True), ready))  # fmt: skip
            deadline = time.monotonic() + 60
            while not all(r.exists() for _p, r in procs) and time.monotonic() < deadline:
                assert all(p.poll() is None for p, _r in procs), [
                    p.stderr.read() for p, _r in procs if p.poll() is not None
                ]
                time.sleep(0.1)
            assert all(r.exists() for _p, r in procs)
            assert hub.get("map", timeout_s=5.0) is not None  # the nodes are really on the bus
            for p, _r in procs:
                socks = _sockets(p.pid)
                assert not [s for s in socks if s[0].startswith("udp")], socks
                assert not [s for s in socks if s[1] == "0A"], socks  # no listener at all
                established = [s for s in socks if s[1] == "01"]
                assert [(s[4], s[5]) for s in established] == [("127.0.0.1", port)], socks
                assert all(_is_loopback_ip(s[2]) for s in socks), socks
            hub_socks = _listening_sockets(os.getpid())
            assert ("tcp", "127.0.0.1", port) in hub_socks
            assert all(_is_loopback_ip(ip) for _proto, ip, _port in hub_socks), hub_socks
        finally:
            for p, _r in procs:
                p.terminate()
            for p, _r in procs:
                try:
                    p.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    p.kill()
