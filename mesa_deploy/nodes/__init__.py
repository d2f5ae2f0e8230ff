"""The deployment stack's nodes: one process each, wiring the pure packages to the zenoh bus.

``map``, ``sim``, ``localization``, ``detector``, ``planner``, ``policy``, ``recorder`` and ``live_view``
each run as ``python -m mesa_deploy.nodes.<name>``; :mod:`.stack` and :mod:`.supervisor` launch, watch and
restart them, and :mod:`.cli_sim` / :mod:`.cli_robot` are ``mesa-deploy sim`` / ``mesa-deploy robot``.
:mod:`.runtime` is what every node shares (flags, signals, health). See ``docs/architecture.md`` and
``docs/stack.md``.
"""

__all__ = [
    "behavior_node",
    "cli_robot",
    "cli_sim",
    "convert",
    "detector",
    "live_view",
    "localization",
    "lockstep",
    "map",
    "planner",
    "policy",
    "recorder",
    "robot_watch",
    "runtime",
    "scoring",
    "sim",
    "stack",
    "supervisor",
    "sync",
]
