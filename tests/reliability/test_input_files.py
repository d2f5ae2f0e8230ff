"""Every file a user hands in is validated with a clear error .

One table of bad files — map YAML/PGM, physics scenarios (``sim/*.yaml``), training configs
(``configs/train/*.yaml``, crowd scenario options included), checkpoints — each built from a shipped,
valid file with one thing broken. Every case must raise the subsystem's :class:`MesaError` whose
message names the file, the field and the bad value; the CLI turns it into exit code 2 and one line
on stderr, no traceback.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest
import torch
import yaml

from mesa_deploy import cli
from mesa_deploy.errors import CheckpointError, ConfigError, MapError, MesaError
from mesa_deploy.learn.cli import add_arguments as train_arguments
from mesa_deploy.learn.cli import build_config
from mesa_deploy.nav.map_file import load_map
from mesa_deploy.physics.scenario import load_sim
from mesa_deploy.policy.checkpoint import load_checkpoint, save_checkpoint
from mesa_deploy.policy.networks import make_network
from mesa_deploy.policy.stack_policy import load_policy_network

ROOT = Path(__file__).resolve().parents[2]


# ------------------------------------------------------------------ builders: (tmp) -> path
def map_yaml(**change) -> Callable[[Path], Path]:
    """maps/corridor.yaml (+ its PGM) copied, with ``change`` applied (value None deletes the key)."""

    def build(tmp: Path) -> Path:
        shutil.copy(ROOT / "maps" / "corridor.pgm", tmp / "corridor.pgm")
        doc = yaml.safe_load((ROOT / "maps" / "corridor.yaml").read_text())
        for k, v in change.items():
            if v is _DELETE:
                doc.pop(k)
            else:
                doc[k] = v
        path = tmp / "bad_map.yaml"
        path.write_text(yaml.safe_dump(doc))
        return path

    return build


_DELETE = object()


def raw_file(name: str, content: bytes | str) -> Callable[[Path], Path]:
    def build(tmp: Path) -> Path:
        shutil.copy(ROOT / "maps" / "corridor.pgm", tmp / "corridor.pgm")
        path = tmp / name
        path.write_bytes(content.encode() if isinstance(content, str) else content)
        return path

    return build


def map_with_pgm(content: bytes) -> Callable[[Path], Path]:
    def build(tmp: Path) -> Path:
        (tmp / "corridor.pgm").write_bytes(content)
        path = tmp / "bad_map.yaml"
        path.write_text((ROOT / "maps" / "corridor.yaml").read_text())
        return path

    return build


def sim_yaml(patch: Callable[[dict], None]) -> Callable[[Path], Path]:
    """sim/corridor.yaml with ``patch(doc)`` applied; its map path made absolute."""

    def build(tmp: Path) -> Path:
        doc = yaml.safe_load((ROOT / "sim" / "corridor.yaml").read_text())
        doc["map"] = str(ROOT / "maps" / "corridor.yaml")
        patch(doc)
        path = tmp / "bad_scenario.yaml"
        path.write_text(yaml.safe_dump(doc))
        return path

    return build


def train_yaml(patch: Callable[[dict], None]) -> Callable[[Path], Path]:
    def build(tmp: Path) -> Path:
        doc = yaml.safe_load((ROOT / "configs" / "train" / "mesa-tb3.yaml").read_text())
        patch(doc)
        path = tmp / "bad_train.yaml"
        path.write_text(yaml.safe_dump(doc))
        return path

    return build


def _set(keys: str, value):
    def patch(doc: dict) -> None:
        *head, last = keys.split(".")
        d = doc
        for k in head:
            d = d.setdefault(k, {}) if not k.isdigit() else d[int(k)]
        if last.isdigit():
            d[int(last)] = value
        else:
            d[last] = value

    return patch


def checkpoint(kind: str) -> Callable[[Path], Path]:
    def build(tmp: Path) -> Path:
        path = tmp / "bad.pt"
        if kind in ("truncated", "flipped", "sarl"):
            policy = "sarl" if kind == "sarl" else "mesa"
            save_checkpoint(path, make_network(policy), policy_name=policy, config={"policy": policy})
            data = bytearray(path.read_bytes())
            if kind == "truncated":
                data = data[: len(data) // 2]
            elif kind == "flipped":  # one byte inside the last tensor's storage
                data[-200] ^= 0xFF
            path.write_bytes(bytes(data))
        elif kind == "garbage":
            path.write_bytes(b"\x80\x04not a checkpoint at all" * 20)
        elif kind == "empty":
            path.write_bytes(b"")
        elif kind == "plain_tensor":
            torch.save({"w": torch.zeros(3)}, path)
        elif kind == "holonomic":  # a network built for the holonomic robot state (robot_dim 5)
            save_checkpoint(path, make_network("mesa", robot_dim=5), policy_name="mesa-paper", config={})
        return path

    return build


def load_train(path: Path):
    import argparse

    p = argparse.ArgumentParser()
    train_arguments(p)
    return build_config(p.parse_args(["--config", str(path), "--preset", "tb3"]))


# ------------------------------------------------------------------ the table
# (id, builder, loader, error class, substrings the message must contain besides the path)
CASES = [
    # maps: YAML
    ("map/invalid-yaml", raw_file("bad_map.yaml", "image: [corridor.pgm\nresolution: 0.05\n"), load_map, MapError,
     ["invalid YAML"]),
    ("map/not-a-mapping", raw_file("bad_map.yaml", "- corridor.pgm\n- 0.05\n"), load_map, MapError, ["mapping"]),
    ("map/empty", raw_file("bad_map.yaml", ""), load_map, MapError, ["mapping", "None"]),
    ("map/unknown-key", map_yaml(resolutoin=0.05), load_map, MapError, ["unknown field", "resolutoin"]),
    ("map/missing-resolution", map_yaml(resolution=_DELETE), load_map, MapError, ["'resolution'"]),
    ("map/resolution-0", map_yaml(resolution=0), load_map, MapError, ["'resolution'", "got 0"]),
    ("map/resolution-negative", map_yaml(resolution=-0.05), load_map, MapError, ["'resolution'", "-0.05"]),
    ("map/resolution-string", map_yaml(resolution="fine"), load_map, MapError, ["'resolution'", "'fine'"]),
    ("map/resolution-null", map_yaml(resolution=None), load_map, MapError, ["'resolution'", "None"]),
    ("map/resolution-bool", map_yaml(resolution=True), load_map, MapError, ["'resolution'", "True"]),
    ("map/resolution-nan", map_yaml(resolution=float("nan")), load_map, MapError, ["'resolution'", "nan"]),
    ("map/origin-string", map_yaml(origin="0 0 0"), load_map, MapError, ["'origin'", "'0 0 0'"]),
    ("map/origin-two", map_yaml(origin=[1.0, 2.0]), load_map, MapError, ["'origin'", "[1.0, 2.0]"]),
    ("map/origin-item-string", map_yaml(origin=[1.0, "x", 0.0]), load_map, MapError, ["'origin'", "'x'"]),
    ("map/origin-mapping", map_yaml(origin={"x": 1}), load_map, MapError, ["'origin'", "{'x': 1}"]),
    ("map/origin-inf", map_yaml(origin=[1.0, float("inf"), 0.0]), load_map, MapError, ["'origin'", "inf"]),
    ("map/negate-2", map_yaml(negate=2), load_map, MapError, ["'negate'", "2"]),
    ("map/mode", map_yaml(mode="fuzzy"), load_map, MapError, ["'mode'", "'fuzzy'"]),
    ("map/occupied-thresh", map_yaml(occupied_thresh=1.5), load_map, MapError, ["'occupied_thresh'", "1.5"]),
    ("map/thresh-order", map_yaml(free_thresh=0.9), load_map, MapError, ["'free_thresh'", "0.9"]),
    ("map/image-missing", map_yaml(image="nowhere.pgm"), load_map, MapError, ["'image'", "nowhere.pgm"]),
    ("map/image-number", map_yaml(image=7), load_map, MapError, ["'image'", "7"]),
    ("map/missing-yaml", lambda tmp: tmp / "absent.yaml", load_map, MapError, ["cannot read"]),
    # maps: PGM
    ("pgm/empty", map_with_pgm(b""), load_map, MapError, ["corridor.pgm"]),
    ("pgm/bad-magic", map_with_pgm(b"P9\n2 2\n255\n\x00\x00\x00\x00"), load_map, MapError, ["corridor.pgm"]),
    ("pgm/truncated", map_with_pgm(b"P5\n100 100\n255\n" + bytes(50)), load_map, MapError, ["corridor.pgm"]),
    ("pgm/garbled-header", map_with_pgm(b"P5\nten ten\n255\n" + bytes(100)), load_map, MapError, ["corridor.pgm"]),
    ("pgm/zero-size", map_with_pgm(b"P5\n0 0\n255\n"), load_map, MapError, ["corridor.pgm"]),
    ("pgm/maxval-0", map_with_pgm(b"P5\n2 2\n0\n" + bytes(4)), load_map, MapError, ["corridor.pgm"]),
    ("pgm/huge-size", map_with_pgm(b"P5\n2000000000 2000000000\n255\n" + bytes(8)), load_map, MapError,
     ["corridor.pgm"]),
    # physics scenarios (sim/*.yaml)
    ("sim/unknown-key", sim_yaml(_set("colour", "red")), load_sim, ConfigError, ["unknown field", "colour"]),
    ("sim/unknown-nested", sim_yaml(_set("robot.speed", 1.0)), load_sim, ConfigError, ["robot.speed"]),
    ("sim/time-limit-string", sim_yaml(_set("time_limit_s", "long")), load_sim, ConfigError,
     ["'time_limit_s'", "'long'"]),
    ("sim/time-limit-negative", sim_yaml(_set("time_limit_s", -5)), load_sim, ConfigError, ["'time_limit_s'", "-5"]),
    ("sim/start-two", sim_yaml(_set("robot.start", [1.0, 2.0])), load_sim, ConfigError, ["'robot.start'", "[1.0, 2.0]"]),
    ("sim/start-string", sim_yaml(_set("robot.start", "origin")), load_sim, ConfigError, ["'robot.start'", "'origin'"]),
    ("sim/model", sim_yaml(_set("robot.model", "kobuki")), load_sim, ConfigError, ["'robot.model'", "'kobuki'"]),
    ("sim/max-humans", sim_yaml(_set("humans.max_humans", -1)), load_sim, ConfigError, ["'humans.max_humans'", "-1"]),
    ("sim/max-humans-float", sim_yaml(_set("humans.max_humans", 2.5)), load_sim, ConfigError,
     ["'humans.max_humans'", "2.5"]),
    ("sim/flow-spawn", sim_yaml(_set("humans.flows.0.spawn", [1.0, 0.0, 0.0, 1.0])), load_sim, ConfigError,
     ["'spawn'", "[1.0, 0.0, 0.0, 1.0]"]),
    ("sim/flow-unknown", sim_yaml(_set("humans.flows.0.colour", 1)), load_sim, ConfigError,
     ["humans.flows[0].colour"]),
    ("sim/flows-mapping", sim_yaml(_set("humans.flows", {"a": 1})), load_sim, ConfigError, ["'humans.flows'"]),
    ("sim/lidar", sim_yaml(_set("physics.lidar", "velodyne")), load_sim, ConfigError, ["'physics.lidar'", "'velodyne'"]),
    ("sim/physics-hz", sim_yaml(_set("physics.physics_hz", 5)), load_sim, ConfigError, ["'physics.physics_hz'", "5"]),
    ("sim/robot-not-mapping", sim_yaml(_set("robot", [1, 2])), load_sim, ConfigError, ["'robot'", "[1, 2]"]),
    ("sim/map-missing", sim_yaml(_set("map", "/nonexistent/m.yaml")), load_sim, ConfigError,
     ["'map'", "/nonexistent/m.yaml"]),
    ("sim/map-invalid", sim_yaml(_set("map", str(ROOT / "sim" / "corridor.yaml"))), load_sim, ConfigError,
     ["'map'", "unknown field"]),
    ("sim/not-a-mapping", raw_file("bad_scenario.yaml", "[1, 2, 3]\n"), load_sim, ConfigError, ["[1, 2, 3]"]),
    ("sim/invalid-yaml", raw_file("bad_scenario.yaml", "map: {a: 1\n"), load_sim, ConfigError, ["invalid YAML"]),
    # training configs (configs/train/*.yaml), crowd scenario options included
    ("train/unknown-key", train_yaml(_set("learning_rate", 0.1)), load_train, ConfigError,
     ["unknown field", "learning_rate"]),
    ("train/epochs-string", train_yaml(_set("il_epochs", "many")), load_train, ConfigError, ["'il_epochs'", "'many'"]),
    ("train/epochs-negative", train_yaml(_set("il_epochs", -1)), load_train, ConfigError, ["il_epochs", "-1"]),
    ("train/optimizer", train_yaml(_set("optimizer", "rmsprop")), load_train, ConfigError,
     ["'optimizer'", "'rmsprop'"]),
    ("train/threads-zero", train_yaml(_set("threads", 0)), load_train, ConfigError, ["threads", "0"]),
    ("train/lr-bool", train_yaml(_set("il_lr", True)), load_train, ConfigError, ["'il_lr'", "True"]),
    ("train/scenario-unknown", train_yaml(_set("scenario.crowd", 3)), load_train, ConfigError, ["scenario.crowd"]),
    ("train/scenario-name", train_yaml(_set("scenario.name", "stadium")), load_train, ConfigError, ["'stadium'"]),
    ("train/scenario-humans", train_yaml(_set("scenario.n_humans", -3)), load_train, ConfigError,
     ["n_humans", "-3"]),
    ("train/scenario-humans-str", train_yaml(_set("scenario.n_humans", "ten")), load_train, ConfigError,
     ["scenario.n_humans", "'ten'"]),
    ("train/world-kinematics", train_yaml(_set("world.robot.kinematics", "tank")), load_train, ConfigError,
     ["kinematics", "'tank'"]),
    ("train/world-unknown", train_yaml(_set("world.gravity", 9.8)), load_train, ConfigError, ["world.gravity"]),
    ("train/not-a-mapping", raw_file("bad_train.yaml", "- 1\n"), load_train, ConfigError, ["[1]"]),
    # checkpoints
    ("ckpt/missing", lambda tmp: tmp / "absent.pt", load_checkpoint, CheckpointError, ["not found"]),
    ("ckpt/empty", checkpoint("empty"), load_checkpoint, CheckpointError, []),
    ("ckpt/garbage", checkpoint("garbage"), load_checkpoint, CheckpointError, []),
    ("ckpt/truncated", checkpoint("truncated"), load_checkpoint, CheckpointError, []),
    ("ckpt/flipped-byte", checkpoint("flipped"), load_checkpoint, CheckpointError, []),
    ("ckpt/not-a-checkpoint", checkpoint("plain_tensor"), load_checkpoint, CheckpointError, []),
    ("ckpt/other-policy", checkpoint("sarl"), lambda p: load_checkpoint(p, expected_policy="mesa"), CheckpointError,
     ["'sarl'", "'mesa'"]),
    ("ckpt/holonomic-for-tb3", checkpoint("holonomic"), lambda p: load_policy_network(str(p)), CheckpointError,
     ["robot_dim is 5", "needs 6"]),
]  # fmt: skip


@pytest.mark.parametrize("build,load,err,parts", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_file_gives_a_clear_error(tmp_path: Path, build, load, err, parts):
    path = build(tmp_path)
    with pytest.raises(err) as info:
        load(path)
    msg = str(info.value)
    assert str(tmp_path) in msg, msg  # names the bad file (the map YAML, or the PGM it points to)
    for part in parts:  # ... the field and the value
        assert part in msg, f"{part!r} not in {msg!r}"
    assert "\n" not in msg.strip() or "invalid YAML" in msg  # one line (YAML's own error spans lines)


def test_the_table_covers_every_user_file_kind():
    kinds = {c[0].split("/")[0] for c in CASES}
    assert kinds == {"map", "pgm", "sim", "train", "ckpt"} and len(CASES) >= 60


# ------------------------------------------------------------------ through the CLI
CLI_CASES = [
    ("sim", sim_yaml(_set("robot.start", [1.0, 2.0])), ["sim", "--scenario"], "'robot.start'"),
    ("sim-unknown", sim_yaml(_set("colour", "red")), ["sim", "--scenario"], "colour"),
    ("sim-map", sim_yaml(_set("map", "/nonexistent/m.yaml")), ["sim", "--scenario"], "'map'"),
    (
        "train",
        train_yaml(_set("optimizer", "rmsprop")),
        ["train", "--preset", "tb3", "--config"],
        "'rmsprop'",
    ),
]


@pytest.mark.parametrize("build,argv,part", [c[1:] for c in CLI_CASES], ids=[c[0] for c in CLI_CASES])
def test_cli_exits_2_with_one_line(tmp_path: Path, capsys, build, argv, part):
    path = build(tmp_path)
    code = cli.main([*argv, str(path)])
    err = capsys.readouterr().err
    assert code == 2
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert (
        len(lines) == 1 and lines[0].startswith("error: ") and str(path) in lines[0] and part in lines[0]
    ), err
    assert "Traceback" not in err


@pytest.mark.slow
def test_cli_process_prints_no_traceback(tmp_path: Path):
    """The installed entry point, as a user runs it: ``mesa-deploy sim --scenario bad.yaml``."""
    path = sim_yaml(_set("time_limit_s", "long"))(tmp_path)
    proc = subprocess.run([sys.executable, "-m", "mesa_deploy.cli", "sim", "--scenario", str(path)],
                          check=False, capture_output=True, text=True, timeout=120, cwd=tmp_path)  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    # pybullet prints its build banner on import (physics/robot.py imports it): not ours to count
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip() and not ln.startswith("pybullet build time")]
    assert len(lines) == 1 and lines[0].startswith("error: ") and "Traceback" not in proc.stderr, proc.stderr
    assert "'time_limit_s'" in proc.stderr and "'long'" in proc.stderr and str(path) in proc.stderr
    assert not (tmp_path / "runs").exists() or not any((tmp_path / "runs").iterdir())  # nothing was started


def test_mesa_error_family():
    assert issubclass(MapError, ConfigError) and issubclass(ConfigError, MesaError)
    assert issubclass(CheckpointError, MesaError)
