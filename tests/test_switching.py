"""The 1 kHz integrator on switching inputs, the inputs an RL agent gives (svdp_gym.plant.integrator).

Bang-bang servo commands (+-3000 rpm, a random sign every switching period) with the valve shut
or toggled, against the Radau reference on the same right-hand side; the end-stop rebound; and
the pressures under random and bang-bang inputs, plant and env. ``python
benchmarks/switching_accuracy.py`` prints the whole table these tests sample.
"""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import svdp_gym
from svdp_gym.plant import analysis
from svdp_gym import plant as pl
from svdp_gym.plant.parameters import SvdpParameters

BAR = 1e5
P = SvdpParameters()
W_MAX = P.servo_speed_limit_rad_s
VACUUM_PA = -P.atmospheric_pressure_pa  # absolute vacuum, gauge


@pytest.fixture(scope="module")
def model() -> pl.PlantModel:
    return pl.compile_model(P)


def bang_bang_segments(period_ms: int, valve: bool, seed: int, duration_s: float = 1.0):
    return analysis.bang_bang_segments(period_ms, valve, seed, W_MAX, duration_s)


inputs_of = analysis.segment_inputs


def rms(a) -> float:
    return float(np.sqrt(np.mean(np.square(a))))


# --- 1. accuracy against Radau -----------------------------------------------------------------

# Measured: the worst over the 120 runs of ``benchmarks/switching_accuracy.py --sweep`` (hold
# times 2-37 ms, seeds 0-4, starts 100 / 375 / 650 mm, valve shut and toggled) is 0.193 % of
# the peak velocity, 0.150 bar in the chambers and 0.069 bar on the pump side rms; with the
# error bounds twice as loose (the integrator before) 0.365 % / 0.238 / 0.135, three runs from
# 100 mm beyond 0.2 bar. The ROS2 integrator before that gave up to 1.52 % / 0.95 / 0.60 on the
# seed-0 runs from 375 mm sampled here. Bounds: appendix B.4's 1 % and 0.2 bar, and 0.3 bar on
# the pump side.
SWITCHING_CASES = [(1, False), (1, True), (5, False), (5, True), (20, True)]


@pytest.mark.slow
@pytest.mark.parametrize("period_ms, valve", SWITCHING_CASES)
def test_switching_inputs_match_reference(model, period_ms, valve):
    segments = bang_bang_segments(period_ms, valve, seed=0)
    x0 = pl.rest_state(0.375, model)
    fast = pl.simulate(x0, inputs_of(segments), model)
    _, ref = analysis.reference_open_loop(x0, segments, model)  # Radau rtol 1e-8, 30-120 s
    assert np.all(np.isfinite(fast))
    peak = np.max(np.abs(ref[:, pl.X_VEL]))
    assert peak > 0.05  # the piston really moves (0.11-0.47 m/s)
    velocity_error = rms(fast[:, pl.X_VEL] - ref[:, pl.X_VEL]) / peak
    assert velocity_error < 0.01, f"velocity rms error {100 * velocity_error:.3f} % of peak"
    for index, bound_bar in ((pl.X_PP, 0.2), (pl.X_PR, 0.2), (pl.X_PPP, 0.3), (pl.X_PRP, 0.3)):
        error_bar = rms(fast[:, index] - ref[:, index]) / BAR
        assert error_bar < bound_bar, f"{pl.STATE_NAMES[index]} rms error {error_bar:.3f} bar"
    # Both dip below tank where a suction valve feeds its pump (servo overshoot past 3000 rpm);
    # measured minima fast / Radau -0.152 / -0.153 bar (1 ms) to -0.189 / -0.189 bar (5 ms), the
    # largest difference 0.001 bar. Bound 0.005 bar.
    assert abs(fast[:, pl.X_PP:pl.X_PRP + 1].min() - ref[:, pl.X_PP:pl.X_PRP + 1].min()) < 0.005 * BAR


# The runs of the sweep the integrator before let out of the chambers' 0.2 bar (from 100 mm,
# valve shut), against the integrator at a fiftieth of its error bounds, which agrees with
# Radau to 0.001 bar in the chambers (docs/model.md, section 6.2). Measured now: 0.150 bar at
# most over the sweep.
@pytest.mark.parametrize("period_ms, seed", [(7, 0), (7, 4), (13, 1)])
def test_untuned_switching_inputs_from_100_mm_stay_within_bounds(model, period_ms, seed):
    segments = bang_bang_segments(period_ms, False, seed)
    x0 = pl.rest_state(0.1, model)
    fast = pl.simulate(x0, inputs_of(segments), model)
    ref = pl.simulate(x0, inputs_of(segments), model, tolerance_scale=0.02)
    peak = np.max(np.abs(ref[:, pl.X_VEL]))
    assert rms(fast[:, pl.X_VEL] - ref[:, pl.X_VEL]) / peak < 0.01
    for index, bound_bar in ((pl.X_PP, 0.2), (pl.X_PR, 0.2), (pl.X_PPP, 0.3), (pl.X_PRP, 0.3)):
        error_bar = rms(fast[:, index] - ref[:, index]) / BAR
        assert error_bar < bound_bar, f"{pl.STATE_NAMES[index]} rms error {error_bar:.3f} bar"


