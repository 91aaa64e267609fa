# SAC hyperparameters for the SvDP envs (`default` + per-id overrides).
# Residual RL on the high-performance set (see agents/residual.py and the notes in td3.yaml).
# Smoke-tested only: the shipped agents and the default job use TD3.
default:
  n_timesteps: 60000
  n_envs: 1
  env_kwargs:
    action_repeat: 5
    reward:
      velocity_error_scale_m_s: 0.01
  residual: high_performance
  residual_scale: [0.1, 0.1]
  policy: MlpPolicy
  learning_rate: 1.0e-3
  buffer_size: 200000
  learning_starts: 1000
  batch_size: 256
  gamma: 0.98
  tau: 0.005
  train_freq: 4
  gradient_steps: 2
  ent_coef: auto
  policy_kwargs:
    net_arch: [64, 64]
  eval_freq: 10000
  eval_episodes: 1
  checkpoint_freq: 20000

svdp_gym/SvDP-Positive-v0: {}
svdp_gym/SvDP-Negative-v0: {}
svdp_gym/SvDP-Full-v0:
  residual: blended
