"""Zenoh session settings: safe loopback defaults, CLI flags, and the ``zenoh.Config`` they build.

How local processes find each other (no multicast, no gossip)
-------------------------------------------------------------
Multicast and gossip scouting are both off (loopback-only defaults), so discovery needs one known
address. The launcher picks a free loopback port ``P`` (:func:`free_loopback_port`); its own
session is a zenoh **router** listening on ``tcp/127.0.0.1:P`` (:func:`hub_settings`) and every
node is a zenoh **client** of it (:func:`node_settings`: ``--mode client --connect
tcp/127.0.0.1:P``, no listener at all). A router forwards between its clients, so every sample
goes node → hub → node: one extra loopback hop, measured with ``tools/bench/bus_latency.py``
(docs/bus.md). Checked with zenoh 1.10.2, gossip off: router hub + client nodes 5 of 5 samples
delivered; peer hub + peer nodes 0 of 5; router hub + peer nodes 0 of 5. A client waits up to
:data:`CLIENT_CONNECT_TIMEOUT_MS` for the hub when it starts first, and reconnects by itself when
the hub comes back.

Security defaults
-----------------
Nothing listens outside 127.0.0.1 and neither multicast nor gossip scouting runs unless the user
asks for it: ``ZenohSettings`` refuses a non-loopback endpoint unless ``allow_non_loopback`` is
set, which :func:`settings_from_args` does only for endpoints typed on the command line (an
explicit ``--connect tls/192.168.1.10:7447``). Tests check the sockets of real node processes
(tests/bus/test_bus_config.py).

``--config FILE`` (the hardware profile, ``configs/zenoh-robot.json5``, docs/security.md) is the
user's own zenoh JSON5 file and is used as written, except that (1) keys it leaves unset get the
loopback defaults above, never zenoh's built-in defaults (which listen on ``[::]`` and scout by
multicast), (2) ``--mode/--connect/--listen`` given with it override it, and (3)
:func:`load_zenoh_file` resolves its file names (``${ENV}`` variables, ``~``, relative to the
file's folder) and user/password (``${ENV}``), checks that every certificate/key/dictionary file
exists, and prefixes the access-control key expressions with the namespace.
"""

from __future__ import annotations

import argparse
import dataclasses
import ipaddress
import json
import os
import re
import socket
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from ..errors import ConfigError

Mode = Literal["peer", "client", "router"]
MODES: tuple[str, ...] = ("peer", "client", "router")
DISTROS: tuple[str, ...] = ("humble", "jazzy")  # ROS 2 message definitions the codec has (bus/codec.py)
RMWS: tuple[str, ...] = ("bridge", "zenoh")  # key schemes: zenoh-bridge-ros2dds, rmw_zenoh_cpp (rmw_zenoh.py)
LOOPBACK_ANY_PORT = "tcp/127.0.0.1:0"
# Protocols whose address is a host:port; anything else must be local-only (unix sockets).
_IP_PROTOCOLS = ("tcp", "udp", "tls", "quic", "ws")
_LOCAL_PROTOCOLS = ("unixsock-stream", "unixpipe")
# A client started before the hub retries for this long, then ``zenoh.open`` fails (ConfigError).
CLIENT_CONNECT_TIMEOUT_MS = 30_000


def endpoint_host(endpoint: str) -> tuple[str, str]:
    """``"tcp/127.0.0.1:7447?x#y"`` → ``("tcp", "127.0.0.1")``; IPv6 brackets are removed.

    Raises:
        ConfigError: not of the form ``<protocol>/<address>``.
    """
    proto, sep, rest = endpoint.partition("/")
    if not sep or not proto or not rest:
        raise ConfigError(f"zenoh endpoint {endpoint!r} is not of the form <protocol>/<address>")
    address = rest.split("?", 1)[0].split("#", 1)[0]
    if proto in _LOCAL_PROTOCOLS:
        return proto, address
    if address.startswith("["):
        host = address[1 : address.find("]")] if "]" in address else address
    else:
        host = address.rsplit(":", 1)[0] if ":" in address else address
    return proto, host


def is_loopback_endpoint(endpoint: str) -> bool:
    """True when ``endpoint`` can only reach this machine (127.0.0.0/8, ::1, localhost, unix socket)."""
    proto, host = endpoint_host(endpoint)
    if proto in _LOCAL_PROTOCOLS:
        return True
    if proto not in _IP_PROTOCOLS:
        return False
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False  # a host name other than localhost may resolve anywhere


