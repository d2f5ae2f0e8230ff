"""Shared synthetic maps for the nav tests."""

from __future__ import annotations

import pytest
from nav_maps import make_room

from mesa_deploy.nav.map_file import OccupancyMap


@pytest.fixture(scope="session")
def room() -> OccupancyMap:
    return make_room()
