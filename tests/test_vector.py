"""Tests of the batched env (svdp_gym.vector): equivalence with N single envs, autoreset modes,
bad input, the PCG64 kernels, and the stable-baselines3 adapter."""
from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import svdp_gym
from svdp_gym.plant.parameters import SvdpParameters
from svdp_gym.task.reward import RewardConfig
from svdp_gym.task.sensors import SensorConfig
from svdp_gym.vector import SvdpVectorEnv
from svdp_gym.vector import kernel as kn
from svdp_gym.vector import random as pcg

IDS = list(svdp_gym.ENV_IDS)
POSITIVE, NEGATIVE, FULL = IDS

NEAR_STOP = {"dt_s": 1e-3, "position_m": np.full(400, 0.012)}
"""A 0.4 s hold 12 mm from the lower end stop: driven down it ends at the stop, else it truncates."""


def _ramp_fn(t: float) -> tuple[float, float, float]:
    return 0.012 + 0.05 * t, 0.05, 0.0


CASES = {
    "positive-random-noise-randomize": (POSITIVE, dict(trajectory="random", sensor_noise=True, randomize=True,
                                                       action_repeat=20)),
    "negative-user-dict-noise-randomize": (NEGATIVE, dict(trajectory=NEAR_STOP, sensor_noise=True, randomize=True,
                                                          action_repeat=7)),
    "full-random-lab": (FULL, dict(trajectory="random", conditions="lab", randomize=True, action_repeat=10)),
    "full-callable-params-reward-sensor": (FULL, dict(
        trajectory=(_ramp_fn, 0.25), params=SvdpParameters(servo_damping=0.5),
        reward=RewardConfig(tracking_weight=0.5, position_weight=0.3),
        sensor_noise=SensorConfig(position_noise_std_m=2e-5, velocity_source="true"), action_repeat=1)),
}


def _actions(rng: np.random.Generator, n: int, step: int) -> np.ndarray:
    """Random actions with a per-env drift (down, up, none), some beyond [-1, 1] (clipped)."""
    bias = np.array([-0.9, 0.9, 0.0, -0.5][:n] + [0.0] * max(n - 4, 0))
    actions = np.empty((n, 2), dtype=np.float32)
    actions[:, 0] = bias + rng.uniform(-0.6, 0.6, n)
    actions[:, 1] = rng.uniform(-1.2, 1.2, n)
    return actions


def _assert_same(batched, single, where: str) -> None:
    """Bit-identical values of the same type, recursively through tuples and info dicts."""
    if isinstance(single, dict):
        assert set(batched) == set(single), f"{where}: keys {sorted(set(batched) ^ set(single))}"
        for key in single:
            _assert_same(batched[key], single[key], f"{where}[{key}]")
        return
    if isinstance(single, (tuple, list)):
        assert len(batched) == len(single), where
        for j, (b, s) in enumerate(zip(batched, single)):
            _assert_same(b, s, f"{where}[{j}]")
        return
    if single is None or isinstance(single, str):
        assert batched == single, f"{where}: {batched!r} != {single!r}"
        return
    batched, single = np.asarray(batched), np.asarray(single)
    assert batched.dtype == single.dtype and batched.shape == single.shape, f"{where}: {batched.dtype} {single.dtype}"
    if single.dtype == object:
        _assert_same(batched.tolist(), single.tolist(), where)
        return
    assert np.array_equal(batched, single), f"{where}: max diff {np.max(np.abs(batched - single))}"


