"""The localization node's diagnostics carry the filter's recovery counters (the keys a user reads in
``diagnostics`` to see why the estimate held still in a crowd)."""

from __future__ import annotations

import numpy as np

from mesa_deploy.nav.amcl import ParticleFilter
from mesa_deploy.nav.localizer import Localizer
from mesa_deploy.nav.map_file import OccupancyMap


def test_health_values_report_the_filters_coasting_and_track_resets() -> None:
    data = np.zeros((40, 40), dtype=np.int8)
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = 100
    pf = ParticleFilter(OccupancyMap(data, 0.1, (0.0, 0.0, 0.0)), seed=0)
    loc = Localizer(pf)
    values = loc.health_values()
    assert values["coasted"] == 0 and values["track_resets"] == 0
    pf.n_coasted, pf.recovery.n_track_resets = 7, 2
    values = loc.health_values()
    assert (values["coasted"], values["track_resets"]) == (7, 2)
    assert values["health"] == pf.health.value
