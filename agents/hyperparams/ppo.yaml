# PPO hyperparameters for the SvDP envs (rl-baselines3-zoo style: `default` + per-id overrides).
# Smoke-tested only: the shipped agents and the default job use TD3 (td3.yaml).
# Residual RL on the high-performance set: the agent adds scale * action to the baseline's action
# (servo, valve); the baseline runs every 1 ms, the agent every action_repeat ms.
# The policy's action head starts at ~0 (SB3 orthogonal init, gain 0.01), so the agent starts
# at the baseline; log_std_init = -1 keeps the exploration at ~0.37 * scale.
default:
  n_timesteps: 400000
  n_envs: 4
  env_kwargs:
    action_repeat: 5                       # agent step 5 ms
    reward:
      velocity_error_scale_m_s: 0.01       # sharper than the env's 0.1 m/s (see td3.yaml)
  residual: high_performance
  residual_scale: [0.1, 0.1]               # 0.1 of the servo speed limit, 0.1 of the valve range
  policy: MlpPolicy
  n_steps: 1024
  batch_size: 256
  n_epochs: 10
  learning_rate: 3.0e-4
  gamma: 0.98                              # ~250 ms horizon at 5 ms per step
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -1.0
  eval_freq: 40000
  eval_episodes: 1
  checkpoint_freq: 100000

svdp_gym/SvDP-Positive-v0: {}
svdp_gym/SvDP-Negative-v0: {}
svdp_gym/SvDP-Full-v0:
  residual: blended
