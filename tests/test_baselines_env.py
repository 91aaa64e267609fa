"""Thesis baselines in the nonlinear env: SB3 compatibility, the servo limit, acceptance vs
the thesis' simulated figures (sections 7.1.3, 7.2.5, 7.3.2, 7.3.3; +-30 %), full-trajectory
runs and the section 8.2 noise/chatter finding. The figures are printed by
``python -m studies.thesis_acceptance``.

The causes of the figures that miss the +-30 % band are worked out in docs/baselines.md;
those checks are xfail (not loosened) with the short reason below.
"""
from __future__ import annotations

import math
from dataclasses import replace
from functools import lru_cache

import gymnasium as gym
import numpy as np
import pytest

import baselines
from baselines.controllers import CascadeController
from baselines.designs import CONTROLLER_DESIGNS
from baselines.policy import observation_signals
from studies.linear_closed_loop import linear_quintic_errors
from studies.thesis_acceptance import THESIS, TOLERANCE, chatter
from svdp_gym.constants import CONTROL_PERIOD_S, ENV_ID_OF
from svdp_gym.protocol.rollout import evaluate
from svdp_gym.plant.parameters import RPM_TO_RAD_S, SvdpParameters

DIRECTIONAL = [(f, d) for f in ("conservative", "high_performance") for d in ("positive", "negative")]
FULL = ["blended", "conservative", "high_performance"]


@lru_cache(maxsize=None)
def _result(family: str, direction: str, trajectory: str):
    return evaluate(baselines.make(family, direction), ENV_ID_OF[direction], {"trajectory": trajectory},
                    record_first=False)


# ----------------------------------------------------------------------------- SB3 API

@pytest.mark.parametrize("family,direction", DIRECTIONAL + [(f, "full") for f in FULL])
def test_evaluate_policy_of_sb3_runs_every_baseline(family, direction):
    sb3_eval = pytest.importorskip("stable_baselines3.common.evaluation")
    monitor = pytest.importorskip("stable_baselines3.common.monitor")
    env = monitor.Monitor(gym.make(ENV_ID_OF[direction]))
    env.reset(seed=0)
    policy = baselines.make(family, direction)
    rewards, lengths = sb3_eval.evaluate_policy(policy, env, n_eval_episodes=1, deterministic=True,
                                                return_episode_rewards=True)
    env.close()
    ours = _result(family, direction, "quintic").episodes[0]
    assert lengths == [ours.length]
    # same deterministic episode through SB3's VecEnv loop and through svdp_gym.protocol.rollout
    assert rewards[0] == pytest.approx(ours.episode_return, rel=1e-6, abs=1e-6)


# ----------------------------------------------------------------------------- episodes

@pytest.mark.parametrize("trajectory", ["quintic", "ramp"])
@pytest.mark.parametrize("family,direction", DIRECTIONAL + [(f, "full") for f in FULL])
def test_episode_metrics_finite_and_no_termination(family, direction, trajectory):
    res = _result(family, direction, trajectory)
    ep = res.episodes[0]
    assert ep.metrics, "episode_metrics missing"
    for key, value in ep.metrics.items():
        assert math.isfinite(value), key
    assert not ep.terminated
    assert ep.metrics["window_duration_s"] > 3.0


@pytest.mark.parametrize("trajectory", ["quintic", "ramp"])
def test_blended_runs_whole_full_trajectory(trajectory):
    env = gym.make(ENV_ID_OF["full"], trajectory=trajectory)
    n = len(env.unwrapped.trajectory)
    env.close()
    ep = _result("blended", "full", trajectory).episodes[0]
    assert not ep.terminated and ep.length == n
    assert ep.metrics["window_duration_s"] == pytest.approx(n * CONTROL_PERIOD_S, abs=2 * CONTROL_PERIOD_S)
    # both strokes as well as the switched HP pair: measured 0.92 mm/s (quintic), 14.66 mm/s (ramp)
    limit = 1.2 if trajectory == "quintic" else 16.5
    assert ep.metrics["rms_velocity_error_mm_s"] < limit


# ----------------------------------------------------------------------------- servo limit

