"""SA2 velocity estimator (eq. 8.5) and the position-noise calibration of section 8.2."""
from __future__ import annotations

import copy
import math
import pickle

import numpy as np
import pytest

from svdp_gym.task import sensors as se
from svdp_gym.task.trajectories import quintic, ramp


def _run(sa2, positions):
    return np.array([sa2.update(float(x)) for x in positions])


def test_tracks_ramp_exactly_without_noise():
    t = np.arange(3000) * 1e-3
    sa2 = se.SA2Differentiator(se.SensorConfig(position_noise_std_m=0.0), 0.2)
    est = _run(sa2, 0.2 + 0.15 * t)
    # converges in finite time, then only the 1 ms discretisation chatter is left
    assert np.abs(est[500:] - 0.15).max() < 5e-3
    assert abs(est[500:].mean() - 0.15) < 1e-4


def test_tracks_sine_without_noise():
    t = np.arange(5000) * 1e-3
    w = 2.0 * np.pi * 0.5
    x = 0.4 + 0.1 * np.sin(w * t)  # peak acceleration 0.99 m/s^2 < delta
    sa2 = se.SA2Differentiator(se.SensorConfig(), 0.4)
    est = _run(sa2, x)
    err = est[1000:] - 0.1 * w * np.cos(w * t[1000:])
    assert np.sqrt(np.mean(err**2)) < 2.5e-3
    assert np.abs(err).max() < 8e-3


def test_noise_free_error_on_reference_trajectories():
    assert se.sa2_velocity_rms_error(0.0, quintic(1)) < 2e-3
    assert se.sa2_velocity_rms_error(0.0, quintic(-1)) < 2e-3
    assert se.sa2_velocity_rms_error(0.0, ramp(1)) < 2e-2  # slew-limited at the velocity steps


def test_calibration_figure():
    """The stored std reproduces the rig's 5.8 mm/s rms SA2 error on quintic(+1)."""
    for seed in (0, 1, 2):
        rms = se.sa2_velocity_rms_error(se.SA2_CALIBRATED_NOISE_STD_M, quintic(1), seed=seed)
        assert rms == pytest.approx(se.SA2_TARGET_RMS_M_S, abs=0.6e-3)
    std = se.calibrate_noise_std()
    assert std == pytest.approx(se.SA2_CALIBRATED_NOISE_STD_M, rel=0.02)
    assert se.SensorConfig().position_noise_std_m == se.SA2_CALIBRATED_NOISE_STD_M


def test_state_pickle_and_deepcopy_continue_identically():
    rng = np.random.default_rng(3)
    sensor = se.PositionSensor()
    sensor.reset(0.1)
    q = quintic(1)
    for k in range(1500):
        sensor.measure(q.position_m[k], q.velocity_m_s[k], rng)
    clones = [pickle.loads(pickle.dumps((sensor, rng))), copy.deepcopy((sensor, rng))]
    ref = [sensor.measure(q.position_m[k], q.velocity_m_s[k], rng) for k in range(1500, 1600)]
    for s2, r2 in clones:
        assert [s2.measure(q.position_m[k], q.velocity_m_s[k], r2) for k in range(1500, 1600)] == ref
    sa2 = sensor.sa2
    saved = sa2.state()
    a = [sa2.update(0.3) for _ in range(5)]
    sa2.set_state(saved)
    assert [sa2.update(0.3) for _ in range(5)] == a
    assert pickle.loads(pickle.dumps(sa2)).state() == sa2.state()


def test_sensor_modes():
    rng = np.random.default_rng(0)
    ideal = se.PositionSensor(se.SensorConfig.ideal())
    ideal.reset(0.2)
    assert ideal.measure(0.2, 0.05, rng) == (0.2, 0.05)
    quiet = se.PositionSensor(se.SensorConfig(position_noise_std_m=0.0))
    quiet.reset(0.2)
    x, v = quiet.measure(0.2, 0.05, rng)
    assert x == 0.2 and v == 0.0  # SA2 at rest on an unchanged position
    noisy = se.PositionSensor()
    noisy.reset(0.2)
    xs = np.array([noisy.measure(0.2, 0.0, rng)[0] for _ in range(20000)])
    assert np.std(xs) == pytest.approx(se.SA2_CALIBRATED_NOISE_STD_M, rel=0.05)


