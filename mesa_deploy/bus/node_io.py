"""A thin wrapper over one zenoh session that speaks topic-table records — what every node uses.

::

    from mesa_deploy.bus import Bus, ZenohSettings
    from mesa_deploy.bus.messages import LaserScan

    with Bus(ZenohSettings(connect=("tcp/127.0.0.1:7450",))) as bus:
        pub = bus.publisher("scan")
        bus.subscribe("cmd_vel", lambda cmd: print(cmd.v_mps))      # cmd: CmdVel
        pub.publish(LaserScan(stamp_ns=..., ranges_m=...))            # or raw CDR bytes

Topics are names from :mod:`mesa_deploy.bus.topics`; the key gets the settings' namespace. Payloads
carry the zenoh encoding ``application/cdr;<ros type>`` so a recorder can type keys it does not
know.

Latched topics (``map``, ``tf_static``, QoS transient-local) are served the way
zenoh-bridge-ros2dds serves a TRANSIENT_LOCAL route, so they meet the robot's in both directions:
the publisher is a zenoh ``AdvancedPublisher`` with a cache of the topic's depth and publisher
detection (the bridge's route toward a robot-side TRANSIENT_LOCAL reader is an ``AdvancedSubscriber``
with history and late-publisher detection: it gets the map at once, whoever starts first), and
:meth:`Bus.subscribe` on such a topic is an ``AdvancedSubscriber`` with history and late-publisher
detection (it gets the robot's ``tf_static`` that the bridge's cache holds, published before the
stack started). A plain zenoh ``get`` does not reach an AdvancedPublisher's cache, so the publisher
also answers plain queries on the topic's key with its last payload (:meth:`Bus.get`). Every session
runs with zenoh timestamping on, which the cache needs (:mod:`.config`).

Callbacks run on zenoh's threads: by default one Python thread per subscription (zenoh-python's
``indirect`` callbacks), with ``Bus(..., ordered=True)`` (every node) on the session's receiving thread
in arrival order. An undecodable payload is dropped and counted in
:attr:`Subscription.dropped`; an exception raised by the callback is logged and counted in
:attr:`Subscription.callback_errors` — neither ever stops the process.

Key schemes (``ZenohSettings.rmw``): ``"bridge"`` (default) keys a topic as zenoh-bridge-ros2dds
does (:func:`~mesa_deploy.bus.topics.key_for`); ``"zenoh"`` speaks rmw_zenoh_cpp
(:mod:`mesa_deploy.bus.rmw_zenoh`): ``<domain>/<topic>/<DDS type>/<type hash>`` keys, a node
liveliness token per bus and a publisher / subscription token per topic (so ``ros2 topic list`` on
the robot lists the stack's topics), and rmw_zenoh's attachment on every sample. A subscription
leaves the type hash open (``*``), so a robot whose hash differs still delivers.

Fault injection (tests, ``--fault-*`` node flags): ``Bus(settings, faults=FaultConfig(drop_prob=0.2,
delay_s=0.05))`` drops and delays the samples of matching subscriptions before they are decoded
(:mod:`mesa_deploy.bus.faults`); :attr:`Bus.faults` holds the counters.

Tracing (``MESA_BUS_TRACE=DIR``): publish and receive times of every sample, per process
(:mod:`mesa_deploy.bus.trace`, ``tools/bench/stack_trace.py``).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import Any, Self

from ..errors import CodecError, MesaError
from . import rmw_zenoh
from .codec import Codec, get_codec
from .config import ZenohSettings
from .faults import FaultConfig, FaultInjector
from .messages import decode, encode, msgtype_of
from .topics import Topic, get_topic, key_for, topic_table
from .trace import get_trace, now_ns

log = logging.getLogger(__name__)


class BusError(MesaError):
    """The zenoh session cannot be opened or used."""


class Publisher:
    """Publishes one topic; :meth:`publish` takes a record or ready CDR bytes.

    ``lossless``: reliable and blocking even where the topic's QoS is best effort. A best-effort
    sample that finds zenoh's transmit queue full waits ``wait_before_drop`` (1 ms by default) and is
    dropped, which happens whenever the process's zenoh threads are starved for a millisecond on a busy
    machine. The lockstep sim waits for the answer to every scan, so a dropped scan stalls the run
    for the resend timeout: its ``scan`` publisher is lossless (a ROS best-effort reader accepts a
    reliable writer).
    """

    def __init__(self, bus: Bus, topic: Topic, lossless: bool = False) -> None:
        import zenoh

        self.topic = topic
        self.key = bus.key(topic)
        self._codec = bus.codec
        self._codec.warm(msgtype_of(topic.record, self._codec))  # not in the first control step
        self._encoding = zenoh.Encoding.APPLICATION_CDR.with_schema(topic.msgtype)
        best_effort = topic.qos.reliability == "best_effort" and not lossless
        opts: dict[str, Any] = {
            "encoding": self._encoding,
            "congestion_control": zenoh.CongestionControl.DROP
            if best_effort
            else zenoh.CongestionControl.BLOCK,
            "priority": zenoh.Priority.INTERACTIVE_HIGH if topic.qos.express else zenoh.Priority.DATA,
            "express": topic.qos.express,
            "reliability": zenoh.Reliability.BEST_EFFORT if best_effort else zenoh.Reliability.RELIABLE,
        }
        if topic.qos.latched:  # the bridge's TRANSIENT_LOCAL route: cache = history depth (module doc)
            import zenoh.ext as zext

            self._pub = zext.declare_advanced_publisher(
                bus.session, self.key, cache=zext.CacheConfig(max_samples=topic.qos.depth),
                publisher_detection=True, **opts)  # fmt: skip
        else:
            self._pub = bus.session.declare_publisher(self.key, **opts)
        self.sent = 0
        self._last: bytes | None = None
        self._lock = threading.Lock()
        self._trace = get_trace()
        self._queryable = None
        if topic.qos.latched:
            self._queryable = bus.session.declare_queryable(self.key, self._answer)
        token = bus._rmw_token("MP", topic, lossless)  # None unless rmw "zenoh"
        self._rmw_token = token[0] if token is not None else None
        self._rmw_gid = rmw_zenoh.gid_of(token[1]) if token is not None else b""

    def publish(self, msg: Any, attachment: bytes | None = None) -> bytes:
        """Encode (unless ``msg`` is bytes) and send, with a zenoh ``attachment`` if given (e.g.
        :func:`~mesa_deploy.bus.stamp_tag.stamp_attachment`); returns the payload. Raises CodecError."""
        t0 = now_ns() if self._trace is not None else 0
        payload = bytes(msg) if isinstance(msg, (bytes, bytearray, memoryview)) else encode(msg, self._codec)
        with self._lock:
            self._last = payload
        if attachment is None and self._rmw_token is not None:  # rmw_zenoh: sequence, time, GID
            attachment = rmw_zenoh.attachment(self.sent + 1, time.time_ns(), self._rmw_gid)
        if self._trace is None:
            self._pub.put(payload) if attachment is None else self._pub.put(payload, attachment=attachment)
        else:
            t1 = now_ns()
            self._pub.put(payload) if attachment is None else self._pub.put(payload, attachment=attachment)
            self._trace.add(("pub", self.topic.name, getattr(msg, "stamp_ns", -1), t0, t1, now_ns()))
        self.sent += 1
        return payload

    def _answer(self, query: Any) -> None:
        with self._lock:
            payload = self._last
        if payload is not None:
            query.reply(self.key, payload, encoding=self._encoding)

    def undeclare(self) -> None:
        if self._queryable is not None:
            self._queryable.undeclare()
        if self._rmw_token is not None:
            self._rmw_token.undeclare()
        self._pub.undeclare()


class Subscription:
    """Counts what one subscription received, dropped (undecodable) and failed to handle."""

    def __init__(self, topic: Topic | None, key: str) -> None:
        self.topic = topic
        self.key = key
        self.received = 0
        self.dropped = 0
        self.callback_errors = 0
        self.last_error: str = ""
        self._sub: Any = None

    def undeclare(self) -> None:
        if self._sub is not None:
            self._sub.undeclare()
            self._sub = None


class Bus:
    """One zenoh session plus the topic table. Use as a context manager (or :meth:`open`/:meth:`close`)."""

    def __init__(self, settings: ZenohSettings | None = None, faults: FaultConfig | None = None,
                 fault_scope: str = "", ordered: bool = False, node_name: str = "mesa_deploy") -> None:  # fmt: skip
        """``ordered``: run every subscription's callback on the session's receiving thread, in the
        order the samples arrived, instead of zenoh-python's default of one Python thread per
        subscription (which delivers samples of different topics in any order, and costs a thread
        hand-off per sample). A node needs this: the sim's ``initialpose`` for a new episode reaches
        the hub before that episode's first scan, and the scan before any answer derived from it, so
        on a node's one link to the hub they arrive in that order; with a thread per topic the
        detector could handle the first scan's pose before the episode's ``initialpose`` (tracks of the
        last episode in the first decision, or a join reset under a half-complete scan: a lockstep
        stall). A callback then holds up the session's reception while it runs: fine for a node,
        whose callbacks are serialised under one lock anyway; the hub, which forwards for everyone,
        keeps the default."""
        self.settings = settings or ZenohSettings()
        self.ordered = ordered
        # None unless faults are asked for: the normal path has no extra hop
        self.faults = FaultInjector(faults, fault_scope) if faults is not None and faults.enabled else None
        self.codec: Codec = get_codec(self.settings.distro)
        self.topics = topic_table(self.codec.distro)
        self._session: Any = None
        self._publishers: list[Publisher] = []
        self._subscriptions: list[Subscription] = []
        self.node_name = node_name  # rmw "zenoh": the ROS node name in the liveliness tokens
        self._entity_ids = 0
        self._tokens: list[Any] = []

    # -- lifecycle -----------------------------------------------------------------------------
    def open(self) -> Self:
        """Open the session. Raises ConfigError (bad settings) or BusError (zenoh refused)."""
        import zenoh

        conf = self.settings.to_zenoh_config()
        try:
            self._session = zenoh.open(conf)
        except Exception as exc:  # zenoh.ZError
            raise BusError(f"cannot open zenoh session ({self.settings}): {exc}") from exc
        if self.settings.rmw == "zenoh":
            s = self.settings
            zid = str(self._session.info.zid())
            self._tokens.append(self._session.liveliness().declare_token(
                rmw_zenoh.node_token(s.domain_id, zid, 0, self.node_name, s.namespace)))  # fmt: skip
        return self

    def close(self) -> None:
        if self.faults is not None:
            self.faults.close()
        if self._session is not None:
            for sub in self._subscriptions:
                sub.undeclare()
            for tok in self._tokens:
                tok.undeclare()
            self._tokens.clear()
            self._session.close()
            self._session = None

    def __enter__(self) -> Self:
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def session(self) -> Any:
        if self._session is None:
            raise BusError("bus is not open (use `with Bus(settings) as bus:`)")
        return self._session

    @property
    def subscriptions(self) -> tuple[Subscription, ...]:
        """Every subscription declared on this bus (their counters feed the node's diagnostics)."""
        return tuple(self._subscriptions)

    def topic(self, name: str | Topic) -> Topic:
        return name if isinstance(name, Topic) else get_topic(name, self.codec.distro)

    def key(self, topic: str | Topic, *, any_hash: bool = False) -> str:
        """The zenoh key of a topic in this bus's key scheme (module doc); ``any_hash``: rmw_zenoh's
        key with the type hash left open, to subscribe with."""
        t, s = self.topic(topic), self.settings
        if s.rmw != "zenoh":
            return key_for(t, s.namespace)
        if any_hash:
            return rmw_zenoh.topic_key_any_hash(s.domain_id, t.name, t.msgtype, s.namespace)
        return rmw_zenoh.topic_key(s.domain_id, t.name, t.msgtype, s.namespace, s.distro)

    def _rmw_token(self, kind: str, t: Topic, lossless: bool = False) -> Any:
        """rmw "zenoh": declare the publisher (``MP``) / subscription (``MS``) liveliness token of ``t``;
        returns (token, its key), None in the bridge scheme."""
        s = self.settings
        if s.rmw != "zenoh":
            return None
        self._entity_ids += 1
        rel = "reliable" if lossless else t.qos.reliability
        token = rmw_zenoh.entity_token(kind, s.domain_id, str(self.session.info.zid()), 0, self._entity_ids,
                                       self.node_name, t.name, t.msgtype,
                                       rmw_zenoh.qos_keyexpr(rel, t.qos.durability, t.qos.depth), s.namespace,
                                       s.distro)  # fmt: skip
        tok = self.session.liveliness().declare_token(token)
        self._tokens.append(tok)
        return tok, token

    # -- data ----------------------------------------------------------------------------------
    def publisher(self, topic: str | Topic, *, lossless: bool = False) -> Publisher:
        """A publisher for a topic-table name (ConfigError for an unknown name); ``lossless``: see
        :class:`Publisher`."""
        pub = Publisher(self, self.topic(topic), lossless)
        self._publishers.append(pub)
        return pub

    def subscribe(self, topic: str | Topic, callback: Callable[..., None], *, fetch_latched: bool = True,
                  with_attachment: bool = False) -> Subscription:  # fmt: skip
        """Call ``callback(record)`` for every decodable sample on ``topic`` (``with_attachment``:
        ``callback(record, attachment)``, the sample's zenoh attachment as bytes or None).

        A latched topic is subscribed with history (an ``AdvancedSubscriber``, module doc): the
        publishers' cached values, also of publishers that appear later, arrive through the same
        callback; ``fetch_latched=False``: a plain subscriber, new publications only.
        """
        t = self.topic(topic)
        key = self.key(t, any_hash=True)
        sub = Subscription(t, key)
        self._rmw_token("MS", t)
        record = t.record
        self.codec.warm(msgtype_of(record, self.codec))  # not in the first control step
        trace = get_trace()

        def handle(item: Any) -> None:
            payload, attachment = item if with_attachment else (item, None)
            t_rx = now_ns() if trace is not None else 0
            try:
                msg = decode(record, payload, self.codec)
            except CodecError as exc:
                sub.dropped += 1
                sub.last_error = str(exc)
                return
            sub.received += 1
            try:
                callback(msg, attachment) if with_attachment else callback(msg)
            except Exception as exc:  # a node bug must not kill zenoh's thread silently
                sub.callback_errors += 1
                sub.last_error = f"{type(exc).__name__}: {exc}"
                log.exception("callback for %s failed", key)
            if trace is not None:
                trace.add(("rx", t.name, getattr(msg, "stamp_ns", -1), t_rx, now_ns()))

        deliver = handle if self.faults is None else self.faults.wrap(t.name, handle)
        if with_attachment:
            handler = self._handler(lambda sample: deliver((sample.payload.to_bytes(), _attachment(sample))))
        else:
            handler = self._handler(lambda sample: deliver(sample.payload.to_bytes()))
        if t.qos.latched and fetch_latched:
            import zenoh.ext as zext

            history = zext.HistoryConfig(detect_late_publishers=True, max_samples=t.qos.depth)
            sub._sub = zext.declare_advanced_subscriber(self.session, key, handler, history=history)
        else:
            sub._sub = self.session.declare_subscriber(key, handler)
        self._subscriptions.append(sub)
        return sub

    def subscribe_raw(
        self, key_expr: str, callback: Callable[..., None], *, with_attachment: bool = False
    ) -> Subscription:
        """``callback(key, payload, encoding)`` for every sample matching ``key_expr`` (e.g. ``"**"``);
        ``with_attachment``: ``callback(key, payload, encoding, attachment)`` (bytes or None)."""
        sub = Subscription(None, key_expr)

        def handle(sample: Any) -> None:
            sub.received += 1
            try:
                args = (str(sample.key_expr), sample.payload.to_bytes(), str(sample.encoding))
                callback(*args, _attachment(sample)) if with_attachment else callback(*args)
            except Exception as exc:
                sub.callback_errors += 1
                sub.last_error = f"{type(exc).__name__}: {exc}"
                log.exception("raw callback for %s failed", key_expr)

        sub._sub = self.session.declare_subscriber(key_expr, self._handler(handle))
        self._subscriptions.append(sub)
        return sub

    def _handler(self, fn: Callable[[Any], None]) -> Any:
        """The zenoh handler for a subscription callback (see ``ordered`` in :meth:`__init__`)."""
        if not self.ordered:
            return fn
        import zenoh

        return zenoh.handlers.Callback(fn, indirect=False)

    def get(self, topic: str | Topic, timeout_s: float = 2.0) -> Any | None:
        """The latched value of ``topic`` from whoever serves it, decoded; None if nobody answers.

        Raises:
            CodecError: the answer does not decode.
        """
        t = self.topic(topic)
        key = self.key(t, any_hash=True)
        for reply in self.session.get(key, timeout=timeout_s):
            if reply.ok is not None:
                return decode(t.record, reply.ok.payload.to_bytes(), self.codec)
        return None

    def wait_for_peers(self, n: int = 1, timeout_s: float = 5.0) -> bool:
        """Block until the zenoh session sees at least ``n`` peers or routers; False on timeout."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            info = self.session.info
            if len(list(info.peers_zid())) + len(list(info.routers_zid())) >= n:
                return True
            time.sleep(0.02)
        return False


def _attachment(sample: Any) -> bytes | None:
    att = sample.attachment
    return None if att is None else att.to_bytes()
