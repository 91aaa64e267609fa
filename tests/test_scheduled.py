"""The noise-scheduled base of the residual agents (baselines/scheduled.py): which set it runs,
its feed-forward, and its errors."""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import baselines
from baselines.scheduled import _FLOW_SPEED_RAD_S_PER_M_S, HANDOVER_S, NOISE_TIME_CONSTANT_S
from svdp_gym.constants import CONTROL_PERIOD_S, ENV_ID_OF
from svdp_gym.protocol.rollout import evaluate
from svdp_gym.task.observation import INDEX, SCALES


def _weights(direction: str, sensor_noise: bool, periods: int = 400) -> np.ndarray:
    """The clean set's share over the first ``periods`` of a ramp episode."""
    env = gym.make(ENV_ID_OF[direction], trajectory="ramp", sensor_noise=sensor_noise)
    policy = baselines.make("scheduled", direction)
    obs, _ = env.reset(seed=3)
    weights = []
    for k in range(periods):
        action, state = policy.predict(obs, episode_start=np.array([k == 0]))
        weights.append(policy.controller.clean_weight(state)[0])
        obs, *_ = env.step(action)
    env.close()
    return np.array(weights)


@pytest.mark.parametrize("direction", ["positive", "negative", "full"])
def test_clean_sensor_hands_over_to_the_high_performance_set(direction):
    """Every episode starts on the conservative set; with a clean sensor the running noise
    estimate decays and the output moves to the high-performance set (blend on full) within
    about 1.4 time constants plus the handover, and stays there at rest."""
    weights = _weights(direction, sensor_noise=False)
    assert weights[0] == 0.0
    settled = int(np.argmax(weights == 1.0))
    assert weights[settled] == 1.0
    assert settled * CONTROL_PERIOD_S <= 1.5 * NOISE_TIME_CONSTANT_S + HANDOVER_S + 2 * CONTROL_PERIOD_S
    assert np.all(weights[settled:] == 1.0)


@pytest.mark.parametrize("direction", ["positive", "negative", "full"])
def test_noisy_sensor_stays_on_the_conservative_set(direction):
    assert np.all(_weights(direction, sensor_noise=True) == 0.0)


@pytest.mark.parametrize("direction", ["positive", "negative"])
def test_without_feed_forward_on_a_noisy_sensor_it_is_the_conservative_set(direction):
    """Gain 0 under noise: the same episode as the conservative set, figure for figure."""
    kwargs = {"trajectory": "quintic", "sensor_noise": True}
    scheduled = evaluate(baselines.make("scheduled", direction, feed_forward_gain=0.0), ENV_ID_OF[direction], kwargs,
                         seed=5).episodes[0].metrics
    conservative = evaluate(baselines.make("conservative", direction), ENV_ID_OF[direction], kwargs,
                            seed=5).episodes[0].metrics
    for key, value in conservative.items():
        assert scheduled[key] == pytest.approx(value, rel=1e-12, abs=1e-12), key


def test_feed_forward_is_the_piston_pump_flow():
    """At the first sample (conservative set only) the servo action exceeds the conservative
    set's by gain * A_p v_ref(t + 10 ms) / (D_p / 2 pi), in units of the servo limit."""
    rng = np.random.default_rng(0)
    obs = rng.uniform(-0.5, 0.5, (6, len(SCALES))).astype(np.float32)
    obs[:, INDEX["position"]] = 0.3
    starts = np.ones(6, bool)
    base, _ = baselines.make("conservative", "positive").predict(obs, episode_start=starts)
    scheduled, _ = baselines.make("scheduled", "positive", feed_forward_gain=0.7).predict(obs, episode_start=starts)
    limit = baselines.make("conservative", "positive").servo_limit_rad_s
    ahead = INDEX["reference_velocity_preview_10ms"]
    v_ref = obs[:, ahead].astype(np.float64) * SCALES[ahead]
    expected = np.clip(base[:, 0] + 0.7 * _FLOW_SPEED_RAD_S_PER_M_S * v_ref / limit, -1.0, 1.0)
    np.testing.assert_allclose(scheduled[:, 0], expected, atol=2e-6)
    np.testing.assert_array_equal(scheduled[:, 1], base[:, 1])


def test_a_batch_equals_its_rows():
    env = gym.make(ENV_ID_OF["positive"], trajectory="quintic", sensor_noise=True)
    obs, _ = env.reset(seed=0)
    rows = np.stack([obs, obs * 0.9, obs * 1.1]).astype(np.float32)
    batch = baselines.make("scheduled", "positive")
    singles = [baselines.make("scheduled", "positive") for _ in rows]
    for k in range(20):
        actions, _ = batch.predict(rows, episode_start=np.full(3, k == 0))
        for i, policy in enumerate(singles):
            np.testing.assert_array_equal(actions[i], policy.predict(rows[i], episode_start=np.array([k == 0]))[0])
        rows = rows + np.float32(1e-4) * k
    env.close()


@pytest.mark.parametrize("gain", [-0.1, 2.5, float("nan"), True, "1"])
def test_bad_feed_forward_gain(gain):
    with pytest.raises(ValueError, match="feed_forward_gain"):
        baselines.make("scheduled", "positive", feed_forward_gain=gain)
