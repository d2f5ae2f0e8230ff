"""The second key scheme: talking to a robot whose ROS 2 runs ``rmw_zenoh_cpp`` (no bridge).

rmw_zenoh maps every ROS 2 topic onto one zenoh key and announces every node, publisher and
subscription with a liveliness token (rmw_zenoh_cpp ``liveliness_utils.cpp``):

* data key ``<domain_id>/<topic without leading and trailing />/<DDS type name>/<type hash>``, e.g.
  ``0/scan/sensor_msgs::msg::dds_::LaserScan_/RIHS01_64c1…``; in namespace ``robot1`` the topic is
  ``/robot1/scan`` and the key ``0/robot1/scan/…``;
* node token ``@ros2_lv/<domain>/<zid>/<node id>/<node id>/NN/<enclave>/<namespace>/<node name>``;
* publisher / subscription token ``@ros2_lv/<domain>/<zid>/<node id>/<entity id>/MP|MS/<enclave>/
  <namespace>/<node name>/<topic>/<DDS type name>/<type hash>/<qos>``, where ``/`` inside a
  component is written ``%`` (the root namespace and enclave ``/`` become ``%``, topic ``/scan``
  becomes ``%scan``) and ``<qos>`` is ``reliability:durability:history,depth:deadline s,ns:lifespan
  s,ns:liveliness,lease s,ns`` with every field equal to rmw_zenoh's default (reliable, volatile,
  keep-last 42, infinite durations, automatic liveliness) left empty (enum values of rmw:
  reliable 1, best effort 2; transient local 1, volatile 2; keep last 1): a best-effort depth-5
  scan reader is ``2::,5:,:,:,,``, a latched depth-1 map ``:1:,1:,:,:,,``.
* every sample carries an attachment: sequence number (int64), source timestamp [ns] (int64) and
  the publisher's 16-byte GID, zenoh-serialised (33 bytes).

The type hash is REP 2011's ``RIHS01_`` + SHA-256 of the type description (the type and every type
it references, by name, with field names and type ids, without default values) as compact JSON
(:func:`rihs01`, computed from the Jazzy message definitions of rosbags' typestore; tests check it
against the type description files that the Jazzy message wheels ship in ``share/*/msg/*.json``).
:data:`TYPE_HASHES` ships the hash of every type the stack uses. Humble's rmw_zenoh has no type
hashes: it writes ``TypeHashNotSupported``.

Latched topics: rmw_zenoh serves TRANSIENT_LOCAL with the same zenoh AdvancedPublisher cache /
AdvancedSubscriber history as the bridge does, so :mod:`.node_io` handles them alike.
"""

from __future__ import annotations

import functools
import hashlib
import json
from typing import Any

from ..errors import ConfigError

ADMIN_SPACE = "@ros2_lv"
NO_TYPE_HASH = "TypeHashNotSupported"  # rmw_zenoh on Humble

#: REP 2011 field type ids (type_description_interfaces/msg/FieldType)
_BASE_IDS = {"int8": 2, "uint8": 3, "int16": 4, "uint16": 5, "int32": 6, "uint32": 7, "int64": 8, "uint64": 9,
             "float32": 10, "float64": 11, "longdouble": 12, "char": 13, "wchar": 14, "bool": 15, "byte": 16,
             "octet": 16, "string": 17, "wstring": 18}  # fmt: skip
_NESTED = 1
_ARRAY, _BOUNDED_SEQ, _SEQ = 48, 96, 144  # offsets added for T[N], T[<=N], T[]

# rmw enum values (rmw/types.h) and rmw_zenoh's defaults (qos.cpp), for the token's QoS part
_RELIABILITY = {"reliable": 1, "best_effort": 2}
_DURABILITY = {"transient_local": 1, "volatile": 2}
_KEEP_LAST = 1
_DEFAULTS = {"reliability": 1, "durability": 2, "history": 1, "depth": 42}


def dds_type_name(msgtype: str) -> str:
    """``"sensor_msgs/msg/LaserScan"`` → ``"sensor_msgs::msg::dds_::LaserScan_"`` (rosidl's DDS name)."""
    parts = msgtype.split("/")
    if len(parts) != 3 or not all(parts):
        raise ConfigError(f"ROS type {msgtype!r} is not of the form package/msg/Name")
    return f"{parts[0]}::{parts[1]}::dds_::{parts[2]}_"


