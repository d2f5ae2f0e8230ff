"""Synthetic maps shared by the nav tests and the node tests (importable: tests/nav is on the pythonpath)."""

from __future__ import annotations

import numpy as np

from mesa_deploy.nav.map_file import OccupancyMap


def make_room() -> OccupancyMap:
    """4 m x 10 m room at 5 cm with a few asymmetric features (walls 10 cm thick)."""
    d = np.zeros((80, 200), np.int8)
    d[:2, :] = d[-2:, :] = 100
    d[:, :2] = d[:, -2:] = 100
    d[0:20, 60:64] = 100
    d[50:80, 120:124] = 100
    d[30:36, 150:160] = 100
    return OccupancyMap(data=d, resolution_m=0.05, source="room")
