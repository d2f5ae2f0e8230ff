"""Synthetic maps shared by the nav tests and the node tests (importable: tests/nav is on the pythonpath)."""

from __future__ import annotations

from mesa_deploy.nav.map_file import OccupancyMap
from mesa_deploy.nav.raycast import synthetic_room


def make_room() -> OccupancyMap:
    """4 m x 10 m room with asymmetric features (:func:`mesa_deploy.nav.raycast.synthetic_room`)."""
    return synthetic_room("room")