def _run_pair(env_id: str, kwargs: dict, num_envs: int, steps: int, seed: int, mode=AutoresetMode.NEXT_STEP,
              num_threads: int = 1) -> dict[str, int]:
    """Step ``SvdpVectorEnv`` and ``SyncVectorEnv`` over single envs side by side; count the episode ends."""
    batched = gym.make_vec(env_id, num_envs=num_envs, autoreset_mode=mode, num_threads=num_threads, **kwargs)
    single = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="sync",
                          vector_kwargs={"autoreset_mode": mode}, **kwargs)
    assert isinstance(batched, SvdpVectorEnv) and isinstance(single, SyncVectorEnv)
    _assert_same(batched.reset(seed=seed), single.reset(seed=seed), "reset")
    rng = np.random.default_rng(seed)
    counts = {"end_stop": 0, "truncated": 0, "autoresets": 0}
    ended = np.zeros(num_envs, dtype=bool)
    for step in range(steps):
        actions = _actions(rng, num_envs, step)
        out_b, out_s = batched.step(actions), single.step(actions)
        for name, b, s in zip(("obs", "reward", "terminated", "truncated", "info"), out_b, out_s):
            _assert_same(b, s, f"step {step} {name}")
        counts["autoresets"] += int(ended.sum())
        _, _, terminated, truncated, info = out_s
        counts["truncated"] += int(truncated.sum())
        reasons = info.get("final_info", info).get("termination_reason", [])
        counts["end_stop"] += sum(r == "end_stop" for r in reasons)
        ended = terminated | truncated
        if mode == AutoresetMode.DISABLED and ended.any():
            _assert_same(batched.reset(options={"reset_mask": ended.copy()}),
                         single.reset(options={"reset_mask": ended.copy()}), f"step {step} reset_mask")
            counts["autoresets"] += int(ended.sum())
            ended[:] = False
    assert batched.get_attr("params") == single.get_attr("params")
    return counts


@pytest.mark.parametrize("case", list(CASES))
def test_batched_envs_give_the_single_envs_episodes(case):
    env_id, kwargs = CASES[case]
    steps = {20: 150, 10: 300, 7: 120, 1: 400}[kwargs["action_repeat"]]
    counts = _run_pair(env_id, kwargs, num_envs=3, steps=steps, seed=11)
    assert counts["end_stop"] >= 1 and counts["autoresets"] >= 1, counts
    if not isinstance(kwargs["trajectory"], str):  # the short user references truncate
        assert counts["truncated"] >= 1, counts


@pytest.mark.parametrize("mode", [AutoresetMode.SAME_STEP, AutoresetMode.DISABLED])
def test_other_autoreset_modes_match_sync_vector_env(mode):
    counts = _run_pair(NEGATIVE, dict(trajectory=NEAR_STOP, sensor_noise=True, action_repeat=10), num_envs=3,
                       steps=60, seed=5, mode=mode)
    assert counts["end_stop"] >= 1 and counts["truncated"] >= 1 and counts["autoresets"] >= 2, counts


def test_several_threads_give_the_one_thread_episodes():
    kwargs = dict(trajectory="random", sensor_noise=True, randomize=True, action_repeat=10)
    envs = [SvdpVectorEnv(5, direction="full", num_threads=t, **kwargs) for t in (1, 2)]
    results = [env.reset(seed=3) for env in envs]
    _assert_same(results[0], results[1], "reset")
    rng = np.random.default_rng(0)
    for step in range(40):
        actions = _actions(rng, 5, step)
        _assert_same(envs[0].step(actions), envs[1].step(actions), f"step {step}")


def test_metadata_spaces_and_registration():
    for env_id in IDS:
        env = gym.make_vec(env_id, num_envs=2)
        assert isinstance(env, SvdpVectorEnv) and env.spec.id == env_id
        assert env.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
        assert env.observation_space.shape == (2, 16) and env.action_space.shape == (2, 2)
        obs, info = env.reset(seed=0)
        assert obs.dtype == np.float32 and env.observation_space.contains(obs)
        assert info["_piston_position_m"].all() and info["p_piston_bar"].dtype == np.float64
    same = gym.make_vec(POSITIVE, num_envs=2, autoreset_mode="SameStep")
    assert same.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    assert SvdpVectorEnv(2, action_repeat=10).metadata["render_fps"] == 100.0


