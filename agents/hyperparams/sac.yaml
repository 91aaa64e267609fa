# SAC hyperparameters for the SvDP envs, in rl-baselines3-zoo's schema: one complete entry per
# env id (`default` for any other id), sharing their common part through the `&common` anchor.
#   python train.py --algo sac
#   python -m rl_zoo3.train --algo sac --env svdp_gym/SvDP-Positive-v0 \
#       --conf-file agents/hyperparams/sac.yaml --gym-packages svdp_gym
# train.py's own settings (periodic evaluation on the validation suite, checkpoints, the test
# report) are in project.yaml, which the zoo does not read.
#
# The setup of the default job (ppo.yaml: residual feed-forward on the conservative set, the
# agent seeing the reference only, domain randomisation; the comments there say why) with SAC.
# Not the default: 10k steps of this entry reached 0.92 of the conservative set's rms velocity
# error on the positive validation cases (2.53 with gamma 0.8, lr 1e-3 and one gradient step
# per agent step), where PPO with gSDE reached 0.41-0.71 in 60k steps of about the same wall
# time (docs/agents.md, "Choosing the default").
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
    reward:
      velocity_error_scale_m_s: 0.03
  env_wrapper:
    - agents.residual.ResidualWrapper:
        baseline: conservative
        residual_scale: [1.0, 0.0]
        action_repeat: 10
    - agents.residual.ObservationSubset:
        keys: [reference_position, reference_velocity, reference_acceleration, reference_velocity_preview_10ms,
               reference_velocity_preview_25ms, reference_velocity_preview_50ms, reference_velocity_preview_100ms]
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
svdp_gym/SvDP-Negative-v0: *common
svdp_gym/SvDP-Full-v0: *common