@dataclass(frozen=True)
class ZenohSettings:
    """How a process joins the bus. Build with keywords; validated on construction."""

    mode: Mode | None = None  # peer, client (via a router) or router; None: the config file's, else peer
    connect: tuple[str, ...] = ()  # endpoints to connect to, e.g. ("tcp/127.0.0.1:7447",)
    listen: tuple[str, ...] | None = None  # None: peer/router listen on tcp/127.0.0.1:0, client none
    multicast_scouting: bool = False  # UDP multicast discovery on the LAN; off unless asked for
    gossip: bool = False  # gossip scouting (peers learn each other's locators); off, see module doc
    config_file: str | None = None  # a zenoh JSON5 config used as the base (see module doc)
    config_overlay: str | None = None  # a JSON file whose keys are set last (the launcher's run credential)
    namespace: str = ""  # key prefix, e.g. "robot1" → key "robot1/scan"
    distro: str = "humble"  # ROS 2 message definitions: "humble" or "jazzy"
    allow_non_loopback: bool = False  # set only for endpoints the user gave explicitly
    rmw: str = (
        "bridge"  # key scheme: "bridge" (zenoh-bridge-ros2dds) or "zenoh" (rmw_zenoh_cpp, bus/rmw_zenoh.py)
    )
    domain_id: int = 0  # ROS_DOMAIN_ID of the robot (rmw "zenoh" keys and liveliness tokens)

    def __post_init__(self) -> None:
        if self.mode is not None and self.mode not in MODES:
            raise ConfigError(f"zenoh mode {self.mode!r} is not one of {list(MODES)}")
        if self.distro not in DISTROS:
            raise ConfigError(f"distro {self.distro!r} is not one of {list(DISTROS)}")
        if self.rmw not in RMWS:
            raise ConfigError(f"rmw {self.rmw!r} is not one of {list(RMWS)}")
        if not isinstance(self.domain_id, int) or not 0 <= self.domain_id <= 232:
            raise ConfigError(f"domain_id {self.domain_id!r} must be an integer in [0, 232] (ROS_DOMAIN_ID)")
        object.__setattr__(self, "connect", tuple(self.connect))
        if self.listen is not None:
            object.__setattr__(self, "listen", tuple(self.listen))
        for field_name, eps in (("connect", self.connect), ("listen", self.listen or ())):
            for ep in eps:
                if not isinstance(ep, str):
                    raise ConfigError(f"zenoh {field_name} endpoint {ep!r} must be a string")
                if not is_loopback_endpoint(ep) and not self.allow_non_loopback:
                    raise ConfigError(
                        f"zenoh {field_name} endpoint {ep!r} is not on loopback; pass it explicitly on the "
                        f"command line (--{field_name}) or set allow_non_loopback=True"
                    )
        from .topics import normalize_namespace  # local import: topics imports nothing from here

        object.__setattr__(self, "namespace", normalize_namespace(self.namespace))

    @property
    def effective_mode(self) -> str:
        """``mode``, with ``None`` resolved to ``peer`` (a config file may still set its own)."""
        return self.mode or "peer"

    @property
    def listen_endpoints(self) -> tuple[str, ...]:
        """The endpoints actually listened on (resolving the ``None`` default by mode)."""
        if self.listen is not None:
            return self.listen
        return () if self.effective_mode == "client" else (LOOPBACK_ANY_PORT,)

    def replace(self, **changes: Any) -> ZenohSettings:
        return dataclasses.replace(self, **changes)

    def to_json(self) -> dict[str, Any]:
        """The zenoh config keys these settings set (``key path → value``), for inspection and tests."""
        out: dict[str, Any] = {"mode": self.effective_mode, "connect/endpoints": list(self.connect)}
        out["listen/endpoints"] = list(self.listen_endpoints)
        out["scouting/multicast/enabled"] = self.multicast_scouting
        out["scouting/gossip/enabled"] = self.gossip
        # latched topics use zenoh's AdvancedPublisher (node_io), whose cache needs timestamps
        out["timestamping/enabled"] = True
        # no shared memory: zenoh leaves its segments (~74 MB per stack run) in /dev/shm until
        # another zenoh process starts; the stack's samples are small enough for loopback TCP
        out["transport/shared_memory/enabled"] = False
        if self.effective_mode == "client":  # wait for the hub (start order does not matter), then fail
            out["connect/timeout_ms"] = CLIENT_CONNECT_TIMEOUT_MS
            out["connect/exit_on_failure"] = True
        return out

    def to_zenoh_config(self) -> Any:
        """A ``zenoh.Config`` for ``zenoh.open``.

        Raises:
            ConfigError: the config file cannot be read or zenoh rejects a value.
        """
        import zenoh

        if self.config_file:
            path = Path(self.config_file)
            conf = load_zenoh_file(path, self.namespace)
            # The file wins; keys it leaves unset get our safe values (see module doc). zenoh
            # reports an unset listen list as its per-mode default dict, unset values as null.
            mode = self.mode or json.loads(conf.get_json("mode")) or "peer"
            resolved = self.replace(mode=mode)
            defaults = ZenohSettings(mode=mode, gossip=self.gossip).to_json()
            explicit = self._explicit_keys
            for key, value in resolved.to_json().items():
                current = json.loads(conf.get_json(key))
                if (
                    key in explicit
                    or current is None
                    or (key == "listen/endpoints" and isinstance(current, dict))
                ):
                    _insert(conf, key, value if key in explicit else defaults[key], path)
            apply_overlay(conf, self.config_overlay)
            _check_tls_endpoints(conf, path)
            return conf
        conf = zenoh.Config()
        for key, value in self.to_json().items():
            _insert(conf, key, value, "<settings>")
        apply_overlay(conf, self.config_overlay)
        return conf

    @property
    def _explicit_keys(self) -> set[str]:
        """Config keys given explicitly alongside a config file (they override the file)."""
        keys = set()
        if self.mode is not None:
            keys.add("mode")
        if self.connect:
            keys.add("connect/endpoints")
        if self.listen is not None:
            keys.add("listen/endpoints")
        if self.multicast_scouting:
            keys.add("scouting/multicast/enabled")
        keys.add("timestamping/enabled")  # always: a latched topic's publisher cannot be declared without
        return keys