def test_user_set_servo_limit_reaches_the_plant_unscaled():
    """With a lower servo limit the plant receives exactly the controller's limited command.

    The cons+ set saturates on the positive ramp; at 2000 rpm the saturated reference must be
    2000 rpm, not 2000 x 2000/3000 rpm as a policy scaling by the nominal limit would send.
    """
    limit = 2000.0 * RPM_TO_RAD_S
    env = gym.make(ENV_ID_OF["positive"], trajectory="ramp",
                   params=replace(SvdpParameters(), servo_speed_limit_rad_s=limit))
    base = env.unwrapped
    received = []
    advance = base.plant.advance_period

    def spy(servo_ref, *args):
        received.append(servo_ref)
        return advance(servo_ref, *args)

    base.plant.advance_period = spy
    obs, _ = env.reset(seed=0)
    assert base.servo_speed_limit_rad_s == limit
    policy = baselines.make("conservative", "positive")
    policy.set_servo_limit(base.servo_speed_limit_rad_s)
    reference = CascadeController(CONTROLLER_DESIGNS["conservative_positive"])
    state = reference.initial_state(1)
    commanded = []
    done, start = False, True
    while not done:
        signals = observation_signals(obs[None, :])
        if start:
            reference.start(signals, np.ones(1, dtype=bool), state)
        servo, _, state = reference.step(signals, state, limit)
        commanded.append(servo[0])
        action, _ = policy.predict(obs, episode_start=[start])
        start = False
        obs, _, terminated, truncated, _ = env.step(action)
        done = terminated or truncated
    env.close()
    received, commanded = np.array(received), np.array(commanded)
    np.testing.assert_allclose(received, commanded, rtol=1e-6, atol=1e-4)  # float32 action
    assert np.max(np.abs(received)) == pytest.approx(limit, rel=1e-6)
    assert np.mean(np.abs(received) >= limit * (1.0 - 1e-6)) > 0.05  # saturated for a while


# ----------------------------------------------------------------------------- acceptance

# Checks that miss +-30 % in this env, with the measured ratio (python -m studies.thesis_acceptance)
# and the cause worked out in docs/baselines.md.
_FAST_LOOPS = ("equals the thesis' own linear closed loop on eq. 5.26/5.27 (5.37 / 1.14 / 0.44 mm/s for "
               "cons- / HP+ / HP-, python -m studies.thesis_design); the thesis' nonlinear runs carry 1.5-2.9x that")
_POSITION = ("position error above the thesis' while the velocity error is equal or below; the linear model "
             "gives the same position errors, no blend time fits the thesis' e_x/e_v ratio")
_PRESSURE = ("p_p rises slowly over the stroke here, so the window rms includes the unpressurised start; "
             "after p_p first reaches 25 bar the error is 6.1 / 8.4 bar (quintic / ramp)")
XFAIL = {
    ("conservative", "negative", "quintic", "rms_velocity_error_mm_s"): "0.69x (5.49 mm/s): " + _FAST_LOOPS,
    ("high_performance", "positive", "quintic", "rms_velocity_error_mm_s"): "0.46x (1.12 mm/s): " + _FAST_LOOPS,
    ("high_performance", "negative", "quintic", "rms_velocity_error_mm_s"): "0.44x (0.55 mm/s): " + _FAST_LOOPS,
    ("conservative", "positive", "quintic", "rms_position_error_mm"): "1.36x (3.66 mm): " + _POSITION,
    ("conservative", "negative", "quintic", "rms_position_error_mm"): "1.32x (1.28 mm): " + _POSITION,
    ("conservative", "negative", "ramp", "rms_position_error_mm"): "1.34x (3.30 mm): " + _POSITION,
    ("high_performance", "positive", "quintic", "rms_position_error_mm"): "1.57x (0.297 mm): " + _POSITION,
    ("high_performance", "negative", "quintic", "rms_position_error_mm"): "1.53x (0.107 mm): " + _POSITION,
    ("conservative", "negative", "quintic", "rms_p_piston_error_to_25bar_bar"): "3.42x (12.8 bar): " + _PRESSURE,
    ("conservative", "negative", "ramp", "rms_p_piston_error_to_25bar_bar"): "2.67x (10.2 bar): " + _PRESSURE,
}
RMS_KEYS = ("rms_velocity_error_mm_s", "rms_position_error_mm", "rms_p_piston_error_to_25bar_bar")
CASES = [
    pytest.param(f, d, t, key, figures[key], id=f"{f}-{d}-{t}-{key}",
                 marks=[pytest.mark.xfail(reason=XFAIL[(f, d, t, key)], strict=True)]
                 if (f, d, t, key) in XFAIL else [])
    for (f, d, t), figures in THESIS.items() for key in RMS_KEYS if key in figures
]


