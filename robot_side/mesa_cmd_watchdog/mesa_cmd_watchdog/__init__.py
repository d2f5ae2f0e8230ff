"""mesa_cmd_watchdog: a robot-side cmd_vel relay that stops a TurtleBot3 when its commands go quiet.

The pure rule is :mod:`mesa_cmd_watchdog.core` (no ROS imports); :mod:`mesa_cmd_watchdog.node` is the
rclpy node. Depends on nothing from mesa-deploy, so it installs on the robot alone.
"""

__version__ = "0.1.0"
