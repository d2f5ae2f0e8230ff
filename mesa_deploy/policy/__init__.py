"""Robot policies for the crowd world: joint state, action spaces, value networks and the lookahead.

:mod:`.joint_state` turns a crowd state into the robot-centric joint state (paper eqs. 1-2);
:mod:`.networks` holds MeSA and the baselines' value networks (SARL, LSTM-RL, CADRL, CAM-RL);
:mod:`.lookahead` and :mod:`.value_policy` pick actions by one-step lookahead (eq. 4) or MeSA's policy head;
:mod:`.baselines` drives the robot by ORCA or social force; :mod:`.checkpoint` saves and validates weights;
:mod:`.gym_env` is the gymnasium adapter and :mod:`.cli` the ``mesa-deploy crowd`` command;
:mod:`.stack_policy` is the deployed decision (network + :mod:`mesa_deploy.nav.safety` filter) that the policy
node runs. Depends on :mod:`mesa_deploy.crowd` and :mod:`mesa_deploy.nav`. See ``docs/policies.md``.
"""

__all__ = [
    "actions",
    "baselines",
    "checkpoint",
    "cli",
    "gym_env",
    "joint_state",
    "lookahead",
    "networks",
    "stack_policy",
    "traced",
    "value_policy",
]
