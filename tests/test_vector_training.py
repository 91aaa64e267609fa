"""Training on the batched env (agents.batched): the same envs, rollouts and errors as on DummyVecEnv."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3.common.vec_env import VecNormalize  # noqa: E402

from agents.config import ConfigError, supports_batched  # noqa: E402
from agents.learner import build_model, training_vec_env  # noqa: E402
from agents.run_config import default_vec_env, resolve_config  # noqa: E402

POSITIVE = "svdp_gym/SvDP-Positive-v0"
NEGATIVE = "svdp_gym/SvDP-Negative-v0"
SHORT_PPO = {"n_steps": 40, "batch_size": 40, "n_epochs": 1}


def _configs(algo="ppo", env_id=POSITIVE, n_envs=3, **kwargs):
    return [resolve_config(algo, env_id, n_envs=n_envs, seed=7, n_timesteps=1000, vec_env=v, **kwargs)
            for v in ("batched", "dummy")]


def _compare_steps(batched, dummy, actions):
    assert batched.observation_space == dummy.observation_space
    np.testing.assert_array_equal(batched.reset(), dummy.reset())
    ended = 0
    for a in actions:
        ob, rb, db, ib = batched.step(a)
        od, rd, dd, id_ = dummy.step(a)
        np.testing.assert_array_equal(ob, od)
        np.testing.assert_array_equal(rb, rd)
        np.testing.assert_array_equal(db, dd)
        for x, y in zip(ib, id_):
            assert x["TimeLimit.truncated"] == y["TimeLimit.truncated"]
            assert x["cost"] == y["cost"]
            assert x.get("termination_reason") == y.get("termination_reason")
            if "terminal_observation" in y:
                np.testing.assert_array_equal(x["terminal_observation"], y["terminal_observation"])
                # VecMonitor sums the float32 rewards, Monitor the env's float64 ones: a logging figure only
                assert x["episode"]["r"] == pytest.approx(y["episode"]["r"], rel=1e-6)
                assert x["episode"]["l"] == y["episode"]["l"]
                assert x["episode_metrics"] == y["episode_metrics"]
                ended += 1
            else:
                assert "terminal_observation" not in x
        for key in ("baseline_action", "residual_action"):
            if key in id_[0]:
                np.testing.assert_array_equal(np.stack([x[key] for x in ib]), np.stack([y[key] for y in id_]))
    return ended


@pytest.mark.parametrize("residual", [None, "none"])
def test_batched_steps_as_dummy_across_end_stops(residual):
    """Full-scale random actions drive the plant into its end stops: terminations inside an agent
    step (residual: inside the 10 repeated 1 ms periods), penalties, resets and infos as DummyVecEnv's."""
    batched_cfg, dummy_cfg = _configs(env_id=NEGATIVE, residual=residual)
    assert batched_cfg.vec_env == "batched" and (residual is None) == bool(batched_cfg.residual)
    batched, dummy = training_vec_env(batched_cfg), training_vec_env(dummy_cfg)
    rng = np.random.default_rng(3)
    steps = 400
    actions = np.sign(rng.uniform(-1, 1, (steps // 40, 1, 3, 2))).repeat(40, axis=1).reshape(steps, 3, 2)
    ended = _compare_steps(batched, dummy, actions.astype(np.float32))
    assert ended >= 1  # episodes ended (end stops or reference ends) and were reset alike


def test_short_ppo_run_sees_the_same_first_rollout():
    """ppo.yaml (residual on conservative, observation subset, 10 ms period) on the batched env and on
    DummyVecEnv, same seeds: the same first rollout buffer, and the same update after it."""
    models = []
    for config in _configs(hyperparams=SHORT_PPO):
        assert config.residual == "conservative" and config.action_repeat == 10
        model = build_model(config, training_vec_env(config))
        model.verbose = 0
        model.learn(40 * 3)
        models.append(model)
    a, b = (m.rollout_buffer for m in models)
    for key in ("observations", "actions", "rewards", "episode_starts", "values", "log_probs", "advantages"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)
    for pa, pb in zip(models[0].policy.parameters(), models[1].policy.parameters()):
        np.testing.assert_array_equal(pa.detach().numpy(), pb.detach().numpy())


def test_vec_normalize_acts_the_same():
    """VecNormalize on top sees the same raw observations and rewards, so it normalises alike."""
    batched, dummy = (VecNormalize(training_vec_env(c), gamma=0.9) for c in _configs(residual="none"))
    rng = np.random.default_rng(0)
    np.testing.assert_array_equal(batched.reset(), dummy.reset())
    for _ in range(30):
        a = rng.uniform(-1, 1, (3, 2)).astype(np.float32)
        for x, y in zip(batched.step(a)[:3], dummy.step(a)[:3]):
            np.testing.assert_array_equal(x, y)
    np.testing.assert_array_equal(batched.obs_rms.var, dummy.obs_rms.var)


def test_default_vectorisation_and_bad_choices():
    assert resolve_config("ppo", POSITIVE).vec_env == "batched"
    assert resolve_config("sac", POSITIVE).vec_env == "dummy"
    assert default_vec_env("ppo", "svdp_gym/ValveCylinder-Positive-v0", ()) == "dummy"
    assert "has no batched env" in supports_batched("svdp_gym/ValveCylinder-Positive-v0", ())
    assert "not gymnasium.wrappers.ClipAction" in supports_batched(POSITIVE, (("gymnasium.wrappers.ClipAction", {}),))
    with pytest.raises(ConfigError, match="vec-env must be one of batched, dummy"):
        resolve_config("ppo", POSITIVE, vec_env="subproc")
    with pytest.raises(ConfigError, match="batched env runs only the wrappers"):
        resolve_config("ppo", POSITIVE, vec_env="batched", hyperparams={"env_wrapper": ["gymnasium.wrappers.ClipAction"]})


def test_residual_batch_rejects_bad_actions_and_keeps_its_state():
    config = _configs(n_envs=2)[0]
    venv = training_vec_env(config)
    first = venv.reset()
    with pytest.raises(ValueError, match="actions must be finite"):
        venv.step(np.array([[0.0, 0.0], [np.nan, 0.0]], np.float32))
    again = training_vec_env(config)
    np.testing.assert_array_equal(again.reset(), first)
    np.testing.assert_array_equal(venv.step(np.zeros((2, 2), np.float32))[0],
                                  again.step(np.zeros((2, 2), np.float32))[0])
