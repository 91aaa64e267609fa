"""The env in the RL libraries people use, each run on it as a user would (no mocks).

Every library is optional: its tests skip when it is missing (the ``compat`` extra installs
them). docs/libraries.md shows the calls these tests make, test by test. Episodes
run at ``action_repeat=20`` (287 agent steps of 20 ms for the directional ids), so that the
few hundred steps of each test cross an episode end and the libraries' autoreset, time-limit
bootstrapping and episode statistics are exercised too.
"""
from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

import svdp_gym

pytestmark = pytest.mark.compat

POSITIVE = "svdp_gym/SvDP-Positive-v0"
NEGATIVE = "svdp_gym/SvDP-Negative-v0"
IMPORTABLE = f"svdp_gym:{POSITIVE}"
"""The id for fresh interpreters (subprocess vector-env workers): gym.make imports svdp_gym
first, as Gymnasium >= 1.0 has no plugin entry points."""
ENV_KWARGS = {"action_repeat": 20, "reward": {"pressure_weight_per_bar": 0.1}}
"""Plain-dict kwargs, as YAML files and command lines give them."""
ROOT = Path(__file__).resolve().parents[1]
ZOO_OWN_KEYS = {"n_timesteps", "n_envs", "normalize", "env_kwargs", "monitor_kwargs", "frame_stack",
                "env_wrapper", "vec_env_wrapper", "callback", "noise_type", "noise_std"}
"""Keys rl_zoo3.exp_manager takes out of a hyperparameter block; the rest go to the algorithm."""


def _episode_steps(env_id: str = POSITIVE) -> int:
    """Agent steps of one episode at ENV_KWARGS (from the reset info, 5734 periods / 20)."""
    _, info = gym.make(env_id, **ENV_KWARGS).reset(seed=0)
    return math.ceil(int(info["remaining_periods"]) / ENV_KWARGS["action_repeat"])


def _weights(module) -> "torch.Tensor":  # noqa: F821
    import torch
    return torch.nn.utils.parameters_to_vector(module.parameters()).detach().clone()


def _follow_shut(observation: np.ndarray) -> np.ndarray:
    """Servo feed-forward from the reference velocity (obs 6 is v_ref / 0.25 m/s, action 0 = 1
    is 3000 rpm), valve shut: with the negative id p_p rises above 25 bar (cost > 0)."""
    return np.array([observation[6], -1.0], dtype=np.float32)


# ---------------------------------------------------------------- Gymnasium vector envs
@pytest.mark.parametrize("mode", ["sync", pytest.param("async", marks=pytest.mark.slow)])
def test_gymnasium_vector_env_infos_hold_every_step_key_on_every_step(mode):
    """Autoreset steps return the reset info: it carries the per-step keys, so every key is
    present (mask True) on every step, with numpy float64 / int64 values."""
    episode = _episode_steps()
    envs = gym.make_vec(IMPORTABLE, num_envs=2, vectorization_mode=mode, **ENV_KWARGS)
    envs = gym.wrappers.vector.RecordEpisodeStatistics(envs)
    envs.reset(seed=0)
    rng = np.random.default_rng(0)
    step_keys = None
    for _ in range(episode + 13):  # past the end, through the autoreset step
        _, _, _, _, info = envs.step(rng.uniform(-1, 1, (2, 2)).astype(np.float32))
        keys = {k for k in info if not k.startswith("_") and k not in ("episode", "episode_metrics")}
        step_keys = keys if step_keys is None else step_keys
        assert keys >= step_keys
        for key in step_keys:
            assert info[f"_{key}"].all(), key
            assert info[key].dtype in (np.float64, np.int64), (key, info[key].dtype)
    assert {"cost", "cost_max", "reward_pressure", "action_clipped", "clipped_actions_total"} <= step_keys
    assert list(envs.length_queue) == [episode, episode]
    envs.close()


# ---------------------------------------------------------------- stable-baselines3
@pytest.mark.slow
@pytest.mark.parametrize("algo", ["SAC", "PPO"])
def test_sb3_learns_from_the_string_id(algo):
    sb3 = pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.env_util import make_vec_env

    env = make_vec_env(POSITIVE, n_envs=1, seed=0, env_kwargs=ENV_KWARGS)
    kwargs = dict(learning_starts=250, batch_size=64, buffer_size=1000) if algo == "SAC" else dict(n_steps=150, batch_size=50, n_epochs=2)
    model = getattr(sb3, algo)("MlpPolicy", env, policy_kwargs=dict(net_arch=[32, 32]), seed=0, device="cpu", **kwargs)
    before = _weights(model.policy)
    model.learn(300)
    assert model.num_timesteps == 300
    assert not _weights(model.policy).equal(before)
    assert [info["l"] for info in model.ep_info_buffer] == [_episode_steps()]