def _field_type(spec: tuple[Any, Any]) -> dict[str, Any]:
    """rosbags field spec → REP 2011 FieldType (type_id, capacity, string_capacity, nested_type_name)."""
    kind, detail = spec
    kind = int(kind)
    if kind == 1:  # BASE: (name, string bound)
        name, bound = detail
        if name in ("string", "wstring") and bound:
            return {"type_id": 21 if name == "string" else 22, "capacity": 0, "string_capacity": bound,
                    "nested_type_name": ""}  # fmt: skip
        return {"type_id": _BASE_IDS[name], "capacity": 0, "string_capacity": 0, "nested_type_name": ""}
    if kind == 2:  # NAME: a nested message
        return {"type_id": _NESTED, "capacity": 0, "string_capacity": 0, "nested_type_name": detail}
    inner, count = detail  # ARRAY (3) or SEQUENCE (4) of inner
    t = _field_type(inner)
    offset = _ARRAY if kind == 3 else (_BOUNDED_SEQ if count else _SEQ)
    return {**t, "type_id": t["type_id"] + offset, "capacity": count}


def type_description(msgtype: str, typestore: Any) -> dict[str, Any]:
    """REP 2011 hashable type description of ``msgtype`` from a rosbags typestore (no default values)."""

    def one(name: str) -> dict[str, Any]:
        _, fields = typestore.fielddefs[name]
        if not fields:  # an empty message has one uint8 placeholder field (rosidl)
            return {"type_name": name, "fields": [{"name": "structure_needs_at_least_one_member",
                                                   "type": _field_type((1, ("uint8", 0)))}]}  # fmt: skip
        return {"type_name": name, "fields": [{"name": f, "type": _field_type(spec)} for f, spec in fields]}

    refs: dict[str, dict[str, Any]] = {}
    todo = [msgtype]
    while todo:
        d = one(todo.pop())
        for f in d["fields"]:
            nested = f["type"]["nested_type_name"]
            if nested and nested not in refs and nested != msgtype:
                refs[nested] = {}
                todo.append(nested)
        if d["type_name"] != msgtype:
            refs[d["type_name"]] = d
        else:
            top = d
    return {"type_description": top, "referenced_type_descriptions": [refs[k] for k in sorted(refs)]}


def rihs01_of_description(desc: dict[str, Any]) -> str:
    """``RIHS01_<sha256 hex>`` of a hashable type description (rosidl_generator_type_description)."""
    text = json.dumps(desc, skipkeys=False, ensure_ascii=True, check_circular=True, allow_nan=False,
                      indent=None, separators=(", ", ": "), sort_keys=False)  # fmt: skip
    return "RIHS01_" + hashlib.sha256(text.encode()).hexdigest()


@functools.cache
def rihs01(msgtype: str) -> str:
    """REP 2011 type hash of a Jazzy type (ours included), from the Jazzy codec's typestore."""
    from .codec import get_codec

    return rihs01_of_description(type_description(msgtype, get_codec("jazzy").typestore))


#: type hash of every ROS type the stack publishes or reads (Jazzy; regenerate with :func:`rihs01`)
TYPE_HASHES: dict[str, str] = {
    "diagnostic_msgs/msg/DiagnosticArray": "RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e",
    "geometry_msgs/msg/PointStamped": "RIHS01_4c0296af86e01e562e9e0405d138a01537247580076c58ea38d7923ac1045897",
    "geometry_msgs/msg/PoseArray": "RIHS01_af0cc36d190e104d546d168d6b39df04fa4b4ccecf59cb4c9ed328d3d5004aa0",
    "geometry_msgs/msg/PoseStamped": "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8",
    "geometry_msgs/msg/PoseWithCovarianceStamped": "RIHS01_26432f9803e43727d3c8f668d1fdb3c630f548af631e2f4e31382371bfea3b6e",
    "geometry_msgs/msg/Twist": "RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a",
    "geometry_msgs/msg/TwistStamped": "RIHS01_5f0fcd4f81d5d06ad9b4c4c63e3ea51b82d6ae4d0558f1d475229b1121db6f64",
    "mesa_msgs/msg/TrackedHumans": "RIHS01_814cc63523cd30b37659b5be2f101ab4242f25bff86a15741cde084bf5c5fd58",
    "nav_msgs/msg/OccupancyGrid": "RIHS01_8d348150c12913a31ee0ec170fbf25089e4745d17035792a1ba94d6f0bc0cfc7",
    "nav_msgs/msg/Odometry": "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0",
    "nav_msgs/msg/Path": "RIHS01_1957a5bb3cee5da65c4e52e52b65a93df227efce4c20f8458b36e73066ca334b",
    "rosgraph_msgs/msg/Clock": "RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564",
    "sensor_msgs/msg/LaserScan": "RIHS01_64c191398013af96509d518dac71d5164f9382553fce5c1f8cca5be7924bd828",
    "tf2_msgs/msg/TFMessage": "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087",
    "visualization_msgs/msg/MarkerArray": "RIHS01_86cb8800b6fb05b5eff1abd7a56f62a5641d3ae9a1c29e78e67e704f1d067dcf",
}