def test_per_env_attributes_follow_each_envs_draws():
    env = SvdpVectorEnv(3, direction="negative", trajectory="random", randomize=True)
    env.reset(seed=[7, None, 9])
    params = env.get_attr("params")
    assert len({p.servo_damping for p in params}) == 3
    single = svdp_gym.env.SvdpEnv(direction="negative", trajectory="random", randomize=True)
    single.reset(seed=9)
    assert params[2] == single.params and env.get_attr("trajectory")[2] == single.trajectory
    assert env.get_attr("np_random_seed")[::2] == (7, 9)
    assert env.get_attr("action_repeat") == (1, 1, 1)
    with pytest.raises(AttributeError, match="name must be one of"):
        env.get_attr("plant")


def test_reference_table_keeps_every_envs_reference_through_redraws():
    env = SvdpVectorEnv(6, direction="full", trajectory="random")
    env.reset(seed=2)
    for _ in range(8):  # slots reused, abandoned, moved by compaction
        env.reset()
        batch = env.batch
        for i, traj in enumerate(env.get_attr("trajectory")):
            start, n = int(batch.episode[i, kn.E_REF_OFFSET]), len(traj)
            assert np.array_equal(batch.refs[0, start:start + n], traj.position_m)
            assert np.array_equal(batch.refs[1, start:start + n], traj.velocity_m_s)
            assert np.array_equal(batch.refs[2, start:start + n], traj.acceleration_m_s2)
            assert np.all(batch.refs[0, start + n:start + n + 101] == traj.position_m[-1])
            assert not np.any(batch.refs[1:, start + n:start + n + 101])
    live = sum(len(t) + 101 for t in env.get_attr("trajectory"))
    assert batch.refs.shape[1] < 4 * live


def test_pcg64_kernel_draws_numpys_normals():
    for seed in (0, 1, 12345):
        generator = np.random.default_rng(seed)
        generator.integers(0, 10, size=3, dtype=np.uint32)  # leaves a buffered 32-bit word
        row = np.zeros(pcg.STATE_WORDS, dtype=np.uint64)
        pcg.store(generator, row)
        expected = np.random.default_rng(seed)
        expected.integers(0, 10, size=3, dtype=np.uint32)
        draws = expected.standard_normal(30000)  # covers the ziggurat's rejection and tail branches
        assert np.array_equal([pcg.standard_normal(row) for _ in range(draws.size)], draws)
        pcg.load(row, generator)
        assert generator.bit_generator.state == expected.bit_generator.state


def _snapshot(env: SvdpVectorEnv) -> list[np.ndarray]:
    b = env.batch
    return [a.copy() for a in (b.state, b.energy, b.episode, b.episode_float, b.sensor_state, b.rng, b.metrics,
                               b.obs, *b.work)]


@pytest.mark.parametrize("actions, message", [
    (np.zeros((3, 3)), r"actions must have shape \(2, 2\)"),
    (np.zeros(2), r"actions must have shape \(2, 2\)"),
    (np.zeros((2, 2), dtype=bool), "actions must hold real numbers"),
    (np.array([["a", "b"], ["c", "d"]]), "actions must hold real numbers"),
    (np.array([[0.0, np.nan], [0.0, 0.0]]), r"actions must be finite, got NaN or infinity for envs \[0\]"),
    (np.array([[0.0, 0.0], [np.inf, 0.0]]), r"actions must be finite, got NaN or infinity for envs \[1\]"),
    ("left", "actions must be an array"),
])
def test_bad_actions_raise_and_leave_the_batch_unchanged(actions, message):
    env, twin = (SvdpVectorEnv(2, direction="negative", sensor_noise=True) for _ in range(2))
    env.reset(seed=1)
    twin.reset(seed=1)
    good = np.full((2, 2), 0.3, dtype=np.float32)
    env.step(good)
    twin.step(good)
    before = _snapshot(env)
    with pytest.raises(ValueError, match=message):
        env.step(actions)
    for a, b in zip(before, _snapshot(env)):
        assert np.array_equal(a, b)
    _assert_same(env.step(good), twin.step(good), "after the refused step")


