"""One source of truth for map and world: which map and scenario ``mesa-deploy sim`` runs."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from mesa_deploy.cli import main
from mesa_deploy.errors import ConfigError
from mesa_deploy.nodes import cli_sim
from mesa_deploy.nodes.cli_sim import resolve_map_and_scenario
from mesa_deploy.physics.scenario import load_sim, resolve_map_arg, same_file

ROOT = Path(__file__).resolve().parents[2]


def _cfg(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, *argv: str):
    monkeypatch.setattr(cli_sim, "RUNS", tmp_path)
    p = argparse.ArgumentParser()
    cli_sim.add_arguments(p)
    return cli_sim.config_from_args(p.parse_args(["--no-record", *argv]))


def test_scenario_alone_serves_its_own_map(tmp_path, monkeypatch):
    cfg = _cfg(tmp_path, monkeypatch, "--scenario", str(ROOT / "sim" / "office.yaml"))
    assert same_file(resolve_map_arg(cfg.map), ROOT / "maps" / "office.yaml")
    assert same_file(cfg.scenario, ROOT / "sim" / "office.yaml")


def test_map_yaml_path_is_a_map_and_picks_its_scenario(tmp_path, monkeypatch):
    cfg = _cfg(tmp_path, monkeypatch, "--map", str(ROOT / "maps" / "hall.yaml"))
    assert same_file(cfg.map, ROOT / "maps" / "hall.yaml")
    assert same_file(cfg.scenario, ROOT / "sim" / "hall.yaml")
    assert same_file(load_sim(cfg.scenario).map_path(), cfg.map)


def test_map_name_alone_picks_the_shipped_scenario(tmp_path, monkeypatch):
    cfg = _cfg(tmp_path, monkeypatch, "--map", "office")
    assert (cfg.map, cfg.scenario) == ("office", "office")
    cfg = _cfg(tmp_path, monkeypatch)
    assert (cfg.map, cfg.scenario) == ("corridor", "corridor")


def test_matching_map_and_scenario_are_accepted():
    m, s = resolve_map_and_scenario(str(ROOT / "maps" / "office.yaml"), str(ROOT / "sim" / "office.yaml"))
    assert same_file(resolve_map_arg(m), ROOT / "maps" / "office.yaml") and same_file(
        s, ROOT / "sim" / "office.yaml"
    )


def test_mismatched_map_and_scenario_are_refused():
    with pytest.raises(ConfigError, match=r"--map corridor .* is not the map of --scenario .*office\.yaml"):
        resolve_map_and_scenario("corridor", str(ROOT / "sim" / "office.yaml"))


def test_swapped_kinds_are_refused():
    with pytest.raises(ConfigError, match="is a sim scenario, not a map_server map YAML"):
        resolve_map_and_scenario(str(ROOT / "sim" / "office.yaml"), None)
    with pytest.raises(ConfigError, match="is a map_server map YAML, not a sim scenario"):
        resolve_map_and_scenario(None, str(ROOT / "maps" / "office.yaml"))
    with pytest.raises(ConfigError, match="is a map_server map YAML, not a sim scenario"):
        load_sim(ROOT / "maps" / "office.yaml")


def test_a_map_without_scenario_asks_for_one(tmp_path):
    (tmp_path / "warehouse.yaml").write_text((ROOT / "maps" / "hall.yaml").read_text())
    (tmp_path / "hall.pgm").write_bytes((ROOT / "maps" / "hall.pgm").read_bytes())
    with pytest.raises(ConfigError, match=r"no scenario sim/warehouse\.yaml .* pass --scenario"):
        resolve_map_and_scenario(str(tmp_path / "warehouse.yaml"), None)


def test_a_mismatch_is_an_error_line_not_a_traceback(capsys):
    code = main(["sim", "--map", "corridor", "--scenario", str(ROOT / "sim" / "office.yaml"), "--no-record"])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("error:") and "Traceback" not in err and "office.yaml" in err


@pytest.mark.parametrize(
    ("robot", "words"),
    [
        ("{start: [.nan, 0.0, 0.0], goal: [12.0, 0.0]}", ["robot.start", "finite"]),
        ("{start: [4.0, 1.6, 0.0], goal: [12.0, 0.0]}", ["robot.start", "occupied cell"]),
        ("{start: [4.0, 0.0, 0.0], goal: [40.0, 0.0]}", ["robot.goal", "off the map"]),
    ],
)
def test_bad_start_or_goal_stops_sim_before_any_process(tmp_path, capsys, robot: str, words: list[str]):
    bad = tmp_path / "bad.yaml"
    bad.write_text(f"map: {ROOT / 'maps' / 'corridor.yaml'}\nrobot: {robot}\n")
    code = main(["sim", "--scenario", str(bad), "--no-record", "--run-dir", str(tmp_path / "run")])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("error:") and "Traceback" not in err
    for w in words:
        assert w in err
    assert not (tmp_path / "run").exists()  # refused before anything started
