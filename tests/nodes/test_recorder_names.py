"""Every recorder process the launcher starts reports on ``diagnostics`` under its own supervisor name, so
the supervisor's hang check hears it (a silent name is killed as hung after the start-up grace)."""

from __future__ import annotations

from mesa_deploy.bus import ZenohSettings
from mesa_deploy.nodes import recorder
from mesa_deploy.nodes.launch import Launcher, StackConfig


def test_each_recorder_spec_reports_under_its_supervisor_name(tmp_path):
    cfg = StackConfig(map="corridor", scenario=None, record=tmp_path / "run.mcap", run_dir=tmp_path / "run",
                      zenoh=ZenohSettings())  # fmt: skip
    launcher = Launcher(cfg, 7447, lambda role: cfg.zenoh, lambda: (0, 0))
    specs = [s for s in launcher.specs() if s.argv()[2] == "mesa_deploy.nodes.recorder"]
    assert sorted(s.name for s in specs) == ["recorder", recorder.STANDBY_NODE]
    for s in specs:
        assert recorder.node_name(s.argv()[3:]) == s.name, s.name
    # the restarted recorder, which stays a standby while another one is active, is still "recorder"
    assert recorder.node_name(["--out", "x.mcap"]) == "recorder"
    # the launcher restarts the active recorder as a standby that keeps its name
    active = next(s for s in specs if s.name == "recorder")
    again = active.argv()
    assert "--restarted" in again and "--standby" not in again
    assert recorder.node_name(again[3:]) == "recorder"
