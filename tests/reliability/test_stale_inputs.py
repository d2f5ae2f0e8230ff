"""A joined input set that reaches the policy late (delayed pipeline) stops the robot.

The policy node's safety filter measures the age of the set against the newest stamp the node has,
its odometry (which comes straight from the robot), not against the set's own stamp. Real policy
``setup()`` on the stand-in session of test_fuzz_node_inputs.py; ``straight-line`` policy.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np

from mesa_deploy.bus import messages as M
from mesa_deploy.nodes import policy

_spec = importlib.util.spec_from_file_location(
    "_fuzz_inputs", Path(__file__).with_name("test_fuzz_node_inputs.py")
)
_fuzz = importlib.util.module_from_spec(_spec)  # type: ignore[arg-type]
_spec.loader.exec_module(_fuzz)  # type: ignore[union-attr]
S = 1_000_000_000


def _set(stamp: int) -> dict[str, bytes]:
    pose = M.Pose.from_xy_yaw(3.0, 0.0, 0.0)
    scan = M.LaserScan(stamp_ns=stamp, angle_min_rad=0.0, angle_max_rad=359 * 2 * np.pi / 360,
                       angle_increment_rad=2 * np.pi / 360, range_min_m=0.12, range_max_m=3.5,
                       ranges_m=np.full(360, 3.0, np.float32))  # fmt: skip
    return {
        "amcl_pose": M.encode(M.PoseWithCovarianceStamped(stamp_ns=stamp, pose=pose)),
        "humans": M.encode(M.TrackedHumans(stamp, "map", [], np.zeros((0, 2)), np.zeros((0, 2)), [])),
        "subgoal": M.encode(M.PointStamped(stamp_ns=stamp, point_m=M.Vec3(5.0, 0.0, 0.0))),
        "scan": M.encode(scan),
    }


def _last_cmd(session) -> M.CmdVel:
    payload = [p for k, p in session.published if k == "cmd_vel"][-1]
    return M.decode(M.CmdVel, payload)


def test_a_set_older_than_the_input_timeout_stops_the_robot():
    ctx, session = _fuzz.node_context(
        policy, "policy", ["--checkpoint", "straight-line", "--warm-humans", "0"]
    )
    for stamp, odom_s, moving in ((10 * S, 10.0, True), (11 * S, 11.7, False), (12 * S, 12.3, True)):
        session.deliver(
            "odom", M.encode(M.Odometry(stamp_ns=int(odom_s * S), pose=M.Pose.from_xy_yaw(3.0, 0.0, 0.0)))
        )
        for topic, payload in _set(stamp).items():
            session.deliver(topic, payload)
        cmd = _last_cmd(session)
        assert (abs(cmd.v_mps) > 0.01) == moving, (stamp, odom_s, cmd)
    assert ctx.health.values.get("safety/stale_input") == 1
