# PPO hyperparameters for the SvDP envs, in rl-baselines3-zoo's schema (see sac.yaml for the
# layout and the residual / observation / domain-randomisation choices, which are the same here).
#   python train.py --algo ppo
#   python -m rl_zoo3.train --algo ppo --env svdp_gym/SvDP-Positive-v0 \
#       --conf-file agents/hyperparams/ppo.yaml --gym-packages svdp_gym
# Smoke-tested only. The policy's action head starts at ~0 (SB3's orthogonal init, gain 0.01),
# so the agent starts at the conservative set; log_std_init -1 explores with ~0.37 of the scale.
common: &common
  n_timesteps: 100000
  policy: MlpPolicy
  n_envs: 2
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
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.0)"
  n_steps: 1024
  batch_size: 128
  n_epochs: 10
  learning_rate: 0.0003
  gamma: 0.9
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0

default: *common
svdp_gym/SvDP-Positive-v0: *common
svdp_gym/SvDP-Negative-v0: *common
svdp_gym/SvDP-Full-v0: *common
