# SAC hyperparameters for the SvDP envs, in rl-baselines3-zoo's schema: one complete entry per
# env id (`default` for any other id), sharing their common part through the `&common` anchor.
#   python train.py                                                  # the default job (SAC)
#   python -m rl_zoo3.train --algo sac --env svdp_gym/SvDP-Positive-v0 \
#       --conf-file agents/hyperparams/sac.yaml --gym-packages svdp_gym
# train.py's own settings (periodic evaluation on the validation suite, checkpoints, the test
# report) are in project.yaml, which the zoo does not read. docs/agents.md explains each choice
# and the experiments behind it.
#
# The default job: plain SAC on the whole observation, deciding every 10 ms.
# - env_kwargs: domain randomisation. Every episode draws a new reference (trajectory: random,
#   svdp_gym.task.references), new plant parameters (randomize) and noisy position sensing with the
#   SA2 velocity estimate (sensor_noise), so that the agent learns the distribution, not one
#   trajectory. action_repeat 10: the env holds the agent's action for 10 control periods.
#   reward: velocity_error_scale_m_s 0.03 (env default 0.1 m/s) so that the conservative set's
#   8-50 mm/s errors cost 7-100 % of the tracking term instead of 1-25 %; the other terms are the
#   env's (position, throttled energy, action rate: without them the agent throttled 677-893 J
#   on the validation sample and lost the position by 69 mm, docs/agents.md, "Reward weights").
# - The agent commands servo and valve itself: no residual, no observation subset. On the
#   positive validation suite 30k steps of this entry reached 0.259 / 0.186 (seeds 0 / 1) of the
#   conservative set's rms velocity error, the high-performance set 0.377 and the residual PPO
#   feed-forward (ppo.yaml) 0.33-0.41 after 80-100k steps; on the negative id it holds the 25 bar
#   limit, which the residual agents leave to the conservative pressure loop (docs/agents.md,
#   "Plain SAC").
common: &common
  n_timesteps: 30000
  policy: MlpPolicy
  n_envs: 1
  normalize: false
  frame_stack: null
  callback: null
  env_kwargs:
    trajectory: random
    randomize: true
    sensor_noise: true
    action_repeat: 10
    reward:
      velocity_error_scale_m_s: 0.03
  policy_kwargs: "dict(net_arch=[64, 64])"
  learning_rate: 0.0003
  buffer_size: 100000
  learning_starts: 500
  batch_size: 128
  gamma: 0.9                               # ~100 ms horizon at 10 ms per step: the servo answers in ~20 ms
  tau: 0.005
  train_freq: 2
  gradient_steps: 1
  ent_coef: auto

default: *common
svdp_gym/SvDP-Positive-v0: *common
# Negative and full: 60k steps. At 30k the validation sample stood at 0.527 / 2.83 (negative,
# seeds 0 / 1) and 2.07 / 0.90 / 2.30 (full, seeds 0-2): most of these runs drop below the
# conservative set only between 20k and 45k steps; at 60k the best-model ratios were
# 0.340 / 0.980 / 0.350 and 0.469 / 0.757 / 2.19.
# Negative: a pressure penalty of 0.25 per bar above 25 bar (env default 0.05). At 0.05 two seeds
# in three went above 25 bar for 0.8-2.7 s on the validation sample once they tracked well, so
# the checkpoint rule (within the better baseline's time above 25 bar) kept their 15k-step
# models (5.57, 6.01 of the conservative error); at 0.25 the three seeds' best checkpoints
# within the limit are 0.356 / 0.533 / 0.809 (seed 0 at 0.05: 0.315). docs/agents.md, "Pressure weight".
svdp_gym/SvDP-Negative-v0:
  <<: *common
  n_timesteps: 60000
  env_kwargs:
    trajectory: random
    randomize: true
    sensor_noise: true
    action_repeat: 10
    reward:
      velocity_error_scale_m_s: 0.03
      pressure_weight_per_bar: 0.25
# Full: the same pressure weight; validation-sample best checkpoints, seeds 0 / 1: 5.088 / 3.690
# at 0.05, 3.338 / 0.815 at 0.25 (docs/agents.md, "Pressure weight").
svdp_gym/SvDP-Full-v0:
  <<: *common
  n_timesteps: 60000
  env_kwargs:
    trajectory: random
    randomize: true
    sensor_noise: true
    action_repeat: 10
    reward:
      velocity_error_scale_m_s: 0.03
      pressure_weight_per_bar: 0.25