def test_bad_input():
    with pytest.raises(ValueError, match="position_noise_std_m"):
        se.SensorConfig(position_noise_std_m=-1e-6)
    with pytest.raises(ValueError, match="delta_m_s2"):
        se.SensorConfig(delta_m_s2=0.0)
    with pytest.raises(TypeError, match="delta_m_s2"):
        se.SensorConfig(delta_m_s2="2")
    with pytest.raises(ValueError, match="sample_time_s"):
        se.SensorConfig(sample_time_s=math.inf)
    with pytest.raises(ValueError, match="velocity_source"):
        se.SensorConfig(velocity_source="kalman")
    with pytest.raises(TypeError, match="config"):
        se.SA2Differentiator({"delta_m_s2": 2.0})
    sa2 = se.SA2Differentiator()
    with pytest.raises(ValueError, match="position_m"):
        sa2.reset(math.nan)
    with pytest.raises(ValueError, match="measured_position_m"):
        sa2.update(math.nan)
    with pytest.raises(ValueError, match="target_rms_m_s"):
        se.calibrate_noise_std(1e-4)  # below the noise-free chatter
    with pytest.raises(TypeError, match="trajectory"):
        se.sa2_velocity_rms_error(1e-5, trajectory=[0.1, 0.2])


def test_velocity_low_pass_is_the_tustin_image_of_the_second_order_filter():
    """Section 8.2's 500 rad/s second-order low-pass, discretised with eq. (8.1) at 1 ms."""
    from scipy import signal

    w, zeta = 500.0, 1.0 / math.sqrt(2.0)
    lowpass = se.LowPass2(w, zeta)
    x = np.random.default_rng(0).standard_normal(400)
    y = [lowpass.update(float(v)) for v in x]
    b, a = signal.bilinear([w * w], [1.0, 2.0 * zeta * w, w * w], fs=1.0 / se.CONTROL_PERIOD_S)
    np.testing.assert_allclose(y, signal.lfilter(b, a, x), rtol=0, atol=1e-12)
    lowpass.reset(0.2)  # steady state: a constant input passes unchanged from the first sample
    assert [lowpass.update(0.2) for _ in range(3)] == pytest.approx([0.2] * 3, abs=1e-15)
    with pytest.raises(ValueError, match="cutoff_rad_s"):
        se.LowPass2(4000.0, zeta)  # above the 3142 rad/s Nyquist frequency


def test_filtered_sensor_state_continues_identically_and_smooths_the_estimate():
    config = se.SensorConfig(velocity_filter_cutoff_rad_s=500.0)
    rng = np.random.default_rng(5)
    sensor = se.PositionSensor(config)
    sensor.reset(0.1, 0.0)
    q = quintic(1)
    for k in range(1200):
        sensor.measure(q.position_m[k], q.velocity_m_s[k], rng)
    clones = [pickle.loads(pickle.dumps((sensor, rng))), copy.deepcopy((sensor, rng))]
    ref = [sensor.measure(q.position_m[k], q.velocity_m_s[k], rng) for k in range(1200, 1300)]
    for s2, r2 in clones:
        assert [s2.measure(q.position_m[k], q.velocity_m_s[k], r2) for k in range(1200, 1300)] == ref
    # same noise, same seed: the filter takes SA2's error from 14.5 to 5.8 mm/s (measured; bounds 12 and 7)
    std = 5.9e-5
    raw = se.sa2_velocity_rms_error(std, q, se.SensorConfig(), seed=0)
    smooth = se.sa2_velocity_rms_error(std, q, config, seed=0)
    assert raw > 12e-3 and smooth < 7e-3
