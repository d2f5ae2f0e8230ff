"""Episode metrics against ground truth: closed-form cases."""

from __future__ import annotations

import math

import numpy as np

from mesa_deploy.evaluate.stack_metrics import (
    EpisodeMeter,
    MeterScene,
    MetricsConfig,
    contact_mover,
    footprint_gap,
    format_row,
    format_total,
    match_detections,
)
from mesa_deploy.nav.map_file import OccupancyMap


def test_path_length_and_localisation_error_closed_form():
    m = EpisodeMeter()
    for k in range(5):  # 3-4-5 steps: 5 m each
        m.truth_pose(k, np.array([3.0 * k, 4.0 * k, 0.0]))
        m.estimate_pose(k, np.array([3.0 * k + 0.3, 4.0 * k - 0.4, 0.1]))  # 0.5 m, 0.1 rad off
    m.estimate_pose(99, np.zeros(3))  # no truth at that stamp: ignored
    r = m.finish(0, 7, "success", 12.5, 0, 0)
    assert math.isclose(r.path_length_m, 20.0)
    assert math.isclose(r.loc_error_mean_m, 0.5) and math.isclose(r.loc_error_max_m, 0.5)
    assert math.isclose(r.yaw_error_mean_rad, 0.1)
    assert r.success and r.outcome == "success" and r.seed == 7


def test_reaching_the_goal_after_a_contact_is_not_a_success():
    r = EpisodeMeter().finish(0, 0, "success", 10.0, 2, 0)
    assert r.reached_goal and not r.success and r.outcome == "collision"


def test_match_detections_counts_tp_fp_fn_within_range():
    robot = np.zeros(2)
    truth = np.array([[1.0, 0.0], [2.0, 0.0], [10.0, 0.0]])  # the last one is out of range
    tracks = np.array([[1.1, 0.0], [0.0, 3.0], [9.0, 0.0]])  # one match, one false, one out of range
    assert match_detections(tracks, truth, robot, 4.0, 0.5) == (1, 1, 1)
    assert match_detections(np.zeros((0, 2)), truth, robot, 4.0, 0.5) == (0, 0, 2)
    # one-to-one: two tracks on one human give one TP and one FP
    assert match_detections(np.array([[1.0, 0.0], [1.05, 0.0]]), truth[:1], robot, 4.0, 0.5) == (1, 1, 0)


def test_detection_precision_recall_from_topics():
    m = EpisodeMeter()
    m.truth_pose(1, np.zeros(3))
    m.truth_humans(1, np.array([[1.0, 0.0], [0.0, 2.0]]), np.zeros((2, 2)), np.full(2, 0.25))
    m.tracked_humans(1, np.array([[1.2, 0.1]]))
    r = m.finish(0, 0, "timeout", 1.0, 0, 0)
    assert (r.det_tp, r.det_fp, r.det_fn) == (1, 0, 1)
    assert r.precision == 1.0 and r.recall == 0.5


def test_warning_zone_intrusion_steps_and_events():
    """A standing human's zone is a full circle of radius r + k·0 = r: only overlap counts (k_step·0)."""
    cfg = MetricsConfig(robot_radius_m=0.1)
    m = EpisodeMeter(cfg)
    human = np.array([[0.0, 0.0]])
    # distances from the human centre: inside, inside, outside, inside  → 3 steps, 2 entries
    for k, x in enumerate([0.3, 0.32, 2.0, 0.3]):
        m.truth_pose(k, np.array([x, 0.0, 0.0]))
        m.truth_humans(k, human, np.zeros((1, 2)), np.array([0.25]))
    r = m.finish(0, 0, "success", 1.0, 0, 0)
    assert r.wz_intrusion_steps == 3 and r.wz_intrusion_events == 2
    # the gap is to the burger's box, not the warning-zone disc: its rear face is 0.102 m behind the centre
    assert math.isclose(r.min_gap_m, 0.3 - 0.102 - 0.25)


def test_summary_formatting_mentions_every_metric():
    r = EpisodeMeter().finish(0, 0, "success", 40.05, 0, 0)
    assert "success" in format_row(r)
    text = format_total([r])
    for word in (
        "success 1/1",
        "collisions 0",
        "path length",
        "localisation error",
        "precision",
        "recall",
        "warning-zone intrusions",
    ):
        assert word in text
    assert format_total([]) == "no episode finished"


def _episode_feed(seed: int) -> list[tuple[str, int, tuple]]:
    """A random episode's messages as (kind, stamp, args): truth at every stamp, estimates at most."""
    rng = np.random.default_rng(seed)
    feed = []
    for k in range(40):
        s = 1_000 + 100 * k
        robot = np.array([0.1 * k, 0.02 * k, 0.01 * k])
        humans = rng.uniform(-2, 4, (3, 2))
        feed.append(("truth_pose", s, (robot,)))
        feed.append(("truth_humans", s, (humans, rng.normal(0, 0.5, (3, 2)), np.full(3, 0.25))))
        if rng.random() < 0.9:
            feed.append(("estimate_pose", s, (robot + rng.normal(0, 0.05, 3),)))
        if rng.random() < 0.9:
            feed.append(("tracked_humans", s, (humans[rng.random(3) < 0.8] + rng.normal(0, 0.1, (1, 2)),)))
    return feed


def test_the_score_does_not_depend_on_the_arrival_order():
    """The launcher gets truth (from the sim) and estimates (from other nodes) over different links, so
    an estimate may arrive before its truth: any order of the same messages gives the same result."""
    feed = _episode_feed(3)
    results = []
    for order in range(4):
        m = EpisodeMeter()
        items = list(feed)
        if order:
            np.random.default_rng(order).shuffle(items)
        for kind, stamp, args in items:
            getattr(m, kind)(stamp, *args)
        results.append(m.finish(0, 0, "success", 4.0, 0, 0))
    assert all(r == results[0] for r in results[1:])
    r = results[0]
    assert r.steps == 40 and r.det_tp > 0 and r.loc_error_mean_m > 0 and r.path_length_m > 0


