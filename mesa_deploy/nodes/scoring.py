"""The launcher's episode scoring: the sim's truth and the pipeline's estimates from the bus, scored by
:class:`mesa_deploy.evaluate.stack_metrics.EpisodeMeter`.

:func:`scene_for_scenario` gives the meter the geometry of a sim scenario (its map and LiDAR beams).
"""

from __future__ import annotations

from ..evaluate.stack_metrics import MeterScene
from ..nav.map_file import load_map
from ..physics.lidar import lidar_profile
from ..physics.scenario import load_sim


def scene_for_scenario(scenario: str) -> MeterScene:
    """The :class:`MeterScene` of a sim scenario file (its map and its LiDAR profile)."""
    sim = load_sim(scenario)
    prof = lidar_profile(sim.physics.lidar, sim.source)
    return MeterScene(load_map(sim.map_path()), prof.angles(), prof.range_max_m)
