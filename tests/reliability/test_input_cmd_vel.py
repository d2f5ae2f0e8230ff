"""cmd_vel never exceeds the TurtleBot3's limits, whatever the policy is fed .

Property test over the whole pure decision path of the policy node: :func:`crowd_state` →
:meth:`PolicyCore.decide` (value policy + action conversion + :class:`SafetyFilter`) with arbitrary —
NaN, ±inf, huge, negative — robot poses, speeds, humans, sub-goals, scans and time stamps. The output
must be finite with ``|v| ≤ 0.22 m/s`` and ``|ω| ≤ 2.84 rad/s``, and no input may make it raise.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mesa_deploy.crowd.presets import tb3_world
from mesa_deploy.nav.safety import SafetyFilter
from mesa_deploy.nav.scan import ScanData
from mesa_deploy.policy.stack_policy import (
    PolicyCore,
    StraightLineValue,
    crowd_state,
    default_checkpoint,
    load_policy_network,
)

V_MAX_MPS, W_MAX_RADPS = 0.22, 2.84  # TurtleBot3 burger limits (ROBOTIS e-Manual)
NOW_NS = 1_000_000_000_000

# Any float, with the nasty ones drawn often: NaN, ±inf, huge, tiny, signed zero.
SPECIAL = [math.nan, math.inf, -math.inf, 1e308, -1e308, 1e30, -1e30, 1e-300, -0.0, 0.0]
wild = st.one_of(
    st.sampled_from(SPECIAL), st.floats(-50.0, 50.0), st.floats(allow_nan=True, allow_infinity=True)
)
sane = st.floats(-10.0, 10.0)
value = st.one_of(sane, wild)  # a mix: mostly plausible values, often broken ones
# Finite values inside PolicyCore's plausibility bounds, extremes included: these reach the network.
big = st.one_of(sane, st.sampled_from([1e5, -1e5, 1e4, -3e3, 1e-300, -0.0]), st.floats(-1e5, 1e5))
speed_big = st.one_of(st.floats(-0.3, 0.3), st.floats(-100.0, 100.0))


@st.composite
def scans(draw):
    """A ScanData with arbitrary header and ranges (None: no scan yet)."""
    if draw(st.integers(0, 9)) == 0:
        return None
    n = draw(st.sampled_from([0, 1, 3, 90, 360, 361]))
    base = draw(st.sampled_from([math.inf, 2.0, 0.3, 0.15, math.nan]))
    r = np.full(n, base, np.float32)
    for _ in range(draw(st.integers(0, 6)) if n else 0):
        with np.errstate(over="ignore"):  # 1e308 → float32 inf, as a float32 wire value would be
            r[draw(st.integers(0, n - 1))] = draw(st.one_of(wild, st.floats(0.0, 6.0)))
    header = st.one_of(st.just(None), wild)
    inc = draw(header)
    amin = draw(header)
    stamp = NOW_NS - draw(st.sampled_from([0, 50_000_000, 400_000_000, 600_000_000, -600_000_000, 10**12]))
    with np.errstate(over="ignore", invalid="ignore"):
        return ScanData(
            angle_min_rad=-math.pi if amin is None else amin,
            angle_increment_rad=(2 * math.pi / max(n, 1)) if inc is None else inc,
            range_min_m=draw(st.one_of(st.just(0.06), wild)),
            range_max_m=draw(st.one_of(st.just(5.6), wild)),
            ranges=r,
            stamp_ns=stamp,
            angle_max_rad=draw(
                st.one_of(st.just(None), st.just(-math.pi + (n - 1) * 2 * math.pi / max(n, 1)), wild)
            ),
        )


@st.composite
def inputs(draw, plausible: bool):
    """Policy inputs: ``plausible`` ones stay within PolicyCore's bounds (the network runs), the others
    mix in NaN/inf/huge values (mostly refused as ``invalid_input``)."""
    v, sp, r = (big, speed_big, st.floats(0.0, 100.0)) if plausible else (value, value, wild)
    n = draw(st.integers(0, 4))
    pose = np.array([draw(v), draw(v), draw(st.floats(-10.0, 10.0) if plausible else value)])
    goal = np.array([draw(v), draw(v)])
    hp = np.array([[draw(v), draw(v)] for _ in range(n)]).reshape(n, 2)
    hv = np.array([[draw(sp), draw(sp)] for _ in range(n)]).reshape(n, 2)
    hr = np.array([draw(st.one_of(st.floats(0.1, 0.5), r)) for _ in range(n)]).reshape(n)
    speed = draw(st.one_of(st.floats(-0.3, 0.3), sp))
    input_ns = NOW_NS - draw(
        st.sampled_from([0, 100_000_000, 499_000_000, 501_000_000, -501_000_000, 10**15])
    )
    return pose, speed, goal, hp, hv, hr, draw(scans()), input_ns


def _cores():
    cores = [pytest.param(PolicyCore(StraightLineValue(tb3_world())), id="straight-line")]
    if default_checkpoint() is not None:  # the shipped mesa-tb3 network (lookahead ~0.1 s a call, and head)
        net, _ = load_policy_network(None)
        cores += [pytest.param(PolicyCore(net), id="mesa-tb3", marks=pytest.mark.slow),
                  pytest.param(PolicyCore(net, mode="head"), id="mesa-tb3-head")]  # fmt: skip
    return cores


CORES = _cores()


def check_limits(d) -> None:
    assert math.isfinite(d.v_mps) and math.isfinite(d.w_radps), d
    assert abs(d.v_mps) <= V_MAX_MPS and abs(d.w_radps) <= W_MAX_RADPS, d


STOPS = ("invalid_input", "invalid_command", "stale_input", "no_scan", "stale_scan", "bad_scan")


def run_decision(core, x):
    pose, speed, goal, hp, hv, hr, scan, input_ns = x
    cs = crowd_state(pose, speed, goal, hp, hv, hr)
    d = core.decide(cs, scan, NOW_NS, input_ns)
    check_limits(d)
    if d.reason in STOPS:
        assert d.v_mps == 0.0 and d.w_radps == 0.0
    return d


@pytest.mark.parametrize("core", CORES)
@settings(max_examples=150, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(x=inputs(plausible=False))
def test_cmd_vel_within_limits_for_any_input(core, x):
    run_decision(core, x)


@pytest.mark.parametrize("core", CORES)
@settings(max_examples=150, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(x=inputs(plausible=True))
def test_cmd_vel_within_limits_for_extreme_but_finite_input(core, x):
    d = run_decision(core, x)
    assert d.reason != "invalid_input", d.detail  # within the bounds the network really runs


def test_limits_are_the_turtlebot3s():
    """The filter a PolicyCore builds uses the burger's limits (the property above relies on it)."""
    cfg = PolicyCore(StraightLineValue(tb3_world())).safety.config
    assert (cfg.max_linear_mps, cfg.max_angular_radps) == (V_MAX_MPS, W_MAX_RADPS)
    assert -V_MAX_MPS <= cfg.min_linear_mps <= 0