def type_hash(msgtype: str, distro: str = "jazzy") -> str:
    """The hash rmw_zenoh puts in keys and tokens: RIHS01 on Jazzy, ``TypeHashNotSupported`` on Humble."""
    if str(distro) in ("humble", "Distro.HUMBLE"):
        return NO_TYPE_HASH
    return TYPE_HASHES.get(msgtype) or rihs01(msgtype)


def _topic_name(name: str, namespace: str) -> str:
    name = name.strip("/")
    return f"/{namespace}/{name}" if namespace else f"/{name}"


def topic_key(domain_id: int, topic: str, msgtype: str, namespace: str = "", distro: str = "jazzy") -> str:
    """rmw_zenoh data key: ``0/scan/sensor_msgs::msg::dds_::LaserScan_/RIHS01_…``."""
    check_domain(domain_id)
    return f"{domain_id}/{_topic_name(topic, namespace).strip('/')}/{dds_type_name(msgtype)}/{type_hash(msgtype, distro)}"


def topic_key_any_hash(domain_id: int, topic: str, msgtype: str, namespace: str = "") -> str:
    """The data key with the hash left open (``*``): reads a publisher whatever type hash it writes."""
    check_domain(domain_id)
    return f"{domain_id}/{_topic_name(topic, namespace).strip('/')}/{dds_type_name(msgtype)}/*"


def check_domain(domain_id: int) -> None:
    if not isinstance(domain_id, int) or not 0 <= domain_id <= 232:  # the range ROS_DOMAIN_ID allows
        raise ConfigError(f"ROS domain id {domain_id!r} must be an integer in [0, 232]")


def mangle(name: str) -> str:
    """``/`` → ``%`` inside one token component (rmw_zenoh ``mangle_name``)."""
    return name.replace("/", "%")


def qos_keyexpr(reliability: str, durability: str, depth: int) -> str:
    """The token's QoS component, each field left empty where it equals rmw_zenoh's default."""
    rel, dur = _RELIABILITY[reliability], _DURABILITY[durability]
    r = "" if rel == _DEFAULTS["reliability"] else str(rel)
    d = "" if dur == _DEFAULTS["durability"] else str(dur)
    n = "" if depth == _DEFAULTS["depth"] else str(depth)
    return f"{r}:{d}:,{n}:,:,:,,"  # history keep-last (default), infinite deadline/lifespan, automatic liveliness


def node_token(domain_id: int, zid: str, node_id: int, node_name: str, namespace: str = "") -> str:
    ns = "/" + namespace.strip("/") if namespace.strip("/") else "/"
    return f"{ADMIN_SPACE}/{domain_id}/{zid}/{node_id}/{node_id}/NN/%/{mangle(ns)}/{node_name}"


def entity_token(kind: str, domain_id: int, zid: str, node_id: int, entity_id: int, node_name: str, topic: str,
                 msgtype: str, qos: str, namespace: str = "", distro: str = "jazzy") -> str:  # fmt: skip
    """Publisher (``kind="MP"``) or subscription (``"MS"``) liveliness token (module doc)."""
    if kind not in ("MP", "MS"):
        raise ConfigError(f"token kind {kind!r} is not MP or MS")
    ns = "/" + namespace.strip("/") if namespace.strip("/") else "/"
    return (
        f"{ADMIN_SPACE}/{domain_id}/{zid}/{node_id}/{entity_id}/{kind}/%/{mangle(ns)}/{node_name}/"
        f"{mangle(_topic_name(topic, namespace))}/{dds_type_name(msgtype)}/{type_hash(msgtype, distro)}/{qos}"
    )


def parse_entity_token(key: str) -> dict[str, str] | None:
    """The parts of a publisher / subscription token (``topic`` and ``type`` demangled), None otherwise."""
    parts = key.split("/")
    if len(parts) < 13 or parts[0] != ADMIN_SPACE or parts[5] not in ("MP", "MS"):
        return None
    names = ("domain", "zid", "node_id", "entity_id", "kind", "enclave", "namespace", "node", "topic", "type",
             "type_hash", "qos")  # fmt: skip
    out = dict(zip(names, parts[1:13], strict=True))
    out["topic"] = out["topic"].replace("%", "/")
    out["namespace"] = out["namespace"].replace("%", "/")
    return out


def attachment(seq: int, stamp_ns: int, gid: bytes) -> bytes:
    """rmw_zenoh's per-sample attachment: int64 sequence number, int64 source timestamp, 16-byte GID
    (zenoh serialisation: little-endian integers, the GID with its LEB128 length 16)."""
    if len(gid) != 16:
        raise ConfigError(f"rmw_zenoh GID must be 16 bytes, got {len(gid)}")
    return (
        seq.to_bytes(8, "little", signed=True) + stamp_ns.to_bytes(8, "little", signed=True) + b"\x10" + gid
    )


def gid_of(token: str) -> bytes:
    """A 16-byte GID for an entity, from its token (rmw_zenoh hashes the token too)."""
    return hashlib.sha256(token.encode()).digest()[:16]
