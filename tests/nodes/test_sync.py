"""StampJoin / AnswerCache: the exact-stamp join every node uses, and lockstep retry replays."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mesa_deploy.nodes.sync import AnswerCache, StampClock, StampedInputs, StampJoin


def test_join_fires_once_when_all_inputs_have_the_stamp():
    j = StampJoin(("a", "b", "c"))
    assert j.add("a", 10, "a10") is None
    assert j.add("b", 10, "b10") is None
    assert j.add("c", 10, "c10") == {"a": "a10", "b": "b10", "c": "c10"}
    # a late duplicate of a completed stamp never fires again
    assert j.add("a", 10, "again") is None
    assert j.late == 1 and j.completed == 1


def test_join_skips_incomplete_older_stamps():
    j = StampJoin(("a", "b"))
    j.add("a", 1, "a1")  # b1 is lost
    j.add("a", 2, "a2")
    assert j.add("b", 2, "b2") == {"a": "a2", "b": "b2"}
    assert j.add("b", 1, "b1") is None  # older than the last completed stamp


def test_join_rejects_unknown_input_and_empty_inputs():
    with pytest.raises(KeyError, match="unknown input 'x'"):
        StampJoin(("a",)).add("x", 0, None)
    with pytest.raises(ValueError):
        StampJoin(())


@settings(max_examples=60, deadline=None)
@given(st.permutations([(n, s) for n in ("scan", "pose", "humans") for s in range(5)]))
def test_join_result_does_not_depend_on_arrival_order_within_a_stamp(order):
    """Messages of one stamp arrive in any order: the join always yields that stamp's messages."""
    j = StampJoin(("scan", "pose", "humans"))
    fired = []
    for name, stamp in sorted(order, key=lambda x: x[1]):  # stamps in time order, names shuffled
        out = j.add(name, stamp, f"{name}{stamp}")
        if out is not None:
            assert out == {n: f"{n}{stamp}" for n in ("scan", "pose", "humans")}
            fired.append(stamp)
    assert fired == [0, 1, 2, 3, 4]


def test_answer_cache_replays_the_last_answer_only_for_its_stamp():
    sent = []
    c = AnswerCache()
    assert c.check(5) == "new"
    c.remember(5, [(sent.append, b"x"), (sent.append, b"y")])
    assert c.check(5) == "repeat"
    c.replay()
    assert sent == [b"x", b"y"] and c.replays == 1
    assert c.check(4) == "old"
    assert c.check(6) == "new"
    c.reset()
    assert c.check(5) == "new"


def test_stamped_inputs_drop_a_sample_older_than_its_topics_freshest():
    """A delayed/reordered sample (stamp below the freshest of its topic) is dropped and counted, never
    joined; a repeated stamp replays only on a replay_on topic."""
    g = StampedInputs(("scan", "odom"), replay_on=("scan",))
    assert g.offer("scan", 20, "s20") == "wait"
    assert g.offer("scan", 10, "s10") == "late"  # arrived after scan 20: old data
    assert g.offer("odom", 10, "o10") == "wait"  # odom's own freshest is 10: kept, but 10 never completes
    assert g.offer("odom", 20, "o20") == {"scan": "s20", "odom": "o20"}
    sent = []
    g.remember(20, [(sent.append, b"a")])
    assert g.offer("odom", 20, "o20") == "old"  # a repeat on a topic that does not replay
    assert g.offer("scan", 20, "s20") == "replay"
    g.replay()
    assert sent == [b"a"]
    assert g.counters() == {"replays": 1, "late/scan": 1, "late/odom": 0}
    g.reset()
    assert g.offer("scan", 15, "s15") == "late"  # a reset forgets the answer, not the freshness


@settings(max_examples=60, deadline=None)
@given(st.permutations(range(12)))
def test_stamped_inputs_use_only_samples_newer_than_every_earlier_one(order):
    """Property: whatever the arrival order, a set is handled only for a stamp above every stamp that came
    before it, and every sample is counted as used or late."""
    g = StampedInputs(("scan",))
    used, seen = [], []
    for s in order:
        out = g.offer("scan", s, s)
        if isinstance(out, dict):
            assert all(s > p for p in seen)
            used.append(s)
            g.remember(s, [])
        seen.append(s)
    assert len(used) + g.late["scan"] == len(order)
    assert used == sorted(used)


def test_stamp_clock_ages_a_sample_by_its_own_stamp():
    """data: anchored on the least-delayed sample of the window; a sample delayed 0.3 s more than that one
    is 0.3 s old on arrival. wall: the wall clock."""
    c = StampClock("data", window_s=2.0)
    assert c.now_ns(0) is None and c.age_s(0, 0) == 0.0
    c.observe(stamp_ns=1_000_000_000, arrival_ns=5_000_000_000)  # stamp clock = local - 4 s (this sample)
    c.observe(stamp_ns=1_050_000_000, arrival_ns=5_150_000_000)  # 0.1 s later than that: not the anchor
    assert c.now_ns(5_150_000_000) == 1_150_000_000
    assert abs(c.age_s(850_000_000, 5_150_000_000) - 0.3) < 1e-9
    # the anchor leaves the window: the newer, slower offset anchors the clock
    assert c.now_ns(7_100_000_000) == 7_100_000_000 - 4_100_000_000
    w = StampClock("wall")
    import time

    assert abs(w.age_s(time.time_ns() - 200_000_000) - 0.2) < 0.05
    with pytest.raises(ValueError):
        StampClock("gps")
