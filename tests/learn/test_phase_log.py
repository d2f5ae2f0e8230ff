"""The training run's phase log (phases.json) and wall-time budget, against closed-form values."""

from __future__ import annotations

import json
import os

import pytest

from mesa_deploy.learn.phase_log import PhaseLog
from mesa_deploy.learn.wall_budget import WallBudget


class FakeClock:
    """A wall clock the test moves by hand [s]."""

    def __init__(self, t: float = 1000.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


def test_phase_totals_units_and_load_statistics(tmp_path):
    log = PhaseLog(tmp_path / "phases.json")
    log.add("imitation", 1.5, 1, 4, "epoch", load1=2.0)
    log.add("imitation", 2.25, 2, 4, "ignored: the first unit stays", load1=5.0)
    log.add("imitation", 0.25, load1=0.5)  # no progress given: done/total stay
    log.add("validation", 3.0, unit="validation", load1=1.0)
    p = log.phases["imitation"]
    assert p["wall_s"] == 4.0 and p["unit"] == "epoch"
    assert (p["done"], p["total"]) == (2, 4)
    assert p["load1_samples"] == 3 and p["load1_max"] == 5.0
    assert p["load1_mean"] == pytest.approx((2.0 + 5.0 + 0.5) / 3, abs=1e-12)
    v = log.phases["validation"]
    assert v == {
        "wall_s": 3.0,
        "unit": "validation",
        "load1_samples": 1,
        "load1_mean": 1.0,
        "load1_max": 1.0,
    }
    assert list(log.phases) == ["imitation", "validation"]  # first-seen order


def test_default_load_is_the_machines(tmp_path):
    log = PhaseLog(tmp_path / "phases.json")
    log.add("rl updates", 0.1)
    p = log.phases["rl updates"]
    assert p["load1_samples"] == 1 and p["load1_mean"] == p["load1_max"] >= 0.0
    assert "done" not in p


def test_written_document_and_resumed_totals(tmp_path):
    path = tmp_path / "phases.json"
    log = PhaseLog(path)
    log.add("reinforcement", 10.0, 8, 16, "episode", load1=1.0)
    log.write(12.5, threads=1, collect_backend="serial", collect_workers=1, stopped=None)
    doc = json.loads(path.read_text())
    assert list(doc) == [
        "phases",
        "wall_s",
        "cpus",
        "threads",
        "collect_backend",
        "collect_workers",
        "stopped",
    ]
    assert doc["wall_s"] == 12.5 and doc["cpus"] == os.cpu_count() and doc["stopped"] is None
    assert doc["phases"]["reinforcement"]["done"] == 8
    assert not (tmp_path / "phases.json.tmp").exists()  # written through a temporary file, then replaced
    # a resumed run continues from the saved totals (the trainer keeps them in train_state.pt)
    again = PhaseLog(path, json.loads(json.dumps(log.phases)))
    again.add("reinforcement", 5.0, 16, 16, load1=3.0)
    r = again.phases["reinforcement"]
    assert r["wall_s"] == 15.0 and r["done"] == 16 and r["load1_samples"] == 2 and r["load1_mean"] == 2.0


def test_run_wall_time_sums_resumed_calls():
    clock = FakeClock()
    b = WallBudget(clock)
    clock.t += 7.0
    assert b.elapsed() == 7.0
    b.resume(100.0)  # a resumed run saved at 100 s of wall time
    clock.t += 2.5
    assert b.elapsed() == 102.5


def test_budget_runs_out_at_its_deadline_and_not_without_one():
    clock = FakeClock()
    b = WallBudget(clock)
    b.start(None)
    clock.t += 1e9
    assert not b.out_of_time()
    b.start(60.0)
    clock.t += 59.5
    assert not b.out_of_time()
    clock.t += 0.5
    assert b.out_of_time()  # at the deadline: out of time
    b.start(60.0)  # each call of the trainer's run() gets its own budget
    assert not b.out_of_time()
