"""The 2D crowd world of the paper: humans, scenarios, reward and rendering, batched over episodes.

A :class:`~mesa_deploy.crowd.world.CrowdState` holds B episodes at once; :func:`~mesa_deploy.crowd.world.step`
advances them by one control period with ORCA or social-force humans, scores the robot with the paper's
multi-term reward (eqs. 5-9, :mod:`.reward`, :mod:`.warning_zone`) and reports collisions and timeouts.
:func:`~mesa_deploy.crowd.scenarios.make_episode` builds an episode from a scenario and a seed;
:mod:`.presets` holds the disjoint seed streams and the TurtleBot3 presets. The package knows nothing of
robot policies (they live in :mod:`mesa_deploy.policy`) and imports no transport or simulator. See
``docs/crowd.md`` and ``docs/reward.md``.
"""

__all__ = [
    "geometry",
    "orca",
    "orca_lp",
    "orca_planes",
    "presets",
    "render",
    "reward",
    "rollout",
    "scenarios",
    "social_force",
    "warning_zone",
    "world",
]