def slam(model, direction):
    """Full speed into the top (+1, from 700 mm) or bottom (-1, from 150 mm) stop, valves shut."""
    start_m, duration_s = (0.70, 1.2) if direction > 0 else (0.15, 1.5)
    segments = [(duration_s, np.array([direction * W_MAX, 0.0, 0.0]))]
    return pl.rest_state(start_m, model), segments


def rebound(states, direction, window=50):
    """Peak velocity away from the stop within ``window`` periods of the first contact."""
    penetration = np.maximum(-states[:, pl.X_POS], states[:, pl.X_POS] - P.stroke_m)
    contact = int(np.argmax(penetration > 0.0))
    assert penetration[contact] > 0.0, "no contact"
    return float(np.max(-direction * states[contact:contact + window, pl.X_VEL]))


@pytest.mark.slow
@pytest.mark.parametrize("direction", [+1, -1])
def test_end_stop_rebound_matches_reference(model, direction):
    # Measured: top stop 63.54 mm/s against Radau's 63.47 (+0.1 %), bottom 31.98 against 31.97
    # mm/s (+0.03 %); the ROS2 integrator before gave 49.9 and 20.6 mm/s (-21 % and -36 %).
    # Bound: 5 %.
    x0, segments = slam(model, direction)
    fast = pl.simulate(x0, inputs_of(segments), model)
    _, ref = analysis.reference_open_loop(x0, segments, model)
    fast_rebound, ref_rebound = rebound(fast, direction), rebound(ref, direction)
    assert ref_rebound > 0.02  # the stop really throws the piston back
    assert fast_rebound == pytest.approx(ref_rebound, rel=0.05)


# --- 2. no pressure below absolute vacuum ------------------------------------------------------

# The suction check valve's drop at the servo's overshoot (zeta 0.35 carries a 6000 rpm reversal
# some 30 % past the reference) bounds how far below tank a pump-side volume goes: Radau reaches
# -0.19 bar on these inputs.


@pytest.mark.parametrize("period_ms", [1, 2, 5, 10])
@pytest.mark.parametrize("valve", [False, True])
@pytest.mark.parametrize("seed", [1, 2])
def test_pressures_stay_above_vacuum_under_bang_bang(model, period_ms, valve, seed):
    # Measured minimum over these 16 runs of 2 s: -0.190 bar (the ROS2 integrator before: -0.742).
    # Bound: absolute vacuum, and -0.3 bar (the Radau minimum of the accuracy runs, -0.189 bar,
    # plus 0.11 bar).
    segments = bang_bang_segments(period_ms, valve, seed, duration_s=2.0)
    states = pl.simulate(pl.rest_state(0.375, model), inputs_of(segments), model)
    assert np.all(np.isfinite(states))
    lowest = states[:, pl.X_PP:pl.X_PRP + 1].min()
    assert lowest > VACUUM_PA
    assert lowest > -0.3 * BAR, f"{lowest / BAR:.3f} bar"


def env_lowest_pressure(env_id, actions, seed, max_steps=6000):
    """Lowest of the four pressures over an env episode driven by ``actions(rng, n)``."""
    env = gym.make(env_id)
    env.reset(seed=seed)
    plant = env.unwrapped.plant
    lowest = np.inf
    for action in actions(np.random.default_rng(seed), max_steps):
        _, _, terminated, truncated, _ = env.step(action)
        lowest = min(lowest, float(plant.state[pl.X_PP:pl.X_PRP + 1].min()))
        if terminated or truncated:
            break
    env.close()
    return lowest


def uniform_actions(rng, n):
    """A new uniformly random action every period."""
    return rng.uniform(-1.0, 1.0, (n, 2)).astype(np.float32)


def bang_bang_5ms_actions(rng, n):
    """Servo and valve actions at +-1, a random sign every 5 periods."""
    return np.repeat(rng.choice([-1.0, 1.0], (n // 5 + 1, 2)), 5, axis=0)[:n].astype(np.float32)


@pytest.mark.parametrize("env_id", list(svdp_gym.ENV_IDS)[:2])
@pytest.mark.parametrize("actions", [uniform_actions, bang_bang_5ms_actions])
def test_env_pressures_stay_above_vacuum(env_id, actions):
    # 5 ms bang-bang actions took the pump-side volumes of the ROS2 integrator before to -0.84 bar
    # (seed 2, positive id; -1.02 bar in other runs), near absolute vacuum. Measured now: -0.190
    # / -0.189 bar (bang-bang, positive / negative id), -0.072 bar (uniform actions).
    lowest = env_lowest_pressure(env_id, actions, seed=2)
    assert lowest > VACUUM_PA
    assert lowest > -0.3 * BAR, f"{lowest / BAR:.3f} bar"
