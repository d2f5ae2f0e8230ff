"""The policy node's behaviour wiring without the bus: what it reads from /diagnostics and what a
transition publishes there; the planner's give-up reasons for planning failures."""

from __future__ import annotations

import numpy as np

from mesa_deploy.bus.messages import DiagnosticArray, DiagnosticStatus
from mesa_deploy.nav.planner import GoalOccupied, StartOccupied, Unreachable
from mesa_deploy.nodes.behavior_node import STATUS_NAME, BehaviorWiring, parse_people
from mesa_deploy.nodes.planner import plan_error_reason


def status(name: str, **values: str) -> DiagnosticArray:
    return DiagnosticArray(0, (DiagnosticStatus(0, name, "", "", tuple(values.items())),))


def test_transitions_go_out_on_diagnostics_with_the_replan_request_and_people():
    sent: list[DiagnosticArray] = []
    lines: list[str] = []
    w = BehaviorWiring(sent.append, lines.append, (-0.032, 0.0, 0.0))
    humans, radius = np.array([[0.9, 0.0]]), np.array([0.3])
    for k in range(400):  # the robot never moves, a person stands ahead, the filter stops every step
        out = w.step(k * 100_000_000, np.zeros(3), np.array([1.5, 0.0]), (0.22, 0.0), 0.0, "obstacle",
                     humans, radius, None)  # fmt: skip
        if out.replan:
            break
    tos = [dict(a.statuses[0].values)["to"] for a in sent]
    assert tos[0] == "WAIT" and tos[-1] == "REPLAN" and len(lines) == len(sent)
    v = dict(sent[-1].statuses[0].values)
    assert sent[-1].statuses[0].name == STATUS_NAME and v["replan"] == "clear"
    assert int(v["stamp_ns"]) == sent[-1].stamp_ns == k * 100_000_000
    xy, r = parse_people(v["people"])
    assert np.allclose(xy, humans) and np.allclose(r, radius)


def test_localisation_health_and_planner_errors_are_read_from_diagnostics():
    sent: list[DiagnosticArray] = []
    w = BehaviorWiring(sent.append, lambda s: None, (0.0, 0.0, 0.0))
    w.on_diagnostics(status("localization", health="LOST"))
    w.on_diagnostics(status("other", health="OK"))  # another node's values are not the localisation's
    out = None
    for k in range(210):
        out = w.step(k * 100_000_000, np.zeros(3), np.array([1.0, 0.0]), (0.2, 0.0), 0.2, "ok",
                     np.zeros((0, 2)), np.zeros(0), None)  # fmt: skip
    assert out.give_up.startswith("localisation lost")
    assert dict(sent[-1].statuses[0].values)["give_up"] == out.give_up
    assert sent[-1].statuses[0].level == DiagnosticStatus.ERROR
    w.reset("new goal")
    w.on_diagnostics(status("localization", health="OK"))
    w.on_diagnostics(status("planner", plan_error="no path to goal"))
    for k in range(60):
        out = w.step(k * 100_000_000, np.zeros(3), np.array([1.0, 0.0]), (0.2, 0.0), 0.2, "ok",
                     np.zeros((0, 2)), np.zeros(0), None)  # fmt: skip
    assert out.give_up == "no path to goal"


def test_planning_failures_have_give_up_reasons():
    assert plan_error_reason(GoalOccupied("x")) == "goal in an obstacle"
    assert plan_error_reason(Unreachable("x")) == "no path to goal"
    assert plan_error_reason(StartOccupied("x")) == "start in an obstacle"
