"""Navigation algorithms of the deployment stack, pure numpy/numba (no bus, no simulator).

Maps (:mod:`.map_file`), localisation (:mod:`.amcl` with :mod:`.laser_model`, :mod:`.motion_model`,
:mod:`.global_loc`, :mod:`.scan_match`), human detection and tracking (:mod:`.detection`, :mod:`.tracking`),
global planning and sub-goals (:mod:`.costmap`, :mod:`.planner`, :mod:`.subgoal`), navigation behaviours
and the safety filter in front of ``cmd_vel`` (:mod:`.safety`). The nodes in :mod:`mesa_deploy.nodes` wire
these to the bus. See ``docs/navigation.md``.
"""

__all__ = [
    "amcl",
    "beam_model",
    "behavior",
    "costmap",
    "detection",
    "global_loc",
    "laser_model",
    "loc_health",
    "map_file",
    "mixture",
    "motion_model",
    "planner",
    "pose_input",
    "raycast",
    "resampling",
    "safety",
    "scan",
    "scan_match",
    "subgoal",
    "tracking",
    "visibility",
]
