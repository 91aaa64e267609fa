# PPO hyperparameters for the SvDP envs, in rl-baselines3-zoo's schema: one complete entry per
# env id (`default` for any other id), sharing their common part through the `&common` anchor.
#   python train.py --algo ppo                                       # the residual alternative
#   python -m rl_zoo3.train --algo ppo --env svdp_gym/SvDP-Positive-v0 \
#       --conf-file agents/hyperparams/ppo.yaml --gym-packages svdp_gym
# train.py's own settings (periodic evaluation on the validation suite, checkpoints, the test
# report) are in project.yaml, which the zoo does not read. docs/agents.md explains each choice
# and the experiments behind it.
#
# The residual job (the default until plain SAC, sac.yaml, did better on the validation
# suite): residual RL on the conservative set, learning a feed-forward.
# - env_kwargs: domain randomisation. Every episode draws a new reference (trajectory: random,
#   svdp_gym.task.references), new plant parameters (randomize) and noisy position sensing with the
#   SA2 velocity estimate (sensor_noise), so that the agent learns the distribution, not one
#   trajectory. reward: velocity_error_scale_m_s 0.03 (env default 0.1 m/s) so that the
#   conservative set's 8-50 mm/s errors cost 7-100 % of the tracking term instead of 1-25 %.
# - ResidualWrapper: action = conservative set's action + [1.0, 0.0] * agent action; the
#   baseline runs every 1 ms, the agent decides every 10 ms (action_repeat). A scale of 1 on the
#   servo lets the residual reach the full feed-forward (the hand-written one needs 0.9 at the
#   thesis' 187.5 mm/s); 0 on the valve leaves the pressure loop to the baseline.
# - ObservationSubset: the agent sees the reference only (position, velocity, acceleration and
#   the 10-100 ms velocity previews), so it learns a feed-forward that the sensor noise cannot
#   reach, while the conservative cascade's feedback handles the plant.
# - use_sde: generalised state-dependent exploration (gSDE), the noise a random linear function
#   of the policy's features, redrawn every sde_sample_freq steps: a random feed-forward
#   perturbation held for 320 ms, long enough for the servo and the cascade to show its effect.
#   Independent Gaussian noise every 10 ms is filtered away by them and taught nothing.
#   The action head starts at ~0 (SB3's orthogonal init, gain 0.01): the agent starts at the
#   conservative set.
# - learning_rate 1e-4, 80k steps: at 3e-4 the policy drifted after its best evaluation and
#   training seeds differed more (best validation-sample ratio 0.31 / 0.93 / 0.98 for seeds
#   0 / 1 / 2 against 0.40 / 0.55 / 0.98 at 1e-4); the periodic evaluation keeps the best.
common: &common
  n_timesteps: 80000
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
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-2.0)"
  use_sde: true
  sde_sample_freq: 32                      # a new exploration matrix every 32 steps (320 ms)
  n_steps: 2048
  batch_size: 512
  n_epochs: 10
  learning_rate: 0.0001
  gamma: 0.9                               # ~100 ms horizon at 10 ms per step
  gae_lambda: 0.9
  clip_range: 0.2
  ent_coef: 0.0

default: *common
svdp_gym/SvDP-Positive-v0: *common
# Negative: the agent does not see the reference position. With it, seed 0 learned a
# position-dependent offset at rest (-0.27 of the servo range at 780 mm) that set the cascade
# into a +-95 mm/s limit cycle before the fast validation stroke (60 mm/s rms there, best
# validation-sample ratio 1.18, never below the conservative set); without it seeds 0 and 1
# reached 0.70 and 0.74 (docs/agents.md, "Per direction").
svdp_gym/SvDP-Negative-v0:
  <<: *common
  env_wrapper:
    - agents.residual.ResidualWrapper:
        baseline: conservative
        residual_scale: [1.0, 0.0]
        action_repeat: 10
    - agents.residual.ObservationSubset:
        keys: [reference_velocity, reference_acceleration, reference_velocity_preview_10ms,
               reference_velocity_preview_25ms, reference_velocity_preview_50ms, reference_velocity_preview_100ms]
svdp_gym/SvDP-Full-v0: *common
