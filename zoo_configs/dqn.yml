# rl-zoo3 hyperparameters: HACL with DQN as the executor.
#   python -m rl_zoo3.train --algo dqn --env HACL/Maze15-v0 --gym-packages sb3_hacl -conf zoo_configs/ppo.yml
# The HACL settings live in the wrapper (a preset name, then any HACLConfig field); the callback
# reads them from the envs at training start. n_timesteps counts executor steps; the graph's
# random-walk seeding (seed_episodes) comes on top. See docs/zoo.md.

# The paper's tasks: the executor settings of `sb3-hacl train` (sb3_hacl.hacl.EXECUTOR_DEFAULTS).
HACL/StochasticChain-v0: &hacl-task
  env_wrapper:
    - sb3_hacl.zoo.HACLZooWrapper:
        config: chain            # our preset; chain-paper is Table B.4 as printed
  callback:
    - sb3_hacl.callbacks.HACLCallback:
        seed: 0
        save_path: auto          # hacl_agent.zip in the run folder, for `sb3-hacl evaluate`
  n_envs: 6
  n_timesteps: !!float 1e6
  policy: MlpPolicy              # the default observation layout is flat for these tasks
  learning_rate: !!float 5e-4    # a bare 5e-4 would be read as a string
  buffer_size: 100000
  learning_starts: 5000
  batch_size: 128
  train_freq: 4
  target_update_interval: 2000
  exploration_fraction: 0.2
  exploration_final_eps: 0.05
  policy_kwargs: "dict(net_arch=[64, 64])"

HACL/Maze15-v0:
  <<: *hacl-task
  env_wrapper:
    - sb3_hacl.zoo.HACLZooWrapper:
        config: maze15
  n_timesteps: !!float 2e6

HACL/Maze20-v0:
  <<: *hacl-task
  env_wrapper:
    - sb3_hacl.zoo.HACLZooWrapper:
        config: maze20
  n_timesteps: !!float 4e6

# MiniGrid on a fixed layout (sb3_hacl.envs.minigrid): FixedLayout resets to the layout of one seed,
# NavigationObservation gives the executor the agent's direction, what it carries and its 7x7 view
# (FlatObsWrapper leaves the direction out, and HACL did not learn FourRooms with it); positions
# are agent_pos plus a carried-object coordinate (detected). Preset minigrid-plan (measured with PPO only (docs/minigrid.md), not with DQN).
MiniGrid-FourRooms-v0:
  <<: *hacl-task
  env_wrapper:
    - sb3_hacl.envs.minigrid.FixedLayout:
        layout_seed: 0
    - sb3_hacl.envs.minigrid.NavigationObservation
    - sb3_hacl.zoo.HACLZooWrapper:
        config: minigrid-plan
  n_timesteps: !!float 2e6

# The registered fixed tasks (FourRooms from (1, 1) to (17, 17); MultiRoom's layout of seed 0)
# come wrapped already: only the HACL wrapper is added.
HACL/MiniGrid-FourRooms-v0: &hacl-minigrid
  <<: *hacl-task
  env_wrapper:
    - sb3_hacl.zoo.HACLZooWrapper:
        config: minigrid-plan
  n_timesteps: !!float 2e6

HACL/MiniGrid-MultiRoom-N6-S5-v0:
  <<: *hacl-minigrid

HACL/MiniGrid-MultiRoom-N4-S5-v1:
  <<: *hacl-minigrid

# Montezuma's Revenge with the paper's stack (docs/montezuma.md): HACLZooWrapper adds the key
# points (hacl/keypoint/...) and ends an episode at each lost life; MontezumaExecutorObservation
# paints the subgoal on the frame and scales it to 80x80 grey (Appendix B.3). v5: frame skip 4,
# sticky actions 0.25 by default (env_kwargs can set repeat_action_probability: 0.0).
# Image observations make the layout Dict: MultiInputPolicy runs NatureCNN beside the goal vectors.
# Table B.4: 10 envs, 1 HC-explore, executor step limit 300.
ALE/MontezumaRevenge-v5:
  env_wrapper:
    - sb3_hacl.zoo.HACLZooWrapper:
        config: montezuma        # montezuma-paper is Table B.4 as printed
    - sb3_hacl.envs.montezuma.MontezumaExecutorObservation
  callback:
    - sb3_hacl.callbacks.HACLCallback:
        seed: 0
        save_path: auto
  n_envs: 10
  n_timesteps: !!float 4e6
  policy: MultiInputPolicy
  # SB3 zoo's Atari DQN settings (the paper's executor rate 5e-6 was for its actor-critic);
  # Dict observations rule out optimize_memory_usage: 100k transitions take about 6 GB
  learning_rate: !!float 1e-4
  buffer_size: 100000
  learning_starts: 100000
  batch_size: 32
  train_freq: 4
  target_update_interval: 1000
  exploration_fraction: 0.1
  exploration_final_eps: 0.01