def test_a_window_scores_only_its_stamps_and_discard_frees_them():
    m = EpisodeMeter()
    for kind, stamp, args in _episode_feed(4):
        getattr(m, kind)(stamp, *args)
        getattr(m, kind)(stamp + 100_000, *args)  # a second episode later on the same stamps + offset
    first = m.finish(0, 0, "success", 4.0, 0, 0, window=(1_000, 4_900))
    second = m.finish(1, 0, "success", 4.0, 0, 0, window=(101_000, 104_900))
    assert first.steps == second.steps == 40
    assert first.det_tp == second.det_tp and math.isclose(first.path_length_m, second.path_length_m)
    assert m.has_estimates(104_800) and not m.has_estimates(104_901)
    m.discard_through(4_900)
    assert m.finish(0, 0, "success", 4.0, 0, 0, window=(1_000, 4_900)).steps == 0
    assert m.finish(1, 0, "success", 4.0, 0, 0, window=(101_000, 104_900)) == second


def test_footprint_gap_closed_form_on_the_burger_box_and_wheels():
    r = np.array([0.2])
    pose = np.zeros(3)
    assert math.isclose(footprint_gap(pose, [[1.0, 0.0]], r)[0], 1.0 - 0.038 - 0.2)  # ahead: front face
    assert math.isclose(footprint_gap(pose, [[-1.0, 0.0]], r)[0], 1.0 - 0.102 - 0.2)  # behind: rear face
    assert math.isclose(footprint_gap(pose, [[0.0, 1.0]], r)[0], 1.0 - 0.113 - 0.2)  # beside: the wheel
    corner = np.array([-0.102, 0.070])  # rear corner, 0.1237 m from the centre (the 0.105 m disc misses it)
    u = corner / np.linalg.norm(corner)
    h = corner + 0.5 * u
    assert math.isclose(footprint_gap(pose, [h], r)[0], 0.5 - 0.2)
    assert footprint_gap(pose, [u * (0.105 + 0.2 + 0.01)], r)[0] < 0  # the disc would say 1 cm apart
    # the pose turns the box: the same human in front of a robot facing away meets the rear face
    assert math.isclose(footprint_gap(np.array([0.0, 0.0, math.pi]), [[1.0, 0.0]], r)[0], 1.0 - 0.102 - 0.2)
    assert math.isclose(footprint_gap(np.array([2.0, 1.0, 0.0]), [[3.0, 1.0]], r)[0], 1.0 - 0.038 - 0.2)


def test_contacts_say_who_moved_into_whom():
    assert contact_mover(np.array([0.2, 0.0]), np.zeros(2), np.zeros(2), np.array([0.4, 0.0]))[0] == "robot"
    who, v_r, v_h = contact_mover(np.zeros(2), np.array([0.0, -0.8]), np.zeros(2), np.array([0.0, 0.4]))
    assert who == "human" and v_r == 0.0 and math.isclose(v_h, 0.8)
    # a standing robot is walked into from behind: one contact, the human's
    m = EpisodeMeter()
    for k in range(12):
        t = 0.1 * k
        m.truth_pose(round(t * 1e9), np.array([0.0, 0.0, 0.0]))
        m.truth_humans(
            round(t * 1e9), np.array([[-0.8 + 0.6 * t, 0.0]]), np.array([[0.6, 0.0]]), np.array([0.25])
        )
    r = m.finish(0, 0, "success", 0.8, 1, 0)
    assert (r.contacts_robot, r.contacts_human) == (0, 1) and r.min_gap_m < 0
    assert math.isclose(r.contact_speeds[0][1], 0.6)
    assert "robot moved into the human 0, human into the robot 1" in format_total([r])


def test_recall_over_visible_humans_leaves_out_a_human_behind_a_wall():
    d = np.zeros((100, 100), np.int8)  # 5 m x 5 m, a wall across x = 2.0-2.1 m
    d[:, 40:42] = 100
    scene = MeterScene(
        OccupancyMap(data=d, resolution_m=0.05, source="wall"),
        np.radians(np.arange(360.0)),
        5.6,
        (0.0, 0.0, 0.0),
    )
    m = EpisodeMeter(scene=scene)
    m.truth_pose(1, np.array([1.0, 2.5, 0.0]))
    humans = np.array([[1.0, 1.5], [3.0, 2.5]])  # one in the open, one behind the wall
    m.truth_humans(1, humans, np.zeros((2, 2)), np.full(2, 0.25))
    m.tracked_humans(1, np.array([[1.05, 1.5], [3.0, 2.55]]))  # a coasting track on the hidden one: no FP
    r = m.finish(0, 0, "success", 0.1, 0, 0)
    assert (r.det_tp, r.det_fn) == (1, 0) and r.recall == 1.0
    assert (r.det_tp_all, r.det_fn_all, r.det_fp) == (2, 0, 0) and r.precision == 1.0
    m.tracked_humans(1, np.array([[1.05, 1.5]]))
    r = m.finish(0, 0, "success", 0.1, 0, 0)
    assert r.recall == 1.0 and r.recall_all == 0.5
    m.tracked_humans(1, np.zeros((0, 2)))
    r = m.finish(0, 0, "success", 0.1, 0, 0)
    assert r.recall == 0.0 and r.det_fn == 1 and r.det_fn_all == 2
