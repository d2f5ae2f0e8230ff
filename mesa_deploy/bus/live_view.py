"""Live view in Foxglove: every bus topic re-served, as raw CDR with its ``ros2msg`` schema, over Foxglove's
WebSocket protocol (``foxglove-sdk``, optional: ``pip install foxglove-sdk`` or the ``foxglove`` extra).

Nothing is decoded or re-encoded: a sample's CDR payload goes out as it came in, with the schema the MCAP
recorder writes (rosbags' ``generate_msgdef``), so Foxglove decodes it as it decodes our recordings. The
server listens on 127.0.0.1 only (``docs/security.md``: nothing listens beyond loopback); reach it from
another machine through an SSH tunnel. Latched topics (``map``, ``tf_static``) are published once on the
bus, so the node asks for them until it has them (a zenoh query, as the recorder does), keeps the last
sample of each and sends it again whenever a client subscribes to it.

:class:`FoxgloveSink` has the recorder's ``codec`` + ``write`` interface, so
:class:`~mesa_deploy.bus.recorder.BusRecorder` feeds it exactly as it feeds an MCAP file.
"""

from __future__ import annotations

import threading
import time
from typing import Any

from ..errors import ConfigError, MesaError
from .codec import Codec, get_codec

LOOPBACK = "127.0.0.1"


def _foxglove() -> Any:
    try:
        import foxglove
    except ImportError as exc:
        raise MesaError(
            "--foxglove needs the foxglove-sdk package: pip install foxglove-sdk (or the 'foxglove' extra)"
        ) from exc
    return foxglove


def check_available(port: int) -> None:
    """Raise :class:`MesaError` (before any process starts) if ``--foxglove PORT`` cannot work here."""
    if not 0 <= port <= 65535:
        raise ConfigError(f"--foxglove: port must be 0..65535, got {port}")
    _foxglove()


class FoxgloveSink:
    """A Foxglove WebSocket server on ``127.0.0.1:port`` that serves every topic written to it.

    Args:
        port: TCP port (0: any free port; :attr:`port` tells which).
        latched: topic names (leading ``/``) whose last sample is re-sent to each new subscriber.
        codec: message definitions for the schemas.
    """

    def __init__(self, port: int = 8765, latched: set[str] | None = None, codec: Codec | None = None) -> None:
        fg = _foxglove()
        self._fg = fg
        self.codec = codec or get_codec()
        self.latched = set(latched or ())
        self._lock = threading.Lock()
        self._channels: dict[str, Any] = {}
        self._last: dict[str, bytes] = {}
        self.count = 0
        self.subscribers = 0
        try:
            self.server = fg.start_server(name="mesa-deploy", host=LOOPBACK, port=port, server_listener=self)
        except Exception as exc:  # the SDK raises its own error types (port in use, ...)
            raise MesaError(f"foxglove server on {LOOPBACK}:{port}: {exc}") from exc
        self.port = int(self.server.port)

    def _channel(self, topic_name: str, msgtype: str) -> Any:
        ch = self._channels.get(topic_name)
        if ch is None:
            schema = self._fg.Schema(
                name=msgtype, encoding="ros2msg", data=self.codec.msgdef(msgtype).encode()
            )
            ch = self._fg.Channel(topic_name, schema=schema, message_encoding="cdr")
            self._channels[topic_name] = ch
        return ch

    def write(self, topic_name: str, msgtype: str, payload: bytes, log_time_ns: int | None = None) -> None:
        """Serve one CDR sample of ``topic_name`` (leading ``/``) to the subscribed clients."""
        with self._lock:
            ch = self._channel(topic_name, msgtype)
            if topic_name in self.latched:
                self._last[topic_name] = payload
            self.count += 1
        ch.log(payload, log_time=time.time_ns() if log_time_ns is None else int(log_time_ns))

    def has_latched(self, topic_name: str) -> bool:
        """Whether a sample of latched ``topic_name`` has been served (else the node asks for it)."""
        with self._lock:
            return topic_name in self._last

    # foxglove ServerListener protocol (called from the SDK's threads)
    def on_subscribe(self, client: Any, channel: Any) -> None:
        with self._lock:
            self.subscribers += 1
            topic = str(channel.topic)
            payload = self._last.get(topic)
            ch = self._channels.get(topic)
        if payload is not None and ch is not None:
            ch.log(payload, log_time=time.time_ns())

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        with self._lock:
            self.subscribers = max(0, self.subscribers - 1)

    def close(self) -> None:
        self.server.stop()