@pytest.mark.parametrize("kwargs, error, message", [
    (dict(num_envs=0), ValueError, r"num_envs must be an integer in \[1, "),
    (dict(num_envs=-3), ValueError, "num_envs must be"),
    (dict(num_envs=True), ValueError, "num_envs must be"),
    (dict(num_envs=2.0), ValueError, "num_envs must be"),
    (dict(num_threads=0), ValueError, r"num_threads must be an integer in \[1, "),
    (dict(autoreset_mode="sometimes"), ValueError, "autoreset_mode must be one of"),
    (dict(render_mode="rgb_array"), ValueError, "render_mode must be None"),
    (dict(action_repeat=0), ValueError, r"action_repeat must be an integer in \[1, 1000\]"),
    (dict(bogus=1), TypeError, r"SvdpVectorEnv got an unexpected keyword argument 'bogus'; it takes \['num_envs'"),
])
def test_bad_construction_arguments_are_named(kwargs, error, message):
    with pytest.raises(error, match=message):
        SvdpVectorEnv(**{"num_envs": 2, **kwargs})


def test_make_vec_names_an_unknown_kwarg():
    with pytest.raises(TypeError, match="unexpected keyword argument .trajectroy."):
        gym.make_vec(POSITIVE, num_envs=2, trajectroy="ramp")


def test_bad_reset_and_step_order():
    env = SvdpVectorEnv(2)
    with pytest.raises(RuntimeError, match="before reset"):
        env.step(np.zeros((2, 2)))
    for seed in (-1, 1.5, [1], [1, "a"], True):
        with pytest.raises(ValueError, match="seed must be None"):
            env.reset(seed=seed)
    with pytest.raises(ValueError, match="options must be None"):
        env.reset(options={"start": 1})
    with pytest.raises(ValueError, match="reset_mask"):
        env.reset(options={"reset_mask": np.zeros(2, dtype=bool)})
    disabled = SvdpVectorEnv(1, direction="negative", trajectory=NEAR_STOP, action_repeat=100,
                             autoreset_mode=AutoresetMode.DISABLED)
    disabled.reset(seed=0)
    terminated = truncated = np.zeros(1, dtype=bool)
    while not (terminated | truncated).any():
        _, _, terminated, truncated, _ = disabled.step(np.array([[-1.0, -1.0]]))
    with pytest.raises(RuntimeError, match="autoreset disabled"):
        disabled.step(np.zeros((1, 2)))


def test_episode_metrics_arrive_in_the_step_that_ends_the_episode():
    env = SvdpVectorEnv(2, direction="negative", trajectory=NEAR_STOP, action_repeat=10)
    env.reset(seed=0)
    for _ in range(100):
        _, _, terminated, truncated, info = env.step(np.array([[-1.0, -1.0], [0.0, -1.0]]))
        if (terminated | truncated).any():
            break
    done = terminated | truncated
    assert np.array_equal(info["_episode_metrics"], done)
    metrics = info["episode_metrics"]
    assert np.array_equal(metrics["_rms_velocity_error_mm_s"], done)
    assert all(math.isfinite(v) and v > 0 for v in metrics["rms_velocity_error_mm_s"][done])
    if terminated[0]:
        assert info["termination_reason"][0] == "end_stop" and info["_termination_reason"][0]


# ---------------------------------------------------------------------- stable-baselines3 adapter
sb3 = pytest.importorskip("stable_baselines3")


