"""Delayed and jittered links on the real processes: a 200 ± 100 ms delay on every node's subscriptions
(bus fault injection) stops the robot instead of letting it drive on old data.

Real-time mode at factor 1: the sim stamps with the wall clock and the nodes judge a sample's age on its
own stamp (``--stamp-clock wall``). Each hop adds 100-300 ms, so the policy's joined set (scan → pose →
tracks → decision) is about 0.6 s old when it completes, past the 0.5 s input timeout: the safety filter
answers ``stale_input`` and the watchdog keeps sending stops. The jitter reorders samples; every sample
older than the freshest of its topic is dropped and counted (``late/<topic>`` in the diagnostics).
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from mesa_deploy.bus import ZenohSettings
from mesa_deploy.bus.faults import FaultConfig
from mesa_deploy.bus.mcap_tools import commands_and_status
from mesa_deploy.nodes.runtime import fault_argv
from mesa_deploy.nodes.stack import EXIT_EPISODE_FAILED, EXIT_OK, PIPELINE, StackConfig, StackRun

pytestmark = [pytest.mark.slow, pytest.mark.timeout(240)]

SCENARIO = Path(__file__).with_name("short_corridor.yaml")


def test_a_delayed_jittered_link_stops_the_robot(tmp_path):
    faults = FaultConfig(delay_s=0.2, jitter_s=0.1, seed=2)
    extra = {n: fault_argv(faults) for n in (*PIPELINE, "sim")}
    cfg = StackConfig(map="corridor", scenario=str(SCENARIO), episodes=1, seed=3, mode="realtime",
                      realtime_factor=1.0, record=tmp_path / "late.mcap", checkpoint="straight-line",
                      run_dir=tmp_path / "late", zenoh=ZenohSettings(), extra_args=extra)  # fmt: skip
    run = StackRun(cfg, log=lambda s: None)
    code = run.run()
    assert code in (EXIT_OK, EXIT_EPISODE_FAILED), run.node_status
    (res,) = run.results
    cmds, diag = commands_and_status(run.recordings[0])
    policy = diag["policy"]
    stale = int(policy.get("safety/stale_input", 0))
    decisions = int(policy.get("decisions", 0))
    late = {
        n: sum(int(v) for k, v in diag[n].items() if k.startswith("late/")) for n in PIPELINE if n != "map"
    }
    moving = [c for c in cmds if abs(c.v_mps) > 1e-6]
    print(
        f"outcome {res.outcome}, path {res.path_length_m:.2f} m, decisions {decisions}, stale_input {stale}, "
        f"watchdog stops {policy.get('stops')}, moving commands {len(moving)}/{len(cmds)}, late drops {late}"
    )
    assert res.collisions == 0 and not res.success, res
    assert decisions > 20 and stale >= 0.9 * decisions, policy  # judged old on their own stamps
    assert int(policy.get("stops", 0)) > 0, policy
    assert res.path_length_m < 0.3 and math.isfinite(res.loc_error_max_m), res  # it did not drive on
    assert sum(late.values()) > 0, late  # the jitter reordered samples: the older ones were dropped
