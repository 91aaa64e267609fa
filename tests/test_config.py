"""Plain-dict configuration: every config object round-trips through a dict, and the env takes dicts."""
from __future__ import annotations

import copy
import json

import gymnasium as gym
import numpy as np
import pytest
import yaml

import svdp_gym  # noqa: F401
from svdp_gym.plain import asdict, from_plain
from svdp_gym.plant.parameters import RandomizationRanges, SvdpParameters
from svdp_gym.task.reward import RewardConfig
from svdp_gym.task.sensors import SensorConfig

CONFIGS = (SvdpParameters(), RandomizationRanges(), SensorConfig(), RewardConfig(pressure_weight_per_bar=0.2))


@pytest.mark.parametrize("config", CONFIGS, ids=lambda c: type(c).__name__)
def test_asdict_round_trips_through_yaml_and_json(config):
    plain = asdict(config)
    assert from_plain(type(config), yaml.safe_load(yaml.safe_dump(plain))) == config
    assert from_plain(type(config), json.loads(json.dumps(plain))) == config


def test_unknown_keys_are_named_with_the_accepted_ones():
    with pytest.raises(ValueError, match=r"reward has unknown keys \['weight'\]; accepted keys: \['action_rate_scale_per_s'"):
        gym.make("svdp_gym/SvDP-Positive-v0", reward={"weight": 1.0})
    with pytest.raises(TypeError, match="randomize must be .*a RandomizationRanges or a dict"):
        gym.make("svdp_gym/SvDP-Positive-v0", randomize="yes")


def test_dict_kwargs_give_the_same_env_as_objects():
    kwargs = dict(reward={"pressure_weight_per_bar": 0.1}, sensor_noise={"delta_m_s2": 3},
                  randomize={"servo_damping": [0.4, 0.5]}, params={"coulomb_friction_n": np.float32(400.0)})
    a = gym.make("svdp_gym/SvDP-Negative-v0", **kwargs).unwrapped
    b = gym.make("svdp_gym/SvDP-Negative-v0", reward=RewardConfig(pressure_weight_per_bar=0.1),
                 sensor_noise=SensorConfig(delta_m_s2=3.0), randomize=RandomizationRanges(servo_damping=(0.4, 0.5)),
                 params=SvdpParameters(coulomb_friction_n=400.0)).unwrapped
    assert (a.reward_config, a.sensor_config, a.randomization, a.base_params) == (
        b.reward_config, b.sensor_config, b.randomization, b.base_params)
    obs_a, _ = a.reset(seed=3)
    obs_b, _ = b.reset(seed=3)
    np.testing.assert_array_equal(obs_a, obs_b)


def test_numpy_scalars_are_accepted_where_floats_are():
    assert RewardConfig(velocity_error_scale_m_s=np.float32(0.05)).velocity_error_scale_m_s == pytest.approx(0.05)
    assert type(RewardConfig(pressure_limit_bar=np.int64(20)).pressure_limit_bar) is float


@pytest.mark.parametrize("options", [{"x": 1}, "a", [1]])
def test_unknown_reset_options_raise_and_leave_the_env_untouched(options):
    env = gym.make("svdp_gym/SvDP-Negative-v0", sensor_noise=True).unwrapped
    env.reset(seed=0)
    env.step(np.array([-0.3, 0.0], dtype=np.float32))
    before = copy.deepcopy(env)
    with pytest.raises(ValueError, match="options must be None or an empty dict"):
        env.reset(options=options)
    action = np.array([-0.5, 0.2], dtype=np.float32)
    np.testing.assert_array_equal(env.step(action)[0], before.step(action)[0])


@pytest.mark.parametrize("bad", [[True, False], np.array([True, False]), [np.bool_(True), 0.0]])
def test_boolean_actions_raise(bad):
    env = gym.make("svdp_gym/SvDP-Positive-v0").unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match="not booleans"):
        env.step(bad)


def test_module_prefixed_id_works_in_a_fresh_interpreter():
    """Gymnasium >= 1.0 has no plugin entry points: "svdp_gym:<id>" makes gym.make import the package
    (what RLlib workers, rl-zoo3 and subprocess vector envs need)."""
    import subprocess
    import sys
    code = ("import gymnasium as gym, sys; assert 'svdp_gym' not in sys.modules; "
            "env = gym.make('svdp_gym:svdp_gym/SvDP-Positive-v0', reward={'pressure_weight_per_bar': 0.1}); "
            "env.reset(seed=0); print(env.unwrapped.reward_config.pressure_weight_per_bar)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "0.1"


def test_lab_conditions_preset_and_overrides():
    from svdp_gym.task.conditions import lab_env_kwargs
    lab = gym.make("svdp_gym/SvDP-Positive-v0", conditions="lab").unwrapped
    preset = lab_env_kwargs()
    assert lab.base_params == preset["params"] and lab.sensor_config == preset["sensor_noise"]
    ideal = gym.make("svdp_gym/SvDP-Positive-v0", conditions="lab", sensor_noise=False).unwrapped
    assert ideal.base_params == preset["params"] and ideal.sensor_config == SensorConfig.ideal()
    with pytest.raises(ValueError, match="conditions must be None or one of \\['lab'\\]"):
        gym.make("svdp_gym/SvDP-Positive-v0", conditions="rig")