def test_sb3_adapter_matches_dummy_vec_env_over_single_envs():
    from stable_baselines3.common.vec_env import DummyVecEnv
    from svdp_gym.vector.sb3 import make_sb3_vec_env
    kwargs = dict(trajectory=NEAR_STOP, sensor_noise=True, randomize=True, action_repeat=10)
    adapter = make_sb3_vec_env(NEGATIVE, num_envs=3, **kwargs)
    dummy = DummyVecEnv([lambda: gym.make(NEGATIVE, **kwargs) for _ in range(3)])
    for venv in (adapter, dummy):
        venv.seed(4)
    _assert_same(adapter.reset(), dummy.reset(), "reset")
    rng = np.random.default_rng(4)
    dones_seen = 0
    for step in range(60):
        actions = _actions(rng, 3, step)
        obs_a, rew_a, done_a, info_a = adapter.step(actions)
        obs_d, rew_d, done_d, info_d = dummy.step(actions)
        _assert_same((obs_a, rew_a, done_a), (obs_d, rew_d, done_d), f"step {step}")
        for i in np.flatnonzero(done_d):
            dones_seen += 1
            assert np.array_equal(info_a[i]["terminal_observation"], info_d[i]["terminal_observation"])
            assert info_a[i]["TimeLimit.truncated"] == info_d[i]["TimeLimit.truncated"]
            assert info_a[i]["episode_metrics"] == info_d[i]["episode_metrics"]
            assert adapter.reset_infos[i]["remaining_periods"] == dummy.reset_infos[i]["remaining_periods"]
        assert [info_a[i]["cost"] for i in range(3)] == [info_d[i]["cost"] for i in range(3)]
    assert dones_seen >= 2
    assert adapter.observation_space == dummy.observation_space and adapter.action_space == dummy.action_space


def test_sb3_adapter_attributes_methods_and_wrappers():
    from stable_baselines3.common.vec_env import VecCheckNan, VecMonitor, VecNormalize
    from svdp_gym.vector.sb3 import SvdpSB3VecEnv, make_sb3_vec_env
    adapter = make_sb3_vec_env(NEGATIVE, num_envs=2, trajectory=NEAR_STOP, randomize=True, action_repeat=20)
    with pytest.raises(ValueError, match="SameStep"):
        SvdpSB3VecEnv(SvdpVectorEnv(2))
    assert adapter.seed(3) == [3, 4]
    wrapped = VecNormalize(VecMonitor(VecCheckNan(adapter, raise_exception=True)))
    obs = wrapped.reset()
    assert obs.shape == (2, 16) and adapter.get_attr("np_random_seed") == [3, 4]
    params = adapter.get_attr("params", indices=[1])
    assert len(params) == 1 and params[0] == adapter.venv.get_attr("params")[1]
    assert adapter.get_attr("render_mode") == [None, None]
    with pytest.raises(AttributeError, match="cannot be set"):
        adapter.set_attr("action_repeat", 2)
    episodes = []
    for _ in range(40):
        obs, rewards, dones, infos = wrapped.step(np.array([[-1.0, -1.0], [0.0, 0.0]], dtype=np.float32))
        raw = wrapped.get_original_obs()
        assert raw.dtype == np.float32 and adapter.observation_space.contains(raw[0]) and np.all(np.isfinite(obs))
        assert rewards.dtype == np.float32 and dones.dtype == np.bool_ and len(infos) == 2
        episodes += [info["episode"] for info in infos if "episode" in info]
    assert episodes and all(e["l"] > 0 for e in episodes)
    metrics = adapter.env_method("episode_metrics", indices=[0])
    assert set(metrics[0]) >= {"rms_velocity_error_mm_s", "hydraulic_energy_j"}
    assert adapter.env_is_wrapped(gym.Wrapper) == [False, False]


@pytest.mark.slow
def test_sb3_ppo_learns_on_the_adapter():
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize
    from svdp_gym.vector.sb3 import make_sb3_vec_env
    venv = VecNormalize(VecMonitor(make_sb3_vec_env(POSITIVE, num_envs=4, trajectory="random", action_repeat=10)))
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, n_epochs=2, seed=0, device="cpu")
    before = [p.detach().clone() for p in model.policy.parameters()]
    model.learn(512)
    assert model.num_timesteps >= 512
    assert any(not np.allclose(b.numpy(), a.detach().numpy()) for b, a in zip(before, model.policy.parameters()))
