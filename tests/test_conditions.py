"""The lab preset (svdp_gym.task.conditions): a valid env, the documented sensor noise level."""
from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import svdp_gym  # noqa: F401  (registers the env ids)
from svdp_gym.task import sensors as se
from svdp_gym.task.conditions import LAB, LAB_FILTER_CUTOFF_RAD_S, LAB_NOISE_STD_M, LabConditions, lab_env_kwargs
from svdp_gym.plant.parameters import NOMINAL
from svdp_gym.task.trajectories import quintic


def test_preset_builds_a_valid_env_with_the_documented_choices():
    kwargs = lab_env_kwargs()
    assert set(kwargs) == {"params", "sensor_noise"}
    env = gym.make("svdp_gym/SvDP-Negative-v0", **kwargs).unwrapped
    assert env.params.servo_natural_frequency_rad_s == pytest.approx(2.0 * math.pi * 80.0)  # section 2.2.1, loaded
    assert env.params.servo_damping == 0.65
    assert env.params.air_release == 1.0  # the fluid with free air released and absorbed (docs/lab.md)
    # every other parameter stays nominal
    changed = {f for f in vars(NOMINAL) if getattr(env.params, f) != getattr(NOMINAL, f)}
    assert changed == {"servo_natural_frequency_rad_s", "servo_damping", "air_release"}
    config = env.sensor_config
    assert (config.velocity_source, config.velocity_filter_cutoff_rad_s) == ("sa2", LAB_FILTER_CUTOFF_RAD_S)
    assert config.position_noise_std_m == LAB_NOISE_STD_M
    obs, _ = env.reset(seed=0)
    for _ in range(50):
        obs, reward, terminated, truncated, _ = env.step(np.array([-0.5, -1.0], dtype=np.float32))
    assert env.observation_space.contains(obs) and not terminated and -1.0 <= reward <= 1.0
    assert lab_env_kwargs() is not kwargs and lab_env_kwargs() == kwargs  # a fresh dict per call


def test_preset_noise_gives_the_rigs_5_8_mm_s_through_sa2_and_the_filter():
    """Section 8.2's 5.8 mm/s rms estimate error, open loop on quintic(+1) (measured 5.63-5.78
    mm/s on seeds 0-2; bound +-0.6 mm/s as for the unfiltered calibration)."""
    config = LAB.sensor_config()
    for seed in (0, 1, 2):
        rms = se.sa2_velocity_rms_error(LAB.position_noise_std_m, quintic(1), config, seed=seed)
        assert rms == pytest.approx(se.SA2_TARGET_RMS_M_S, abs=0.6e-3)
    assert se.calibrate_noise_std(config=config) == pytest.approx(LAB_NOISE_STD_M, rel=0.02)
    # the same noise without the filter is far noisier: the filter is what the 5.8 mm/s assumes
    unfiltered = se.sa2_velocity_rms_error(LAB_NOISE_STD_M, quintic(1), se.SensorConfig(), seed=0)
    assert unfiltered > 2.0 * se.SA2_TARGET_RMS_M_S  # measured 14.5 mm/s


@pytest.mark.slow
def test_preset_estimate_in_the_closed_loop_has_the_documented_error():
    """The conservative positive controller on its quintic in the preset: the velocity it is fed
    is off the true one by the rig's 5.8 mm/s over the evaluation window (measured 5.75 mm/s
    on seed 0, 5.55-5.79 on seeds 0-2, with the air-release fluid; bound +-0.6 mm/s)."""
    import baselines
    from svdp_gym.protocol.rollout import rollout

    env = gym.make("svdp_gym/SvDP-Positive-v0", **lab_env_kwargs())
    trace = rollout(baselines.make("conservative", "positive"), env, 0, record=True).trace
    start, stop = env.unwrapped.trajectory.evaluation_window
    error = (trace["measured_velocity_m_s"] - trace["piston_velocity_m_s"])[start - 1:stop - 1]
    assert float(np.sqrt(np.mean(error**2))) == pytest.approx(se.SA2_TARGET_RMS_M_S, abs=0.6e-3)


def test_lab_conditions_without_air_release_keep_the_thesis_fluid():
    assert LabConditions(air_release=False).params().air_release == 0.0
    assert LabConditions(air_release=np.bool_(True)).air_release is True
    with pytest.raises(TypeError, match="air_release"):
        LabConditions(air_release=1)


def test_lab_conditions_validate_and_take_numpy_scalars():
    custom = LabConditions(servo_natural_frequency_hz=np.float32(90.0), velocity_filter_cutoff_rad_s=np.int64(0))
    assert type(custom.servo_natural_frequency_hz) is float and custom.sensor_config().velocity_filter_cutoff_rad_s == 0.0
    assert custom.params(NOMINAL).servo_natural_frequency_rad_s == pytest.approx(2.0 * math.pi * 90.0)
    for change, exc, name in [({"servo_damping": -0.65}, ValueError, "servo_damping"),
                              ({"servo_natural_frequency_hz": 1e5}, ValueError, "servo_natural_frequency_hz"),
                              ({"position_noise_std_m": math.nan}, ValueError, "position_noise_std_m"),
                              ({"velocity_filter_cutoff_rad_s": 0.5}, ValueError, "velocity_filter_cutoff_rad_s"),
                              ({"sa2_delta_m_s2": "2"}, TypeError, "sa2_delta_m_s2")]:
        with pytest.raises(exc, match=name):
            LabConditions(**change)
    with pytest.raises(TypeError, match="base"):
        LAB.params({"servo_damping": 0.5})


def test_lab_trajectory_from_the_other_start_is_evaluated_on_the_directions_stroke():
    """Section 8.3.1's positive controller on the trajectory from 650 mm: the window is the
    second, positive stroke (plus the final dwell), as the lab reports only that part."""
    from svdp_gym.task.trajectories import ramp

    for build in (quintic, ramp):
        other = build(1, start="650mm")
        start, stop = other.evaluation_window
        assert other.position_m[0] == pytest.approx(0.650) and other.name.endswith("_from_650mm")
        assert other.velocity_m_s[:start].max() <= 0.0 < other.velocity_m_s[start:].max()
        assert stop == len(other) and other.position_m[-1] == pytest.approx(0.650)
        assert build(-1, start="650mm") == build(-1)
    with pytest.raises(ValueError, match="start"):
        quintic(1, start="0mm")
    env = gym.make("svdp_gym/SvDP-Positive-v0", trajectory=quintic(1, start="650mm"), **lab_env_kwargs()).unwrapped
    assert env.trajectory.evaluation_window == quintic(1, start="650mm").evaluation_window
