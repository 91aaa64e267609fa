# TD3 hyperparameters for the SvDP envs, in rl-baselines3-zoo's schema (see ppo.yaml for the
# layout and the residual / observation / domain-randomisation choices, which are the same here).
#   python train.py --algo td3
#   python -m rl_zoo3.train --algo td3 --env svdp_gym/SvDP-Positive-v0 \
#       --conf-file agents/hyperparams/td3.yaml --gym-packages svdp_gym
# Not the default: 10k steps of this entry ended at 1.40 times the conservative set's rms
# velocity error on the positive validation cases, SAC at 0.92, PPO with gSDE (ppo.yaml) at
# 0.41-0.71 after 60k steps (docs/agents.md, "Choosing the default").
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
  noise_type: normal
  noise_std: 0.2                           # on the residual: 0.2 of the servo range
  learning_rate: 0.0003
  buffer_size: 100000
  learning_starts: 500
  batch_size: 128
  gamma: 0.9
  tau: 0.005
  train_freq: 2
  gradient_steps: 1

default: *common
svdp_gym/SvDP-Positive-v0: *common
svdp_gym/SvDP-Negative-v0: *common
svdp_gym/SvDP-Full-v0: *common