@settings(max_examples=2000, deadline=None, derandomize=True)
@given(v=wild, w=wild, scan=scans(), input_ns=st.integers(-(2**62), 2**62))
def test_safety_filter_alone_never_exceeds_limits(v, w, scan, input_ns):
    out_v, out_w, _reason = SafetyFilter().filter(v, w, scan, NOW_NS, input_ns)
    assert math.isfinite(out_v) and math.isfinite(out_w)
    assert abs(out_v) <= V_MAX_MPS and abs(out_w) <= W_MAX_RADPS


def test_non_finite_inputs_stop_without_running_the_policy():
    core = CORES[0].values[0]
    scan = ScanData(-math.pi, 2 * math.pi / 360, 0.06, 5.6, np.full(360, np.inf, np.float32), NOW_NS)
    ok = crowd_state(np.zeros(3), 0.0, np.array([3.0, 0.0]), np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0))
    assert core.decide(ok, scan, NOW_NS, NOW_NS).v_mps > 0  # sanity: a free goal ahead is driven to
    for bad in (
        crowd_state(
            np.array([np.nan, 0, 0]),
            0.0,
            np.array([3.0, 0.0]),
            np.zeros((0, 2)),
            np.zeros((0, 2)),
            np.zeros(0),
        ),
        crowd_state(
            np.zeros(3), np.inf, np.array([3.0, 0.0]), np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0)
        ),
        crowd_state(
            np.zeros(3), 0.0, np.array([np.nan, 0.0]), np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0)
        ),
        crowd_state(
            np.zeros(3), 0.0, np.array([3.0, 0.0]), np.array([[1.0, np.inf]]), np.zeros((1, 2)), np.ones(1)
        ),
        crowd_state(
            np.zeros(3), 0.0, np.array([3.0, 0.0]), np.ones((1, 2)), np.zeros((1, 2)), np.array([np.nan])
        ),
    ):
        d = core.decide(bad, scan, NOW_NS, NOW_NS)
        assert (d.v_mps, d.w_radps, d.reason, d.action_index) == (0.0, 0.0, "invalid_input", -1)
