"""The sim node's command log: latencies matched by count (lockstep) and by scan window (realtime)."""

from __future__ import annotations

import pytest

from mesa_deploy.nodes.sim import CommandLog


def _log(arrivals: list[float]) -> CommandLog:
    log = CommandLog()
    for t in arrivals:
        log.add(0.1, 0.0)
        log._arrival[-1] = t  # the arrival times of this hand-built sequence
    return log


def test_count_matching_pairs_the_ith_command_with_the_ith_scan():
    log = _log([0.006, 0.107, 0.208])
    assert log.latencies([0.0, 0.1, 0.2, 0.3], first=1) == pytest.approx([0.007, 0.008])


def test_window_matching_survives_a_lost_scan_and_a_skipped_answer():
    # scans every 100 ms; scan 2's answer never came (lost scan or skipped step), scan 3's did
    pubs = [0.0, 0.1, 0.2, 0.3]
    log = _log([0.005, 0.109, 0.306])
    lat, unanswered = log.window_latencies(pubs, first=0)
    assert lat == pytest.approx([0.005, 0.009, 0.006]) and unanswered == 1
    # counting would have paired scan 2 with scan 3's command (106 ms) and left scan 3 without one
    assert log.latencies(pubs, first=0)[2] == pytest.approx(0.106)
    # only the first command in a window counts (a duplicate answer is not a second latency)
    log2 = _log([0.004, 0.006, 0.104])
    assert log2.window_latencies([0.0, 0.1], first=0) == (pytest.approx([0.004, 0.004]), 0)
    # from `first` on; the last scan's window is open
    assert log.window_latencies(pubs, first=3) == (pytest.approx([0.006]), 0)
    assert CommandLog().window_latencies(pubs, first=0) == ([], 4)