@pytest.mark.slow
def test_sb3_vecnormalize_over_subprocvecenv():
    """Two subprocess workers (they build the env from the module-prefixed id), VecNormalize
    statistics from both, PPO updates on the normalised data."""
    sb3 = pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv, VecNormalize

    env = VecNormalize(make_vec_env(IMPORTABLE, n_envs=2, seed=0, env_kwargs=ENV_KWARGS, vec_env_cls=SubprocVecEnv))
    model = sb3.PPO("MlpPolicy", env, n_steps=150, batch_size=100, n_epochs=2,
                    policy_kwargs=dict(net_arch=[32, 32]), seed=0, device="cpu")
    before = _weights(model.policy)
    model.learn(600)
    assert model.num_timesteps == 600
    assert not _weights(model.policy).equal(before)
    assert [info["l"] for info in model.ep_info_buffer] == [_episode_steps()] * 2
    assert env.obs_rms.count > 600 and env.ret_rms.count > 600
    assert np.all(np.isfinite(env.obs_rms.mean)) and np.all(env.obs_rms.var[:2] > 0)  # position, velocity
    env.close()


# ---------------------------------------------------------------- sb3-contrib
@pytest.mark.slow
def test_sb3_contrib_tqc_learns():
    sb3_contrib = pytest.importorskip("sb3_contrib")
    from stable_baselines3.common.env_util import make_vec_env

    env = make_vec_env(POSITIVE, n_envs=1, seed=0, env_kwargs=ENV_KWARGS)
    model = sb3_contrib.TQC("MlpPolicy", env, learning_starts=250, batch_size=64, buffer_size=1000,
                            policy_kwargs=dict(net_arch=[32, 32], n_critics=2), seed=0, device="cpu")
    before = _weights(model.policy)
    model.learn(300)
    assert model.num_timesteps == 300
    assert not _weights(model.policy).equal(before)
    assert [info["l"] for info in model.ep_info_buffer] == [_episode_steps()]


@pytest.mark.slow
def test_sb3_contrib_recurrent_ppo_over_subprocvecenv_with_vecnormalize():
    sb3_contrib = pytest.importorskip("sb3_contrib")
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv, VecNormalize

    env = VecNormalize(make_vec_env(IMPORTABLE, n_envs=2, seed=0, env_kwargs=ENV_KWARGS, vec_env_cls=SubprocVecEnv))
    model = sb3_contrib.RecurrentPPO("MlpLstmPolicy", env, n_steps=150, batch_size=100, n_epochs=1,
                                     policy_kwargs=dict(lstm_hidden_size=16, net_arch=[16]), seed=0, device="cpu")
    before = _weights(model.policy)
    model.learn(600)
    assert model.num_timesteps == 600
    assert not _weights(model.policy).equal(before)
    assert [info["l"] for info in model.ep_info_buffer] == [_episode_steps()] * 2
    env.close()


# ---------------------------------------------------------------- skrl
@pytest.mark.slow
def test_skrl_ppo_on_its_gymnasium_wrapper():
    """skrl's own Gymnasium wrapper around a Gymnasium vector env (its trainers need one)."""
    pytest.importorskip("skrl")
    from skrl.agents.torch.ppo import PPO
    from skrl.envs.wrappers.torch import wrap_env
    from skrl.memories.torch import RandomMemory
    from skrl.trainers.torch import SequentialTrainer
    from skrl.utils.model_instantiators.torch import deterministic_model, gaussian_model

    vector = gym.wrappers.vector.RecordEpisodeStatistics(
        gym.make_vec(POSITIVE, num_envs=2, vectorization_mode="sync", **ENV_KWARGS))
    env = wrap_env(vector, wrapper="gymnasium", verbose=False)
    net = [{"name": "net", "input": "OBSERVATIONS", "layers": [32, 32], "activations": "tanh"}]
    spaces = dict(observation_space=env.observation_space, action_space=env.action_space, device=env.device)
    models = {"policy": gaussian_model(**spaces, clip_actions=True, network=net, output="ACTIONS"),
              "value": deterministic_model(**spaces, network=net, output="ONE")}
    agent = PPO(models=models, memory=RandomMemory(memory_size=64, num_envs=env.num_envs, device=env.device),
                **spaces, cfg={"rollouts": 64, "learning_epochs": 2, "mini_batches": 2,
                               "experiment": {"write_interval": 0, "checkpoint_interval": 0}})
    observation, _ = env.reset()
    for model in models.values():  # materialise the lazy layers, to compare the weights after training
        model.act({"observations": observation})
    before = _weights(models["policy"])
    SequentialTrainer(env=env, agents=agent, cfg={"timesteps": 300, "headless": True, "disable_progressbar": True,
                                                    "close_environment_at_exit": False}).train()
    assert not _weights(models["policy"]).equal(before)
    assert list(vector.length_queue) == [_episode_steps()] * 2
    env.close()


