# SAC hyperparameters for the SvDP envs (rl-baselines3-zoo style: `default` + per-id overrides).
#
# Plain RL (no residual): the agent commands the servo and the valve itself from the
# observation. This is the configuration of the shipped `sac_SvDP-Positive-v0`,
# `sac_SvDP-Negative-v0` and `sac_SvDP-Full-v0` agents (100k agent steps of 5 ms, about 23
# minutes each on one core of the 2-core machine, which is why it is not the default job).
#
# reward: velocity_error_scale_m_s 0.05 instead of the env's 0.1 m/s (sharper near the
# optimum, still unsaturated for the errors of an untrained policy); the pressure weight is
# unchanged. Evaluation always reports the physical metrics on the env's own reward.
default:
  n_timesteps: 100000
  n_envs: 1
  env_kwargs:
    action_repeat: 5                       # agent step 5 ms
    reward:
      velocity_error_scale_m_s: 0.05
  residual: null
  residual_scale: [1.0, 1.0]
  policy: MlpPolicy
  learning_rate: 3.0e-4
  buffer_size: 300000
  learning_starts: 2000
  batch_size: 256
  gamma: 0.95                              # ~100 ms horizon at 5 ms per step
  tau: 0.005
  train_freq: 4
  gradient_steps: 4                        # one gradient step per agent step
  ent_coef: auto
  policy_kwargs:
    net_arch: [256, 256]
  eval_freq: 10000
  eval_episodes: 1
  checkpoint_freq: 50000

svdp_gym/SvDP-Positive-v0: {}
svdp_gym/SvDP-Negative-v0: {}
svdp_gym/SvDP-Full-v0: {}
