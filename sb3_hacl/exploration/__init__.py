"""
Exploration baselines for sparse-reward navigation, each usable with any SB3 algorithm it fits:

- :class:`VecCountBonus` (:func:`make_count_bonus_env`): ``beta / sqrt(n(cell))`` over cells of
  the agent's position, counts shared by every env of the run (any algorithm);
- :class:`RNDCallback`: random network distillation for on-policy algorithms (PPO, A2C,
  RecurrentPPO), on vectors and on Atari frames;
- :class:`GoalPositionEnv`: a task with a goal position as a goal env, for SB3's
  ``HerReplayBuffer`` (DQN, SAC, ...), flat, without a hierarchy.

They are the benchmark's baselines (``sb3-hacl bench``, docs/baselines.md), built to be as strong
as their published recipes, not strawmen.
"""

from sb3_hacl.exploration.count import VecCountBonus, make_count_bonus_env, position_cell
from sb3_hacl.exploration.her import GoalPositionEnv, task_goal_position
from sb3_hacl.exploration.rnd import ObservationFeatures, RNDCallback, RNDNetworks

__all__ = [
    "GoalPositionEnv",
    "ObservationFeatures",
    "RNDCallback",
    "RNDNetworks",
    "VecCountBonus",
    "make_count_bonus_env",
    "position_cell",
    "task_goal_position",
]
