# train.py settings that have no rl-baselines3-zoo key (the zoo never reads this file; its
# --conf-file is one of sac.yaml / td3.yaml / ppo.yaml). `default`, merged key by key with the
# entry of the env id. See docs/agents.md, "Evaluation protocol".
#
# n_evaluations: periodic evaluations over the run (eval_freq = n_timesteps // n_evaluations;
#   an explicit eval_freq here or --eval-freq wins).
# checkpoint_freq: CheckpointCallback period in agent steps.
# validation: the periodic evaluation and the choice of best_model.zip, on a fixed sample of the
#   VALIDATION suite (svdp_gym.protocol): these trajectories of the run's env id under the run's
#   condition (nominal / sensor_noise / randomize / both, from its env kwargs), `seeds` seeds
#   per stochastic case. Kept to three episodes so that an evaluation takes seconds.
# test: the main job's report after training, on the TEST suite restricted to the run's env id
#   (an agent applies to its own id only): `seeds` per stochastic case (10, the suite's own, so
#   the report is the suite's figure for that id; it takes ~1.5 min of the main job's 10),
#   `workers` processes. Nothing is selected on it; --suite-episodes / --suite-cases make it
#   smaller (the verdict line then names the subset).
default:
  n_evaluations: 8
  checkpoint_freq: 25000
  validation:
    trajectories: [quintic_0.9x, ramp_0.9x, fast_1.04x]
    seeds: 1
  test:
    seeds: 10
    workers: 2

svdp_gym/SvDP-Full-v0:
  validation:
    trajectories: [quintic_0.9x, sinusoid, multi_segment]
