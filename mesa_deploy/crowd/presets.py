"""Shared settings of the crowd world: the seed streams and the TurtleBot3 presets.

Seed streams: ``make_episode(scenario, seed)`` is a pure function of the seed, so keeping the seed ranges
of training, validation and test episodes disjoint keeps the episodes disjoint.

======================  ==========================================================================
stream                  seeds
======================  ==========================================================================
test (benchmark)        ``[TEST_SEED_BASE, VAL_SEED_BASE)`` = [0, 100 000)
validation              ``VAL_SEED_BASE + i`` for the i-th validation episode
training (run seed S)   IL ``TRAIN_SEED_BASE·(S+1) + i``, RL ``TRAIN_SEED_BASE·(S+1) + 500 000 + i``
======================  ==========================================================================

The presets put a TurtleBot3 burger into the crowd world (:func:`tb3_world`) and describe the corridor
crossings it is trained for (:func:`tb3_scenario`); the deployment stack's policy node uses the same world.
"""

from __future__ import annotations

from .scenarios import ScenarioConfig
from .world import RobotConfig, WorldConfig

__all__ = ["TEST_SEED_BASE", "TRAIN_SEED_BASE", "VAL_SEED_BASE", "tb3_scenario", "tb3_world"]

TEST_SEED_BASE = 0  # benchmark episodes use seeds [0, 100 000)
VAL_SEED_BASE = 100_000  # validation episodes use [100 000, 100 000 + val_episodes)
TRAIN_SEED_BASE = 1_000_000  # run seed S draws IL seeds from 1e6·(S+1) and RL seeds from 1e6·(S+1) + 5e5


def tb3_world() -> WorldConfig:
    """TurtleBot3 burger in the crowd world: unicycle, 0.22 m/s, 2.84 rad/s, robot radius 0.2 m (the burger's
    footprint circle is ≈ 0.105 m; 0.2 m adds a safety margin). Humans see the robot (as people in a real
    corridor do): a 0.22 m/s robot cannot escape humans walking at up to 0.8 m/s who ignore it."""
    return WorldConfig(
        robot=RobotConfig(
            radius_m=0.2, v_pref_mps=0.22, kinematics="unicycle", w_max_radps=2.84, visible=True
        )
    )


def tb3_scenario() -> ScenarioConfig:
    """Walking-speed groups for a 0.22 m/s robot: 8 m crossing (the paper's real run), 60 s limit, 0–10 humans
    per episode (deployment sees anything from an empty corridor to a crowd)."""
    return ScenarioConfig(
        name="grouped-10",
        n_humans_min=0,
        human_radius_m=(0.2, 0.35),
        human_speed_mps=(0.3, 0.8),
        time_limit_s=60.0,
        robot_start=(0.0, -4.0),
        robot_goal=(0.0, 4.0),
        robot_radius_m=0.2,
    )
