"""The detector node's pose uncertainty (the static-map tolerance margin it passes to the detector)."""

from __future__ import annotations

import math

import numpy as np

from mesa_deploy.bus.messages import PoseWithCovarianceStamped
from mesa_deploy.nodes.detector import position_std


def pose_with(cov_xy: np.ndarray) -> PoseWithCovarianceStamped:
    cov = np.zeros((6, 6))
    cov[:2, :2] = cov_xy
    cov[5, 5] = 0.3  # yaw variance: not a position std
    return PoseWithCovarianceStamped(covariance=cov.reshape(36))


def test_position_std_is_the_largest_axis_of_the_xy_covariance():
    assert math.isclose(position_std(pose_with(np.diag([0.04**2, 0.01**2]))), 0.04)
    # rotated ellipse: eigenvalues 0.05² and 0.02² whatever the orientation
    c, s = math.cos(0.7), math.sin(0.7)
    rot = np.array([[c, -s], [s, c]])
    assert math.isclose(position_std(pose_with(rot @ np.diag([0.05**2, 0.02**2]) @ rot.T)), 0.05)


def test_position_std_of_a_missing_or_broken_covariance_is_zero():
    assert position_std(PoseWithCovarianceStamped()) == 0.0
    assert position_std(pose_with(np.full((2, 2), np.nan))) == 0.0
    assert position_std(PoseWithCovarianceStamped(covariance=np.zeros(9))) == 0.0