@pytest.mark.parametrize("family,direction,trajectory,key,published", CASES)
def test_rms_figure_within_30_percent_of_thesis(family, direction, trajectory, key, published):
    value = _result(family, direction, trajectory).mean()[key]
    assert abs(value / published - 1.0) <= TOLERANCE, f"{value:.3f} vs thesis {published} ({value / published:.2f}x)"


def test_fast_loops_are_below_not_above_the_thesis():
    """The documented deviation has a direction: the env is *better* than the thesis' runs,
    never worse (a bug making the controllers perform badly would show up here)."""
    for family, direction in DIRECTIONAL:
        value = _result(family, direction, "quintic").mean()["rms_velocity_error_mm_s"]
        assert value <= (1.0 + TOLERANCE) * THESIS[(family, direction, "quintic")]["rms_velocity_error_mm_s"]


@pytest.mark.parametrize("family,direction,low,high", [
    ("conservative", "positive", 0.95, 1.15), ("conservative", "negative", 0.92, 1.12),
    ("high_performance", "positive", 0.88, 1.08), ("high_performance", "negative", 1.1, 1.4)])
def test_env_quintic_errors_track_the_thesis_linear_model(family, direction, low, high):
    """env / linear closed loop (eq. 5.26, 5.27, same discrete controller, stroke + 1 s dwell):
    measured 1.045 (cons+), 1.02 (cons-), 0.98 (HP+), 1.25 (HP-)."""
    env = _result(family, direction, "quintic").mean()["rms_velocity_error_mm_s"]
    linear = linear_quintic_errors(CONTROLLER_DESIGNS[f"{family}_{direction}"])["rms_velocity_error_mm_s"]
    assert low <= env / linear <= high, f"env {env:.3f} vs linear {linear:.3f} mm/s"


# ----------------------------------------------------------------------------- section 8.2

@lru_cache(maxsize=None)
def _chatter(family: str, direction: str) -> dict:
    return chatter(family, direction)


@pytest.mark.parametrize("direction", ["positive", "negative"])
def test_high_performance_chatters_with_sa2_noise_conservative_does_not(direction):
    cons = _chatter("conservative", direction)
    hp = _chatter("high_performance", direction)
    # the calibrated noise gives the thesis' 5.8 mm/s SA2 error on the noise-free motion (measured 5.83-5.85) ...
    for row in (cons, hp):
        assert row["open_loop_estimate_mm_s"] == pytest.approx(5.8, rel=0.03)
    # ... which K_p turns into section 8.2's ~166 rpm (HP+: 3000 x 5.8e-3 m/s = 166 rpm; HP-: 2750 x 5.8e-3
    # = 152 rpm); measured 167 / 153 rpm
    assert hp["open_loop_chatter_rpm"] == pytest.approx(166.0 if direction == "positive" else 152.0, rel=0.03)
    # in closed loop the HP command chatters by ~250 rpm (high-pass, measured 248 / 251), the conservative one
    # by 2 rpm in all
    assert 190.0 <= hp["highpass_noisy_rpm"] <= 320.0
    assert hp["chatter_rpm"] > 30.0 * cons["chatter_rpm"]
    assert cons["chatter_rpm"] < 10.0
    # the conservative set keeps tracking (measured +0.2 / +0.5 %), the HP set's error grows 33x / 64x
    assert cons["v_noisy"] <= 1.03 * cons["v_clean"]
    assert hp["v_noisy"] > 20.0 * hp["v_clean"]
    assert cons["terminated"] == "no" and hp["terminated"] == "no"
