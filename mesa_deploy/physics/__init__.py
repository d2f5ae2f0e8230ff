"""The pybullet world standing in for a TurtleBot3: robot, 2D LiDAR, wheel odometry, walls, humans.

:class:`~mesa_deploy.physics.world.PhysicsWorld` loads a scenario file ``sim/<map>.yaml``
(:mod:`.scenario`), builds walls from the map (:mod:`.walls`), drives the TurtleBot3 URDF through its wheel
motors (:mod:`.robot`), casts the LiDAR (:mod:`.lidar`), integrates odometry with errors (:mod:`.odometry`)
and moves ORCA human flows (:mod:`.humans`). Only :mod:`.bullet` imports pybullet. See ``docs/physics.md``.
"""

__all__ = [
    "bullet",
    "humans",
    "lidar",
    "odometry",
    "placement",
    "robot",
    "scenario",
    "types",
    "walls",
    "world",
]
