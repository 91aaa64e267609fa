"""RLlib policies through the benchmark suites (examples/rllib_policy.py, rllib_ppo.py, rllib_sac.py).

RLlib pins its own Gymnasium, so this runs in the RLlib venv (.ci/rllib.sh); in the project's
venv, without ray[rllib], it skips. A PPO iteration of 400 env steps trains the policy the
in-process tests wrap; the example scripts run end to end in subprocesses, as a user runs them.
"""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("ray.rllib")

pytestmark = pytest.mark.distributed
import ray  # noqa: E402
from ray.rllib.algorithms.ppo import PPOConfig  # noqa: E402
from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig  # noqa: E402

from svdp_app import distributed as dist  # noqa: E402
from examples import rllib_policy as rp  # noqa: E402
from svdp_gym import protocol as bm  # noqa: E402
from svdp_gym.protocol.rollout import rollout  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
RESOLVER = "examples.rllib_policy:resolve_rllib_policy"
"""The resolver by a name that pool workers and Ray workers (which get the driver's working
directory on their path) import from the repository root."""
ENV_CONFIG = {"action_repeat": 20, "reward": {"velocity_error_scale_m_s": 0.05}}
CASES = ["positive/thesis_quintic/nominal", "negative/thesis_quintic/nominal"]


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A PPO algorithm after one iteration on the positive id, and its checkpoint."""
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    config = (PPOConfig().environment(rp.ENV_OF["positive"], env_config=ENV_CONFIG)
              .env_runners(num_env_runners=0)
              .training(train_batch_size_per_learner=400, minibatch_size=100, num_epochs=1)
              .rl_module(model_config=DefaultModelConfig(fcnet_hiddens=[32, 32]))
              .debugging(seed=0))
    algo = config.build_algo()
    algo.train()
    path = rp.save_policy(algo, tmp_path_factory.mktemp("ppo") / "checkpoint", rp.ENV_OF["positive"], ENV_CONFIG)
    yield algo, path
    algo.stop()
    ray.shutdown()


def _observations(n: int = 64) -> np.ndarray:
    env = gym.make("svdp_gym/SvDP-Positive-v0")
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    rows = [obs]
    for _ in range(n - 1):
        obs, *_ = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
        rows.append(obs)
    return np.array(rows, dtype=np.float32)


@pytest.mark.slow
def test_checkpointed_policy_acts_as_the_trained_module(trained):
    """The checkpoint's module gives the live module's deterministic actions, one observation at a
    time as in a batch, within the env's action bounds."""
    algo, path = trained
    obs = _observations()
    live = rp.RLlibPolicy(algo.get_module(), algo.config.normalize_actions, algo.config.clip_actions)
    restored = rp.load_policy(path).model
    batch, _ = restored.predict(obs)
    assert batch.shape == (len(obs), 2) and np.all(np.abs(batch) <= 1.0)
    np.testing.assert_array_equal(batch, live.predict(obs)[0])
    np.testing.assert_allclose(np.array([restored.predict(o)[0] for o in obs]), batch, rtol=0, atol=1e-6)
    assert np.ptp(batch, axis=0).max() > 1e-3  # the observations matter: not a constant action
    # stochastic sampling is what exploration does; deterministic is the distribution's mode
    sampled, _ = restored.predict(obs, deterministic=False)
    assert not np.allclose(sampled, batch)


@pytest.mark.slow
def test_policy_runs_the_suite_like_a_rollout(trained, tmp_path):
    """In the suite the RLlib policy acts every action_repeat periods of the 1 ms env and gives the
    figures of a plain rollout; it is n/a on the other direction; Ray tasks give the same report."""
    _, path = trained
    meta = json.loads((path / rp.METADATA).read_text())
    assert (meta["direction"], meta["action_repeat"], meta["env_config"]) == ("positive", 20, ENV_CONFIG)
    policy = rp.resolve_rllib_policy(str(path), "positive")
    assert policy.action_repeat == 20 and rp.resolve_rllib_policy(str(path), "negative") is None
    suite = dist.suite_subset("test", None, CASES)
    specs = {"conservative": "conservative", "ppo": str(path)}
    report = bm.run_suite(specs, suite, workers=2, progress=False, resolver=RESOLVER)
    ppo = report["policies"]["ppo"]["cases"]
    assert ppo["negative/thesis_quintic/nominal"]["metrics"] is None
    case = suite.cases[0]
    direct = rollout(rp.load_policy(path), gym.make(case.env_id, **case.env_kwargs), case.seeds[0])
    assert ppo[case.name]["episodes"][0]["rms_velocity_error_mm_s"] == direct.metrics["rms_velocity_error_mm_s"]
    assert report["policies"]["ppo"]["aggregate"]["rms_velocity_error_ratio_geomean"]["mean"] > 1.0
    on_ray = dist.run_suite_on_ray(specs, suite, progress=False, resolver=RESOLVER)
    assert json.dumps(on_ray, sort_keys=True) == json.dumps(report, sort_keys=True)


@pytest.mark.slow
@pytest.mark.parametrize("script, args", [
    ("rllib_ppo.py", ["--batch", "400", "--epochs", "1"]),
    ("rllib_sac.py", ["--fragment", "300", "--learning-starts", "200"]),
])
def test_example_trains_and_reports_through_the_benchmark(script, args, tmp_path):
    """The example scripts on an embedded Ray: one (PPO) / two (SAC) iterations, a checkpoint, the
    test-suite report of the policy beside the conservative baseline."""
    out = tmp_path / "out"
    iterations = "1" if script == "rllib_ppo.py" else "2"
    proc = subprocess.run([sys.executable, f"examples/{script}", "--ray-cpus", "2", "--iterations", iterations,
                           "--env-config", "{action_repeat: 20}", "--suite-cases", CASES[0], "--out", str(out), *args],
                          cwd=ROOT, capture_output=True, text=True, timeout=400)
    assert proc.returncode == 0, proc.stderr[-4000:]
    report = json.loads((out / "benchmark.json").read_text())
    name = f"rllib_{script[6:9]}"
    assert list(report["policies"]) == ["conservative", name] and report["suite"] == "test"
    episode = report["policies"][name]["cases"][CASES[0]]["episodes"][0]
    assert episode["seed"] == bm.TEST_SEEDS.start and np.isfinite(episode["rms_velocity_error_mm_s"])
    assert report["rllib"]["iterations"] == int(iterations)
    assert json.loads((out / "checkpoint" / rp.METADATA).read_text())["algo"] == script[6:9].upper()
    assert (out / "benchmark.md").exists() and (out / "benchmark.png").exists()
