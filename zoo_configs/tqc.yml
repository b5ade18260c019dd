# rl-zoo3 hyperparameters: HACL with TQC (sb3-contrib) as the executor, on the continuous PointMaze tasks.
#   python -m rl_zoo3.train --algo tqc --env HACL/PointMaze15-v0 --gym-packages sb3_hacl -conf zoo_configs/tqc.yml
# The executor settings are sb3_hacl.hacl.EXECUTOR_DEFAULTS["tqc"]: small networks and 4 gradient
# steps per 4 vector steps, chosen for speed on a 2-core CPU (docs/pointmaze.md), not tuned for
# learning. The HACL settings live in the wrapper (preset "pointmaze", untuned). n_timesteps
# counts executor steps; the graph's random-walk seeding comes on top. See docs/zoo.md.

HACL/PointMaze15-v0: &hacl-pointmaze
  env_wrapper:
    - sb3_hacl.zoo.HACLZooWrapper:
        config: pointmaze
  callback:
    - sb3_hacl.callbacks.HACLCallback:
        seed: 0
        save_path: auto          # hacl_agent.zip in the run folder, for `sb3-hacl evaluate`
  n_envs: 6
  n_timesteps: !!float 5e5
  policy: MlpPolicy              # the executor sees the goal env's Dict flattened beside its subgoal
  learning_starts: 1000
  batch_size: 128
  train_freq: 4
  gradient_steps: 4
  policy_kwargs: "dict(net_arch=[64, 64])"

HACL/PointMazeMedium-v0:
  <<: *hacl-pointmaze
