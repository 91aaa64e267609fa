# TD3 hyperparameters for the SvDP envs (rl-baselines3-zoo style: `default` + per-id overrides).
#
# Residual RL (agents/residual.py): the agent's action, scaled per dimension (servo, valve) by
# residual_scale, is added to the action of a thesis baseline that runs every 1 ms; the agent
# decides every action_repeat ms. The actor starts near 0, so the agent starts at the baseline.
# The default rides on the high-performance set with a small residual (0.1 of the servo speed
# limit, 0.1 of the valve command range). On the conservative set the needed correction is a
# feed-forward of up to ~0.5 of the servo range: with residual_scale 0.3-0.8 short TD3/SAC/PPO
# runs (<= 60k steps) did not beat the conservative set itself (docs/agents.md, "Residual RL
# on the conservative set"), so it is not the default.
#
# reward: velocity_error_scale_m_s 0.01 instead of the env's 0.1 m/s, so errors of 0.5-5 mm/s cost
# 0.25 %-25 % of the tracking term per step instead of 0.0025 %-0.25 %; the pressure term is
# unchanged. Evaluation always reports the physical metrics.
default:
  n_timesteps: 60000
  n_envs: 1
  env_kwargs:
    action_repeat: 5                       # agent step 5 ms (the baseline still runs every 1 ms)
    reward:
      velocity_error_scale_m_s: 0.01
  residual: high_performance
  residual_scale: [0.1, 0.1]
  policy: MlpPolicy
  learning_rate: 1.0e-3
  buffer_size: 200000
  learning_starts: 1000
  batch_size: 256
  gamma: 0.98                              # ~250 ms horizon at 5 ms per step
  tau: 0.005
  train_freq: 4
  gradient_steps: 2                        # half a gradient step per agent step (2-core CPU budget)
  action_noise: {type: normal, sigma: 0.1} # on the residual, i.e. 0.01 of the action range
  policy_kwargs:
    net_arch: [64, 64]
  eval_freq: 10000
  eval_episodes: 1
  checkpoint_freq: 20000

svdp_gym/SvDP-Positive-v0: {}
svdp_gym/SvDP-Negative-v0:
  n_timesteps: 80000
svdp_gym/SvDP-Full-v0:
  n_timesteps: 80000
  residual: blended                        # the section 7.4 tanh blend of the two HP sets