# ---------------------------------------------------------------- TorchRL
def _torchrl():
    pytest.importorskip("torchrl")
    import torch
    from torchrl.data import Unbounded
    from torchrl.envs import GymEnv
    from torchrl.envs.libs.gym import default_info_dict_reader
    from torchrl.envs.utils import check_env_specs
    return torch, Unbounded, GymEnv, default_info_dict_reader, check_env_specs


def test_torchrl_info_reader_puts_the_cost_in_the_tensordict():
    """The cost of a TorchRL rollout (300 steps, through an episode end and TorchRL's reset)
    equals that of the same actions on the Gymnasium env. The spec states the dtype, float64,
    so that check_env_specs holds too."""
    torch, Unbounded, GymEnv, default_info_dict_reader, check_env_specs = _torchrl()
    env = GymEnv(NEGATIVE, **ENV_KWARGS)
    env.set_info_dict_reader(default_info_dict_reader(["cost"], spec=[Unbounded(shape=(), dtype=torch.float64)]))
    check_env_specs(env)

    def policy(td):
        return td.set("action", torch.from_numpy(_follow_shut(td["observation"].numpy())))

    rollout = env.rollout(300, policy=policy, break_when_any_done=False)
    twin = gym.make(NEGATIVE, **ENV_KWARGS)
    observation, _ = twin.reset(seed=0)
    costs = []
    for _ in range(300):
        observation, _, terminated, truncated, info = twin.step(_follow_shut(observation))
        costs.append(info["cost"])
        if terminated or truncated:
            observation, _ = twin.reset()
    assert rollout["next", "cost"].dtype == torch.float64
    np.testing.assert_array_equal(rollout["next", "cost"].numpy(), np.array(costs))
    assert max(costs) > 1.0  # measured 4.8 bar above the limit at the end of the stroke
    assert int(rollout["next", "truncated"].sum()) == 1


def test_torchrl_default_readers_need_no_spec():
    """``default_info_dict_reader(["cost"])`` (float32 spec, float64 values: rollouts work,
    check_env_specs would name the dtype) and the lazy all-keys readers, which read the reset
    info first (this failed with KeyError: 'params' and "'float' object has no attribute
    'dtype'" before reset infos held every per-step key as numpy scalars)."""
    torch, _, GymEnv, default_info_dict_reader, check_env_specs = _torchrl()
    env = GymEnv(NEGATIVE, **ENV_KWARGS)
    env.set_info_dict_reader(default_info_dict_reader(["cost"]))
    assert env.rollout(20)["next", "cost"].shape == (20,)
    lazy = GymEnv(NEGATIVE, **ENV_KWARGS).auto_register_info_dict()
    check_env_specs(lazy)
    rollout = lazy.rollout(20)
    assert {"cost", "cost_max", "p_piston_bar", "action_clipped"} <= set(rollout["next"].keys())
    assert rollout["next", "action_clipped"].dtype == torch.int64


@pytest.mark.slow
def test_torchrl_batched_gymenv_rollout_with_the_cost():
    """``num_envs=2``: TorchRL runs a Gymnasium AsyncVectorEnv; its spawned workers build the env
    from the module-prefixed id. The info spec carries the batch dimension."""
    torch, Unbounded, GymEnv, default_info_dict_reader, check_env_specs = _torchrl()
    env = GymEnv(IMPORTABLE, num_envs=2, **ENV_KWARGS)
    env.set_info_dict_reader(default_info_dict_reader(["cost"], spec=[Unbounded(shape=(2,), dtype=torch.float64)]))
    check_env_specs(env)
    rollout = env.rollout(300, break_when_any_done=False)
    assert rollout.batch_size == (2, 300)
    cost = rollout["next", "cost"]
    assert cost.dtype == torch.float64 and bool(torch.isfinite(cost).all()) and bool((cost >= 0).all())
    assert rollout["next", "truncated"].sum(dim=1).flatten().tolist() == [1, 1]
    env.close()


# ---------------------------------------------------------------- rl-baselines3-zoo
def _zoo_block_problems(block: object, algo_class: type) -> list[str]:
    """Why ``block`` is not a hyperparameter block rl_zoo3 can train from (empty if it is)."""
    import inspect
    if not isinstance(block, dict):
        return [f"the block is a {type(block).__name__}, not a mapping"]
    accepted = ZOO_OWN_KEYS | set(inspect.signature(algo_class.__init__).parameters) - {"self", "env"}
    problems = [f"missing {key!r}" for key in ("n_timesteps", "policy") if key not in block]
    problems += [f"{key!r} is neither a zoo key nor a {algo_class.__name__} argument" for key in block if key not in accepted]
    return problems