def _insert(conf: Any, key: str, value: Any, source: Any) -> None:
    try:
        conf.insert_json5(key, json.dumps(value))
    except Exception as exc:  # zenoh.ZError, e.g. a malformed endpoint
        raise ConfigError(f"{source}: zenoh rejects {key} = {value!r}: {exc}") from exc


def apply_overlay(conf: Any, overlay: str | Path | None) -> None:
    """Set every leaf of the JSON file ``overlay`` on ``conf`` (``{"a": {"b": 1}}`` sets ``a/b``), after
    the config file and the settings: the launcher's run credential and the hub's access control
    (bus/run_auth.py). Lists and ``access_control`` are set whole.

    Raises:
        ConfigError: the file cannot be read, is not a JSON object, or zenoh rejects a value.
    """
    if not overlay:
        return
    try:
        data = json.loads(Path(overlay).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise ConfigError(f"{overlay}: cannot read the zenoh config overlay ({exc})") from exc
    if not isinstance(data, dict):
        raise ConfigError(f"{overlay}: a zenoh config overlay must be a JSON object")

    def walk(prefix: str, value: Any) -> None:
        if isinstance(value, dict) and prefix != "access_control" and (value or not prefix):
            for k, v in value.items():
                walk(f"{prefix}/{k}" if prefix else str(k), v)
        else:
            _insert(conf, prefix, value, overlay)

    walk("", data)


def free_loopback_port() -> int:
    """A TCP port on 127.0.0.1 that is free right now (for the launcher's hub)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def hub_settings(port: int, base: ZenohSettings | None = None) -> ZenohSettings:
    """The launcher's hub: a zenoh router listening on ``tcp/127.0.0.1:port`` only, connecting nowhere.

    ``base`` supplies namespace, distro and config file; its mode, listen and connect are replaced
    (a caller may add the robot's endpoint to ``connect`` afterwards, as ``mesa-deploy robot`` does).
    """
    return (base or ZenohSettings()).replace(mode="router", listen=(f"tcp/127.0.0.1:{port}",), connect=())


def node_settings(port: int, base: ZenohSettings | None = None) -> ZenohSettings:
    """A node: a zenoh client of the hub on ``tcp/127.0.0.1:port``; it listens on nothing.

    A client keeps one session, to the first endpoint of ``connect`` it reaches, so endpoints a
    caller appends (the robot's bridge) are a fallback only; the hub forwards everything.
    """
    return (base or ZenohSettings()).replace(mode="client", listen=None, connect=(f"tcp/127.0.0.1:{port}",))


def add_zenoh_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--connect/--listen/--config/--config-overlay/--namespace/--mode/--multicast-scouting`` and
    :func:`add_robot_ros_arguments` (``--distro/--rmw/--domain``)."""
    g = parser.add_argument_group("bus (zenoh)")
    g.add_argument(
        "--connect",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="zenoh endpoint to connect to, e.g. tcp/127.0.0.1:7447 (repeatable)",
    )
    g.add_argument(
        "--listen",
        action="append",
        default=None,
        metavar="ENDPOINT",
        help="zenoh endpoint to listen on (repeatable; default tcp/127.0.0.1:0)",
    )
    g.add_argument(
        "--config",
        dest="zenoh_config",
        default=None,
        metavar="FILE",
        help="zenoh JSON5 config file (TLS, access control, ...); flags above override it",
    )
    g.add_argument(
        "--config-overlay",
        dest="zenoh_overlay",
        default=None,
        metavar="FILE",
        help="JSON file of zenoh keys set over --config (the launcher's per-run credential)",
    )
    g.add_argument("--namespace", default="", help="topic namespace, e.g. robot1 → key robot1/scan")
    g.add_argument(
        "--mode",
        dest="zenoh_mode",
        choices=MODES,
        default=None,
        help="zenoh mode (default: the --config file's, else peer)",
    )
    g.add_argument(
        "--multicast-scouting",
        action="store_true",
        help="enable UDP multicast discovery on the LAN (off by default)",
    )
    add_robot_ros_arguments(g)


def add_robot_ros_arguments(parser: argparse._ActionsContainer, distro_flag: str = "--distro") -> None:
    """Add the robot side's ROS 2 flags, the :class:`ZenohSettings` fields ``distro``, ``rmw`` and
    ``domain_id``: ``distro_flag`` (dest ``distro``), ``--rmw`` and ``--domain`` (dest ``domain_id``)."""
    parser.add_argument(
        distro_flag,
        dest="distro",
        choices=DISTROS,
        default="humble",
        help="the robot's ROS 2 distro: its message definitions (jazzy: cmd_vel is TwistStamped)",
    )
    parser.add_argument(
        "--rmw",
        choices=RMWS,
        default="bridge",
        help="how the robot's ROS 2 speaks zenoh, the key scheme: zenoh-bridge-ros2dds (default) or "
        "rmw_zenoh_cpp",
    )
    parser.add_argument(
        "--domain",
        dest="domain_id",
        type=int,
        default=0,
        help="the robot's ROS_DOMAIN_ID (with --rmw zenoh)",
    )


def settings_from_args(args: argparse.Namespace) -> ZenohSettings:
    """Settings from :func:`add_zenoh_arguments` flags; endpoints typed here count as explicit."""
    explicit = list(args.connect or []) + list(args.listen or [])
    return ZenohSettings(
        mode=args.zenoh_mode,
        connect=tuple(args.connect or ()),
        listen=tuple(args.listen) if args.listen else None,
        multicast_scouting=bool(args.multicast_scouting),
        config_file=args.zenoh_config,
        config_overlay=getattr(args, "zenoh_overlay", None),
        namespace=args.namespace,
        distro=args.distro,
        allow_non_loopback=bool(explicit),
        rmw=getattr(args, "rmw", "bridge"),
        domain_id=getattr(args, "domain_id", 0),
    )


def settings_to_argv(settings: ZenohSettings) -> list[str]:
    """Inverse of :func:`settings_from_args`, for a launcher starting child processes."""
    argv: list[str] = (["--mode", settings.mode] if settings.mode else []) + ["--distro", settings.distro]
    for ep in settings.connect:
        argv += ["--connect", ep]
    for ep in settings.listen or ():
        argv += ["--listen", ep]
    if settings.config_file:
        argv += ["--config", settings.config_file]
    if settings.config_overlay:
        argv += ["--config-overlay", settings.config_overlay]
    if settings.namespace:
        argv += ["--namespace", settings.namespace]
    if settings.multicast_scouting:
        argv.append("--multicast-scouting")
    if settings.rmw != "bridge":
        argv += ["--rmw", settings.rmw, "--domain", str(settings.domain_id)]
    return argv


# ---------------------------------------------------------------------------------------------
# Config files (the hardware profile): file names, credentials, namespace, checks
# ---------------------------------------------------------------------------------------------

# zenoh 1.10 config fields that name a file (certificates, keys, the user/password dictionary).
FILE_FIELDS: tuple[str, ...] = (
    "transport/link/tls/root_ca_certificate",
    "transport/link/tls/listen_private_key",
    "transport/link/tls/listen_certificate",
    "transport/link/tls/connect_private_key",
    "transport/link/tls/connect_certificate",
    "transport/auth/usrpwd/dictionary_file",
    "transport/auth/pubkey/public_key_file",
    "transport/auth/pubkey/private_key_file",
    "transport/auth/pubkey/known_keys_file",
)
SECRET_FIELDS: tuple[str, ...] = ("transport/auth/usrpwd/user", "transport/auth/usrpwd/password")
_ENV_RE = re.compile(r"\$\{([A-Za-z_][A-Za-z0-9_]*)\}|\$([A-Za-z_][A-Za-z0-9_]*)")


def expand_env(value: str, path: Path | str, field: str, *, secret: bool = False) -> str:
    """Replace ``${NAME}`` / ``$NAME`` in ``value`` from the environment.

    Raises:
        ConfigError: a variable is not set (naming file, field and variable; a secret's value is
            never printed).
    """

    def sub(m: re.Match[str]) -> str:
        name = m.group(1) or m.group(2)
        if name not in os.environ:
            shown = "<hidden>" if secret else repr(value)
            raise ConfigError(
                f"{path}: {field} = {shown} needs environment variable {name}, which is not set"
            )
        return os.environ[name]

    return _ENV_RE.sub(sub, value)


def load_zenoh_file(path: Path | str, namespace: str = "") -> Any:
    """Read a zenoh JSON5 file into a ``zenoh.Config`` with file names and credentials resolved.

    * every field of :data:`FILE_FIELDS` that is set: ``${ENV}`` expanded, ``~`` expanded, a
      relative name taken relative to the file's folder; the file must exist;
    * :data:`SECRET_FIELDS` (usrpwd user/password): ``${ENV}`` expanded (keep passwords out of the
      file, docs/security.md);
    * ``access_control/rules[*]/key_exprs``: prefixed with ``namespace/`` when a namespace is set
      (the profile lists the stack's keys without one, see :func:`stack_key_exprs`).

    Raises:
        ConfigError: the file is missing or invalid, a variable is unset, a named file is missing.
    """
    import zenoh

    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: zenoh config file not found")
    try:
        conf = zenoh.Config.from_file(str(path))
    except Exception as exc:  # zenoh.ZError
        raise ConfigError(f"{path}: invalid zenoh config: {exc}") from exc
    for field in FILE_FIELDS:
        value = json.loads(conf.get_json(field))
        if value is None:
            continue
        if not isinstance(value, str):
            raise ConfigError(f"{path}: {field} = {value!r} must be a file name (string)")
        resolved = Path(expand_env(value, path, field)).expanduser()
        if not resolved.is_absolute():
            resolved = path.resolve().parent / resolved
        if not resolved.is_file():
            raise ConfigError(f"{path}: {field} = {value!r}: file {resolved} not found")
        _insert(conf, field, str(resolved), path)
    for field in SECRET_FIELDS:
        value = json.loads(conf.get_json(field))
        if isinstance(value, str):
            _insert(conf, field, expand_env(value, path, field, secret=True), path)
    ns = _namespace(namespace)
    rules = json.loads(conf.get_json("access_control/rules"))
    if ns and rules:
        for rule in rules:
            rule["key_exprs"] = [
                k if k.startswith(ns + "/") else f"{ns}/{k}" for k in rule.get("key_exprs", [])
            ]
        _insert(conf, "access_control/rules", rules, path)
    return conf


def _namespace(namespace: str) -> str:
    from .topics import normalize_namespace  # local import: topics imports nothing from here

    return normalize_namespace(namespace)


def _check_tls_endpoints(conf: Any, path: Path) -> None:
    """A ``tls/`` endpoint needs its certificates configured; zenoh would otherwise fall back to
    the system's WebPKI roots (connect) or fail late (listen). Raises ConfigError naming the field."""
    tls = json.loads(conf.get_json("transport/link/tls"))
    need = {"connect/endpoints": ("root_ca_certificate",),
            "listen/endpoints": ("listen_certificate", "listen_private_key")}  # fmt: skip
    for key, fields in need.items():
        eps = json.loads(conf.get_json(key))
        eps = [e for v in eps.values() for e in v] if isinstance(eps, dict) else eps
        if any(str(e).startswith("tls/") for e in eps):
            for f in fields:
                if not tls.get(f):
                    raise ConfigError(
                        f"{path}: {key} has a tls/ endpoint but transport/link/tls/{f} is not set"
                    )


def stack_key_exprs(
    namespace: str = "", distro: str = "humble", rmw: str = "bridge", domain_id: int = 0
) -> list[str]:
    """The zenoh keys of every topic of the stack (mesa_deploy/bus/topics.py), for ACL allow-lists.

    ``rmw="zenoh"``: rmw_zenoh's keys with the type hash open, and its liveliness key space."""
    from .topics import key_for, topic_table

    if rmw == "zenoh":
        from .rmw_zenoh import topic_key_any_hash

        keys = [
            topic_key_any_hash(domain_id, t.name, t.msgtype, namespace) for t in topic_table(distro).values()
        ]
        return keys + [f"@ros2_lv/{domain_id}/**"]
    return [key_for(t, namespace) for t in topic_table(distro).values()]
