"""rmw_zenoh key scheme: keys, RIHS01 type hashes (checked against the Jazzy wheels' type descriptions),
liveliness tokens and attachments, and a Bus in ``rmw="zenoh"`` mode on loopback."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import pytest

from mesa_deploy.bus import rmw_zenoh as R
from mesa_deploy.bus.topics import topic_table
from mesa_deploy.errors import ConfigError

SHARE = Path(sys.prefix) / "share"


def _json(msgtype: str) -> dict | None:
    pkg, _, name = msgtype.split("/")
    f = SHARE / pkg / "msg" / f"{name}.json"
    return json.loads(f.read_text()) if f.is_file() else None


def test_every_stack_type_has_a_shipped_hash_equal_to_the_computed_one():
    types = {t.msgtype for d in ("humble", "jazzy") for t in topic_table(d).values()}
    assert types <= set(R.TYPE_HASHES)
    for t in types:
        assert R.TYPE_HASHES[t] == R.rihs01(t), t


def test_hashes_match_the_type_descriptions_the_jazzy_wheels_ship():
    checked = 0
    for t, h in R.TYPE_HASHES.items():
        d = _json(t)
        if d is None:
            continue
        assert d["type_hashes"][0]["type_name"] == t and d["type_hashes"][0]["hash_string"] == h, t
        checked += 1
    if checked == 0:
        pytest.skip("no ros-jazzy-*-msgs wheels installed (the ros extra)")
    assert checked >= 12  # every stack type except tf2_msgs (no wheel) and mesa_msgs (ours)


def test_rihs01_algorithm_on_every_shipped_description():
    """The REP 2011 hash of the wheel's own description equals the hash stored beside it; and our
    typestore-built description gives the same, for every type rosbags knows (char/byte fields aside)."""
    from mesa_deploy.bus.codec import get_codec

    files = sorted(SHARE.glob("*/msg/*.json"))
    if not files:
        pytest.skip("no ros-jazzy-*-msgs wheels installed")
    ts = get_codec("jazzy").typestore
    same = 0
    for f in files:
        d = json.loads(f.read_text())
        desc = d["type_description_msg"]
        strip = lambda t: {
            "type_name": t["type_name"],
            "fields": [{"name": x["name"], "type": x["type"]} for x in t["fields"]],
        }
        hashable = {
            "type_description": strip(desc["type_description"]),
            "referenced_type_descriptions": sorted(
                (strip(r) for r in desc["referenced_type_descriptions"]), key=lambda r: r["type_name"]
            ),
        }
        assert R.rihs01_of_description(hashable) == d["type_hashes"][0]["hash_string"], f
        name = d["type_hashes"][0]["type_name"]
        if (
            name in ts.fielddefs
            and R.rihs01_of_description(R.type_description(name, ts)) == d["type_hashes"][0]["hash_string"]
        ):
            same += 1
    assert same >= 100


def test_tf_message_hash_from_the_wheels_transform_stamped():
    """tf2_msgs has no wheel: TFMessage = TransformStamped[] transforms, its references from the wheel."""
    ts = _json("geometry_msgs/msg/TransformStamped")
    if ts is None:
        pytest.skip("no ros-jazzy-geometry-msgs wheel")
    d = ts["type_description_msg"]
    strip = lambda t: {
        "type_name": t["type_name"],
        "fields": [{"name": x["name"], "type": x["type"]} for x in t["fields"]],
    }
    refs = [strip(d["type_description"])] + [strip(r) for r in d["referenced_type_descriptions"]]
    desc = {
        "type_description": {
            "type_name": "tf2_msgs/msg/TFMessage",
            "fields": [
                {
                    "name": "transforms",
                    "type": {
                        "type_id": 145,
                        "capacity": 0,
                        "string_capacity": 0,
                        "nested_type_name": "geometry_msgs/msg/TransformStamped",
                    },
                }
            ],
        },
        "referenced_type_descriptions": sorted(refs, key=lambda r: r["type_name"]),
    }
    assert R.rihs01_of_description(desc) == R.TYPE_HASHES["tf2_msgs/msg/TFMessage"]
    # the hash a real Jazzy tf_static publisher announces
    assert R.TYPE_HASHES["tf2_msgs/msg/TFMessage"].startswith("RIHS01_e369d0f05a23ae52")


@pytest.mark.parametrize("distro", ["humble", "jazzy"])
@pytest.mark.parametrize("ns", ["", "robot1"])
def test_keys_for_every_topic(distro, ns):
    for t in topic_table(distro).values():
        pkg, _, name = t.msgtype.split("/")
        h = R.NO_TYPE_HASH if distro == "humble" else R.TYPE_HASHES[t.msgtype]
        topic = f"{ns}/{t.name}" if ns else t.name
        key = R.topic_key(3, t.name, t.msgtype, ns, distro)
        assert key == f"3/{topic}/{pkg}::msg::dds_::{name}_/{h}"
        assert R.topic_key_any_hash(3, t.name, t.msgtype, ns) == f"3/{topic}/{pkg}::msg::dds_::{name}_/*"
    assert R.topic_key(0, "scan", "sensor_msgs/msg/LaserScan") == (
        "0/scan/sensor_msgs::msg::dds_::LaserScan_/RIHS01_64c191398013af96509d518dac71d5164f9382553fce5c1f8cca5be7924bd828"
    )


def test_tokens_and_qos_as_rmw_zenoh_writes_them():
    assert R.qos_keyexpr("reliable", "volatile", 10) == "::,10:,:,:,,"
    assert R.qos_keyexpr("best_effort", "volatile", 5) == "2::,5:,:,:,,"
    assert R.qos_keyexpr("reliable", "transient_local", 1) == ":1:,1:,:,:,,"  # a Jazzy tf_static publisher's
    assert R.qos_keyexpr("reliable", "volatile", 42) == ":::,:,:,:,,".replace(":::,", "::,")
    tok = R.entity_token(
        "MP",
        0,
        "a1b2",
        0,
        7,
        "mesa_policy",
        "cmd_vel",
        "geometry_msgs/msg/TwistStamped",
        R.qos_keyexpr("reliable", "volatile", 1),
    )
    assert tok == (
        "@ros2_lv/0/a1b2/0/7/MP/%/%/mesa_policy/%cmd_vel/geometry_msgs::msg::dds_::TwistStamped_/"
        + R.TYPE_HASHES["geometry_msgs/msg/TwistStamped"]
        + "/::,1:,:,:,,"
    )
    tok = R.entity_token(
        "MS", 2, "a1b2", 0, 3, "n", "scan", "sensor_msgs/msg/LaserScan", "2::,5:,:,:,,", "robot1", "humble"
    )
    assert tok.startswith(
        "@ros2_lv/2/a1b2/0/3/MS/%/%robot1/n/%robot1%scan/sensor_msgs::msg::dds_::LaserScan_/"
        "TypeHashNotSupported/"
    )
    p = R.parse_entity_token(tok)
    assert (
        p is not None and p["topic"] == "/robot1/scan" and p["kind"] == "MS" and p["namespace"] == "/robot1"
    )
    assert R.node_token(0, "a1b2", 0, "mesa_map") == "@ros2_lv/0/a1b2/0/0/NN/%/%/mesa_map"
    assert len(R.attachment(1, 2, b"\x00" * 16)) == 33
    with pytest.raises(ConfigError):
        R.topic_key(300, "scan", "sensor_msgs/msg/LaserScan")
    with pytest.raises(ConfigError):
        R.dds_type_name("LaserScan")


def test_attachment_is_zenoh_serialisation():
    zext = pytest.importorskip("zenoh.ext")
    gid = bytes(range(16))
    ref = zext.z_serialize((zext.Int64(5), zext.Int64(-7), gid)).to_bytes()
    assert R.attachment(5, -7, gid) == ref


def test_bus_in_rmw_zenoh_mode_on_loopback():
    """Publishes on the rmw key with the attachment, declares the tokens ros2 topic list would read,
    and reads a publisher that writes another type hash."""
    pytest.importorskip("zenoh")
    import numpy as np

    from mesa_deploy.bus import Bus, ZenohSettings, free_loopback_port, hub_settings, node_settings
    from mesa_deploy.bus.messages import CmdVel, LaserScan, decode, encode

    port = free_loopback_port()
    rmw = ZenohSettings(rmw="zenoh", domain_id=7, distro="jazzy")
    with Bus(hub_settings(port)) as robot, Bus(node_settings(port, rmw), node_name="mesa_policy") as stack:
        assert stack.wait_for_peers(1, 10)
        got: list = []
        key = R.topic_key(7, "cmd_vel", "geometry_msgs/msg/TwistStamped")
        robot.session.declare_subscriber(
            key, lambda s: got.append((s.payload.to_bytes(), s.attachment.to_bytes()))
        )
        scans: list = []
        stack.subscribe("scan", scans.append)
        pub = stack.publisher("cmd_vel")
        assert pub.key == key
        time.sleep(0.5)
        pub.publish(CmdVel(stamp_ns=5, v_mps=0.1, w_radps=0.2))
        scan = encode(LaserScan(stamp_ns=9, ranges_m=np.ones(3, np.float32)), stack.codec)
        robot.session.put("7/scan/sensor_msgs::msg::dds_::LaserScan_/RIHS01_other", scan)
        deadline = time.monotonic() + 5
        while (not got or not scans) and time.monotonic() < deadline:
            time.sleep(0.02)
        tokens = sorted(
            str(r.ok.key_expr)
            for r in robot.session.liveliness().get("@ros2_lv/7/**", timeout=1.0)
            if r.ok is not None
        )
    assert got and decode(CmdVel, got[0][0], stack.codec).v_mps == pytest.approx(0.1) and len(got[0][1]) == 33
    assert int.from_bytes(got[0][1][:8], "little") == 1  # sequence number
    assert scans and scans[0].stamp_ns == 9
    kinds = {(R.parse_entity_token(t) or {}).get("kind", t.split("/")[5]): t for t in tokens}
    assert kinds["NN"].endswith("/NN/%/%/mesa_policy")
    assert "%cmd_vel/geometry_msgs::msg::dds_::TwistStamped_/" in kinds["MP"] and kinds["MP"].endswith(
        "/::,1:,:,:,,"
    )
    assert "%scan/sensor_msgs::msg::dds_::LaserScan_/" in kinds["MS"] and kinds["MS"].endswith(
        "/2::,5:,:,:,,"
    )


def test_rmw_flags_reach_every_node():
    import argparse

    from mesa_deploy.bus import ZenohSettings, add_zenoh_arguments, settings_from_args, settings_to_argv

    s = ZenohSettings(rmw="zenoh", domain_id=12, distro="jazzy", namespace="robot1")
    p = argparse.ArgumentParser()
    add_zenoh_arguments(p)
    back = settings_from_args(p.parse_args(settings_to_argv(s)))
    assert (back.rmw, back.domain_id, back.distro, back.namespace) == ("zenoh", 12, "jazzy", "robot1")
    assert "--rmw" not in settings_to_argv(ZenohSettings())
    with pytest.raises(ConfigError, match="rmw 'dds'"):
        ZenohSettings(rmw="dds")
    with pytest.raises(ConfigError, match="domain_id 999"):
        ZenohSettings(domain_id=999)


def test_recorder_key_lookup_and_acl_keys_in_the_rmw_scheme():
    from mesa_deploy.bus.config import stack_key_exprs
    from mesa_deploy.bus.topics import topic_for_key

    key = R.topic_key(0, "scan", "sensor_msgs/msg/LaserScan", "robot1")
    assert topic_for_key(key, "robot1") == "/scan" and topic_for_key(key, "robot2") is None
    assert (
        topic_for_key(R.topic_key(0, "humans/markers", "visualization_msgs/msg/MarkerArray"))
        == "/humans/markers"
    )
    assert topic_for_key("robot1/scan", "robot1") == "/scan"  # the bridge scheme unchanged
    keys = stack_key_exprs("robot1", "jazzy", rmw="zenoh", domain_id=3)
    assert "3/robot1/cmd_vel/geometry_msgs::msg::dds_::TwistStamped_/*" in keys and "@ros2_lv/3/**" in keys