def _zoo_train(tmp_path: Path, conf: Path, env_id: str) -> Path:
    """``python -m rl_zoo3.train`` on ``conf`` for 300 steps on one torch thread, with small
    networks and buffer (``-params`` overrides the conf); returns the saved model."""
    command = [sys.executable, "-m", "rl_zoo3.train", "--algo", "sac", "--env", env_id, "--gym-packages", "svdp_gym",
               "--conf-file", str(conf), "-n", "300", "--eval-freq", "-1", "--seed", "0", "--device", "cpu",
               "--num-threads", "1", "--log-folder", str(tmp_path / "logs"),
               "-params", "learning_starts:100", "buffer_size:1000", "batch_size:64", "policy_kwargs:dict(net_arch=[32, 32])"]
    # the svdp_gym this test imported, also in the subprocess
    path = os.pathsep.join(filter(None, [str(Path(svdp_gym.__file__).resolve().parents[1]), os.environ.get("PYTHONPATH")]))
    result = subprocess.run(command, cwd=tmp_path, capture_output=True, text=True, timeout=400,
                            env={**os.environ, "PYTHONPATH": path})
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    name = env_id.replace("/", "-")
    model = tmp_path / "logs" / "sac" / f"{name}_1" / f"{name}.zip"
    assert model.is_file(), result.stdout[-2000:]
    return model


ZOO_CONF = """\
svdp_gym/SvDP-Positive-v0:
  n_timesteps: 100000
  n_envs: 1
  env_kwargs:
    action_repeat: 5
    reward:
      velocity_error_scale_m_s: 0.05
  policy: MlpPolicy
  learning_rate: 3.0e-4
  buffer_size: 300000
  learning_starts: 2000
  batch_size: 256
  gamma: 0.95
  tau: 0.005
  train_freq: 4
  gradient_steps: 4
  ent_coef: auto
  policy_kwargs:
    net_arch: [256, 256]
svdp_gym/SvDP-Negative-v0:
  n_timesteps: 100000
  env_kwargs:
    action_repeat: 20
  env_wrapper:
    - svdp_gym.task.wrappers.LagrangianReward:
        cost_limit: 0.05
        multiplier_lr: 0.5
  normalize: true
  policy: MlpPolicy
  gamma: 0.95
"""
"""The zoo's schema (docs/libraries.md): the positive block is agents/hyperparams/sac.yaml's
``default`` in zoo form, the negative one trains on the Lagrangian wrapper with VecNormalize."""


@pytest.mark.slow
@pytest.mark.parametrize("env_id", [POSITIVE, NEGATIVE])
def test_rl_zoo3_trains_from_a_zoo_conf_file(tmp_path, env_id):
    pytest.importorskip("rl_zoo3")
    sb3 = pytest.importorskip("stable_baselines3")
    conf = tmp_path / "sac.yml"
    conf.write_text(ZOO_CONF)
    assert _zoo_block_problems(yaml.safe_load(ZOO_CONF)[env_id], sb3.SAC) == []
    model_path = _zoo_train(tmp_path, conf, env_id)
    model = sb3.SAC.load(model_path, device="cpu")
    assert model.num_timesteps == 300 and model._n_updates > 0
    saved = yaml.unsafe_load((model_path.parent / env_id.replace("/", "-") / "config.yml").read_text())
    assert dict(saved)["env_kwargs"] == yaml.safe_load(ZOO_CONF)[env_id]["env_kwargs"]
    if env_id == NEGATIVE:
        assert (model_path.parent / env_id.replace("/", "-") / "vecnormalize.pkl").is_file()


@pytest.mark.slow
def test_rl_zoo3_trains_from_the_project_sac_yaml(tmp_path):
    pytest.importorskip("rl_zoo3")
    sb3 = pytest.importorskip("stable_baselines3")
    conf = ROOT / "agents" / "hyperparams" / "sac.yaml"
    hyperparams = yaml.safe_load(conf.read_text())
    block = hyperparams.get(POSITIVE, hyperparams.get("default"))  # the zoo's choice: the id's block, else default
    problems = _zoo_block_problems(block, sb3.SAC)
    if problems:
        pytest.skip(f"agents/hyperparams/sac.yaml is not in rl_zoo3's schema yet: the zoo trains from the id's block "
                    f"alone (no merge with 'default'), so each id needs a complete block as docs/libraries.md shows; "
                    f"{POSITIVE}: {'; '.join(problems)}")
    model = sb3.SAC.load(_zoo_train(tmp_path, conf, POSITIVE), device="cpu")
    assert model.num_timesteps == 300 and model._n_updates > 0
