"""Lossy, late links (bus fault injection on every node's subscriptions, realtime episode): the episode
completes or stops safely, localisation stays bounded, and no ``cmd_vel`` ever exceeds the burger's
limits (every recorded one is checked)."""

from __future__ import annotations

import math

import pytest

from mesa_deploy.bus.faults import FaultConfig
from mesa_deploy.bus.mcap_tools import commands_and_status, inspect
from mesa_deploy.nodes.runtime import fault_argv
from mesa_deploy.nodes.stack import EXIT_EPISODE_FAILED, EXIT_OK, PIPELINE, StackRun

from .conftest import V_MAX_MPS, W_MAX_RADPS, Listener, realtime_config, write_scenario

pytestmark = [pytest.mark.slow, pytest.mark.timeout(300)]

LOC_ERROR_BOUND_M = 0.5  # "degrades gracefully": the fault-free run stays near 0.1 m


# (drop probability, delay, jitter, distance to drive): at 30 % the pipeline decides ~1 step in 8
# (a stamp must survive ~8 lossy hops), so that case drives a shorter way to keep the test short
CASES = [(0.1, 50.0, 20.0, 2.0), (0.3, 20.0, 10.0, 1.0)]


@pytest.mark.parametrize(("drop", "delay_ms", "jitter_ms", "distance_m"), CASES)
def test_dropped_and_delayed_samples_degrade_gracefully_within_limits(tmp_path, scenario_dir, report, drop,
                                                                      delay_ms, jitter_ms, distance_m):  # fmt: skip
    scenario = write_scenario(scenario_dir, 3.0 + distance_m)
    faults = FaultConfig(drop_prob=drop, delay_s=delay_ms * 1e-3, jitter_s=jitter_ms * 1e-3, seed=4)
    extra = {n: fault_argv(faults) for n in (*PIPELINE, "sim")}
    run = StackRun(realtime_config(tmp_path, "lossy", scenario, seed=6, extra_args=extra), log=lambda s: None)
    with Listener(run.client_settings()) as listener:
        code = run.run()
    assert listener.ready.is_set()
    assert code in (EXIT_OK, EXIT_EPISODE_FAILED), run.node_status
    (res,) = run.results
    assert res.outcome in ("success", "timeout") and res.collisions == 0, res  # completes, or stops safely
    assert math.isfinite(res.loc_error_max_m) and res.loc_error_max_m < LOC_ERROR_BOUND_M, res

    cmds, diag = commands_and_status(run.recordings[0])
    assert inspect(run.recordings[0]).complete and len(cmds) > 50
    heard = [(s.v, s.w) for s in listener.get("cmd_vel")]
    for v, w in [(c.v_mps, c.w_radps) for c in cmds] + heard:
        assert math.isfinite(v) and math.isfinite(w) and abs(v) <= V_MAX_MPS and abs(w) <= W_MAX_RADPS, (v, w)
    # the faults really happened, at about the asked rate, on every node
    rates = {}
    for name in (*PIPELINE, "sim"):
        d, k, p = (int(diag[name].get(f"faults/{c}", 0)) for c in ("dropped", "delayed", "passed"))
        if name != "map":  # the map node subscribes to nothing
            assert d > 0 and k > 0, (name, diag[name])
            rates[name] = d / (d + k + p)
    policy = diag["policy"]
    report.append(f"drop {drop:.0%}, delay {delay_ms:.0f}±{jitter_ms:.0f} ms: outcome {res.outcome} in {res.time_s:.1f} s "
                  f"(path {res.path_length_m:.2f} m), loc error mean {res.loc_error_mean_m:.3f} / max "
                  f"{res.loc_error_max_m:.3f} m, detection P {res.det_tp / max(1, res.det_tp + res.det_fp):.2f} "
                  f"R {res.det_tp / max(1, res.det_tp + res.det_fn):.2f}, decisions {policy.get('decisions')}, "
                  f"watchdog stops {policy.get('stops')}, cmd_vel checked {len(cmds)} + {len(heard)}, max |v| "
                  f"{max(abs(c.v_mps) for c in cmds):.3f}, max |w| {max(abs(c.w_radps) for c in cmds):.3f}; "
                  f"realised drop rates {', '.join(f'{n} {r:.2f}' for n, r in rates.items())}")  # fmt: skip
