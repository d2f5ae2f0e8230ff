"""tools/bench/stack_benchmark.py: resume bookkeeping, the report block, and one real tiny run."""

from __future__ import annotations

import importlib.util
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from mesa_deploy.robot_description import BURGER

ROOT = Path(__file__).resolve().parents[2]
SHORT = ROOT / "tests" / "nodes" / "short_corridor.yaml"


def _load():
    spec = importlib.util.spec_from_file_location(
        "stack_benchmark", ROOT / "tools" / "bench" / "stack_benchmark.py"
    )
    mod = importlib.util.module_from_spec(spec)
    sys.modules["stack_benchmark"] = mod  # dataclasses look their module up
    assert spec.loader is not None
    spec.loader.exec_module(mod)
    return mod


sb = _load()


def test_missing_seeds_run_in_contiguous_blocks() -> None:
    assert sb.contiguous([1003, 1000, 1001, 1007, 1008]) == [(1000, 2), (1003, 1), (1007, 2)]
    assert sb.contiguous([]) == []


def test_saved_results_are_reused_only_for_the_same_code(tmp_path: Path) -> None:
    f = tmp_path / "m.jsonl"
    f.write_text("\n".join([json.dumps({"seed": 1000, "code": "abc"}), "{broken", json.dumps({"seed": 1001, "code": "old"}),
                            json.dumps({"seed": 1002, "code": "abc"})]) + "\n")  # fmt: skip
    assert [r["seed"] for r in sb.read_records(f, "abc")] == [1000, 1002]
    assert sb.read_records(tmp_path / "none.jsonl", "abc") == []


def test_report_block_is_replaced_and_the_rest_kept(tmp_path: Path) -> None:
    out = tmp_path / "r.md"
    out.write_text(f"# Title\n\nintro\n\n{sb.BEGIN}\nold\n{sb.END}\n\nafter\n")
    sb.write_report(out, f"{sb.BEGIN}\nnew\n{sb.END}")
    text = out.read_text()
    assert "intro" in text and "after" in text and "new" in text and "old" not in text


def test_summary_figures_from_records() -> None:
    case = sb.MapCase.load(str(SHORT))
    assert case.straight_m == pytest.approx(2.0) and case.dijkstra_m >= case.straight_m
    assert case.floor_s(2.0) == pytest.approx((2.0 - 0.25) / BURGER.max_linear_mps)  # the firmware's clamp
    recs = [
        {"seed": 1, "outcome": "success", "success": True, "time_s": 10.0, "path_length_m": 2.1, "collisions": 0,
         "loc_error_mean_m": 0.02, "loc_error_max_m": 0.05, "det_tp": 8, "det_fp": 2, "det_fn": 0,
         "wz_intrusion_events": 1, "min_gap_m": 0.4},
        {"seed": 2, "outcome": "timeout", "success": False, "reason": "blocked at door (6.0, 4.3) for 60 s",
         "time_s": 30.0, "path_length_m": 1.0, "collisions": 0, "loc_error_mean_m": 0.04, "loc_error_max_m": 0.35,
         "det_tp": 2, "det_fp": 0, "det_fn": 2, "wz_intrusion_events": 3, "min_gap_m": 0.1},
    ]  # fmt: skip
    s = sb.summarise(case, recs)
    assert (s["n"], s["success"], s["timeouts"]) == (2, 1, 1)
    assert s["reasons"] == {"timeout: blocked at door (6.0, 4.3) for 60 s": 1}
    assert s["precision"] == pytest.approx(10 / 12) and s["recall"] == pytest.approx(10 / 12)
    assert s["loc_max"] == 0.35 and s["episodes_loc_over_0_3"] == 1 and s["min_gap"] == 0.1
    assert s["t_med"] == 10.0 and s["wz_events"] == 2.0 and math.isnan(s["recall_all"])


@pytest.mark.slow
def test_one_short_episode_writes_a_valid_report_and_a_rerun_resumes(tmp_path: Path) -> None:
    out, work = tmp_path / "docs" / "stack-benchmark.md", tmp_path / "work"
    cmd = [
        sys.executable,
        str(ROOT / "tools" / "bench" / "stack_benchmark.py"),
        "--maps",
        str(SHORT),
        "--episodes",
        "1",
        "--out",
        str(out),
        "--work",
        str(work),
        "--code-version",
        "test",
    ]  # fmt: skip (other commits landing between the runs must not void the resume)
    run = subprocess.run(
        cmd, capture_output=True, text=True, timeout=400, check=False
    )  # ~40 s on a quiet machine
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    assert "episode seed 1000:" in run.stdout  # progress while running
    recs = [json.loads(ln) for ln in (work / "short_corridor.jsonl").read_text().splitlines()]
    assert len(recs) == 1 and recs[0]["seed"] == 1000 and len(recs[0]["trajectory"]) > 20
    start = recs[0]["trajectory"][0]
    assert math.dist(start, (4.0, 0.0)) < 0.1  # the scenario's start
    text = out.read_text()
    assert sb.BEGIN in text and sb.END in text and "| short_corridor | 1/1 |" in text
    png = tmp_path / "docs" / "figures" / "stack-short_corridor.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)
    assert again.returncode == 0 and "1 of 1 episodes saved, 0 to run" in again.stdout
    assert "mesa_deploy.cli sim" not in again.stdout  # nothing run again
