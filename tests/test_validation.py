"""Bad input is refused with a ValueError / TypeError that names the argument (and, for values,
the accepted range), and a refused call on a live env leaves it as it was.

The cases are generated from the accepted ranges (``PARAMETER_RANGES``, the sensor and
randomisation checks), so every field is tried below, at and past its bounds, with NaN,
infinities and wrong types. ``BAD_INPUT_COUNT`` is the number of bad inputs tried here.
"""
from __future__ import annotations

import copy
import dataclasses
import math

import gymnasium as gym
import numpy as np
import pytest

import svdp_gym  # noqa: F401  (registers the env ids)
from svdp_gym.task import trajectories as tr
from svdp_gym.constants import CONTROL_PERIOD_S, END_STOP_TOLERANCE_M
from svdp_gym.plant.parameters import NOMINAL
from svdp_gym.plant.parameters import (
    FRICTION_SCALE_RANGE, PARAMETER_RANGES, RandomizationRanges, SvdpParameters, check_randomization,
    check_table_coverage, randomize,
)
from svdp_gym.task.sensors import SensorConfig
from svdp_gym.plant.tables import load_tables

POSITIVE = "svdp_gym/SvDP-Positive-v0"
NEGATIVE = "svdp_gym/SvDP-Negative-v0"
WRONG_TYPES = ("1.0", None, True, np.bool_(False), [1.0], complex(1.0, 0.0))


def _range_text(low: float, high: float) -> str:
    return f"[{low:.6g}, {high:.6g}]"


# ----------------------------------------------------------------------------- SvdpParameters


def _bad_parameter_cases() -> list:
    cases = []
    for name, (low, high) in PARAMETER_RANGES.items():
        nominal = getattr(NOMINAL, name)
        values = [-abs(nominal) if nominal != 0.0 else -1.0] if low >= 0.0 else [low - 1.0]  # negative
        if low > 0.0:
            values += [0.0, low / 10.0]  # zero, and positive but too small
        values += [high * 10.0, math.nan, math.inf, -math.inf]
        cases += [pytest.param(name, v, ValueError, id=f"{name}={v!r}") for v in values]
        cases += [pytest.param(name, v, TypeError, id=f"{name}={v!r}") for v in WRONG_TYPES]
    return cases


PARAMETER_CASES = _bad_parameter_cases()


@pytest.mark.parametrize(("name", "value", "exc"), PARAMETER_CASES)
def test_parameters_refuse_bad_field(name, value, exc):
    with pytest.raises(exc) as info:
        SvdpParameters(**{name: value})
    message = str(info.value)
    assert name in message
    if exc is ValueError:
        assert _range_text(*PARAMETER_RANGES[name]) in message


CROSS_FIELD_CASES = [
    pytest.param(dict(rod_area_m2=6.2e-3), "rod_area_m2", id="rod_area=piston_area"),
    pytest.param(dict(rod_area_m2=8e-3), "rod_area_m2", id="rod_area>piston_area"),
    pytest.param(dict(spring_check_valve_crack_pa=6e5, prv_crack_piston_pa=5e5), "prv_crack_piston_pa",
                 id="relief_below_floor"),
    pytest.param(dict(tank_pressure_pa=10e5, spring_check_valve_crack_pa=20e5, prv_crack_rod_pa=25e5),
                 "prv_crack_rod_pa", id="relief_below_tank_plus_spring"),
]


@pytest.mark.parametrize(("change", "name"), CROSS_FIELD_CASES)
def test_parameters_refuse_inconsistent_fields(change, name):
    with pytest.raises(ValueError, match=name):
        SvdpParameters(**change)


TABLE_CASES = [
    pytest.param("stroke_m", 0.9, "0.863", id="stroke_beyond_position_grid"),
    pytest.param("stroke_m", 2.0, "0.863", id="stroke_2m"),
    pytest.param("servo_speed_limit_rad_s", 3100.0 * 2.0 * math.pi / 60.0, "314.159", id="servo_3100rpm"),
    pytest.param("prv_crack_piston_pa", 300e5, "2.5e+07", id="relief_300bar"),
    pytest.param("prv_crack_rod_pa", 260e5, "2.5e+07", id="rod_relief_260bar"),
]


@pytest.mark.parametrize(("name", "value", "grid_end"), TABLE_CASES)
def test_table_coverage_refuses_values_beyond_the_grids(name, value, grid_end):
    params = SvdpParameters(**{name: value})  # physically possible, so the dataclass takes it
    with pytest.raises(ValueError) as info:
        check_table_coverage(params, load_tables())
    assert name in str(info.value) and grid_end in str(info.value)


@pytest.mark.parametrize(("name", "value", "grid_end"), TABLE_CASES + [
    pytest.param("servo_speed_limit_rad_s", 500.0, "314.159", id="servo_500rad_s")])
def test_env_refuses_parameters_beyond_the_grids(name, value, grid_end):
    with pytest.raises(ValueError, match=name) as info:
        gym.make(POSITIVE, params={name: value})
    assert grid_end in str(info.value)


def test_table_coverage_takes_the_nominal_and_float32_grid_ends():
    tables = load_tables()
    check_table_coverage(NOMINAL, tables)
    check_table_coverage(SvdpParameters(stroke_m=np.float32(NOMINAL.stroke_m),
                                        servo_speed_limit_rad_s=np.float32(NOMINAL.servo_speed_limit_rad_s)), tables)
    with pytest.raises(TypeError, match="params"):
        check_table_coverage({"stroke_m": 0.8}, tables)


@pytest.mark.parametrize("kind", [np.float32, np.float64, np.int64])
def test_parameters_take_numpy_scalars_as_floats(kind):
    plain = {f.name: getattr(NOMINAL, f.name) for f in dataclasses.fields(SvdpParameters)}
    if kind is np.int64:  # only where the value is whole
        plain = {k: v for k, v in plain.items() if float(v).is_integer()}
    params = SvdpParameters(**{k: kind(v) for k, v in plain.items()})
    for key, value in plain.items():
        assert type(getattr(params, key)) is float
        assert getattr(params, key) == float(kind(value))
    assert hash(params) == hash(SvdpParameters(**{k: float(kind(v)) for k, v in plain.items()}))


def test_every_field_has_a_range_holding_its_default():
    assert set(PARAMETER_RANGES) == {f.name for f in dataclasses.fields(SvdpParameters)}
    for name, (low, high) in PARAMETER_RANGES.items():
        assert low <= getattr(NOMINAL, name) <= high, name


# ----------------------------------------------------------------------------- RandomizationRanges


def _bad_range_cases() -> list:
    defaults = RandomizationRanges()
    targets = {
        "efficiency_offset": PARAMETER_RANGES["efficiency_offset_piston"],
        "equivalent_mass_scale": PARAMETER_RANGES["equivalent_mass_scale"],
        "air_content_atm": PARAMETER_RANGES["air_content_atm"],
        "friction_scale": FRICTION_SCALE_RANGE,
        "servo_natural_frequency_hz": tuple(w / (2.0 * math.pi) for w in PARAMETER_RANGES["servo_natural_frequency_rad_s"]),
        "servo_damping": PARAMETER_RANGES["servo_damping"],
    }
    cases = []
    for f in dataclasses.fields(RandomizationRanges):
        lo, hi = getattr(defaults, f.name)
        low, high = targets[f.name]
        for value in [(hi, lo), (low - 1.0, hi), (lo, high * 10.0 + 1.0), (math.nan, hi), (lo, math.inf)]:
            cases.append(pytest.param(f.name, value, ValueError, id=f"{f.name}={value!r}"))
        for value in ["0.1,0.2", lo, (lo, hi, hi), (lo,), ("a", "b"), None, (True, hi), {lo: hi}]:
            cases.append(pytest.param(f.name, value, TypeError, id=f"{f.name}={value!r}"))
    return cases


RANGE_CASES = _bad_range_cases()


@pytest.mark.parametrize(("name", "value", "exc"), RANGE_CASES)
def test_ranges_refuse_bad_field(name, value, exc):
    with pytest.raises(exc, match=name):
        RandomizationRanges(**{name: value})


def test_ranges_refuse_air_content_above_100_percent_and_zero():
    with pytest.raises(ValueError, match=r"air_content_atm must be a finite number in \[0.0001, 0.1\]"):
        RandomizationRanges(air_content_atm=(0.005, 1.5))
    with pytest.raises(ValueError, match="air_content_atm"):
        RandomizationRanges(air_content_atm=(0.0, 0.01))


def test_ranges_that_would_give_invalid_parameters_are_refused_before_drawing():
    base = SvdpParameters(viscous_friction_negative_n_s_m=5e5)
    ranges = RandomizationRanges(friction_scale=(1.0, 3.0))  # 1.5e6 N s/m at the high end
    rng = np.random.default_rng(0)
    state = copy.deepcopy(rng.bit_generator.state)
    with pytest.raises(ValueError, match=r"high ends: viscous_friction_negative_n_s_m must be a finite number in \[0, 1e\+06\]"):
        randomize(base, rng, ranges)
    assert rng.bit_generator.state == state
    with pytest.raises(ValueError, match="viscous_friction_negative_n_s_m"):
        check_randomization(base, ranges)
    with pytest.raises(TypeError, match="ranges"):
        randomize(base, rng, {"friction_scale": (1.0, 3.0)})
    with pytest.raises(TypeError, match="rng"):
        randomize(base, 0, ranges)
    randomize(NOMINAL, rng, ranges)  # the nominal friction takes the same ranges


def test_env_refuses_ranges_that_would_give_invalid_parameters_at_construction():
    with pytest.raises(ValueError, match="viscous_friction_negative_n_s_m"):
        gym.make(POSITIVE, params={"viscous_friction_negative_n_s_m": 5e5}, randomize={"friction_scale": [1.0, 3.0]})


def test_ranges_take_numpy_scalars_and_lists():
    ranges = RandomizationRanges(servo_damping=[np.float32(0.4), np.int64(1)], friction_scale=np.array([0.9, 1.1]))
    assert ranges.servo_damping == (float(np.float32(0.4)), 1.0)
    assert all(type(v) is float for v in ranges.servo_damping + ranges.friction_scale)
    assert ranges == RandomizationRanges(servo_damping=(float(np.float32(0.4)), 1.0), friction_scale=(0.9, 1.1))


# ----------------------------------------------------------------------------- SensorConfig

SENSOR_CASES = [
    *(pytest.param("position_noise_std_m", v, ValueError, id=f"noise={v}") for v in (-1e-6, 0.1, math.nan, math.inf)),
    *(pytest.param("delta_m_s2", v, ValueError, id=f"delta={v}") for v in (-2.0, 0.0, 1e5, math.nan, math.inf)),
    *(pytest.param("k1", v, ValueError, id=f"k1={v}") for v in (-1.5, 0.0, 1e3, math.nan)),
    *(pytest.param("k2", v, ValueError, id=f"k2={v}") for v in (-1.1, 0.0, 1e3, math.inf)),
    *(pytest.param("sample_time_s", v, ValueError, id=f"ts={v}") for v in (-1e-3, 0.0, 2e-3, 1e-4, 0.01, math.inf)),
    *(pytest.param("velocity_filter_cutoff_rad_s", v, ValueError, id=f"cutoff={v}") for v in (-500.0, 0.5, 5000.0, math.nan)),
    *(pytest.param("velocity_filter_damping", v, ValueError, id=f"filter_damping={v}") for v in (-0.7, 0.0, 50.0, math.nan)),
    pytest.param("velocity_source", "kalman", ValueError, id="source=kalman"),
    pytest.param("velocity_source", "SA2", ValueError, id="source=SA2"),
    *(pytest.param(name, v, TypeError, id=f"{name}={v!r}")
      for name in ("position_noise_std_m", "delta_m_s2", "k1", "k2", "sample_time_s", "velocity_filter_cutoff_rad_s")
      for v in ("1e-3", None, True, [1e-3])),
    *(pytest.param("velocity_source", v, TypeError, id=f"source={v!r}") for v in (None, 1, ["sa2"], b"sa2")),
]


@pytest.mark.parametrize(("name", "value", "exc"), SENSOR_CASES)
def test_sensor_config_refuses_bad_field(name, value, exc):
    with pytest.raises(exc, match=name):
        SensorConfig(**{name: value})


def test_sensor_sample_time_must_be_the_control_period():
    with pytest.raises(ValueError, match=rf"sample_time_s must be the control period {CONTROL_PERIOD_S} s"):
        SensorConfig(sample_time_s=2e-3)


def test_sensor_filter_only_on_the_sa2_estimate():
    with pytest.raises(ValueError, match="velocity_filter_cutoff_rad_s filters the SA2 estimate"):
        SensorConfig(velocity_source="true", velocity_filter_cutoff_rad_s=500.0)


def test_sensor_config_takes_numpy_scalars_as_floats():
    config = SensorConfig(position_noise_std_m=np.float32(1e-5), delta_m_s2=np.int64(3), k1=np.float64(1.5),
                          sample_time_s=np.float32(CONTROL_PERIOD_S), velocity_filter_cutoff_rad_s=np.int32(500))
    for name in ("position_noise_std_m", "delta_m_s2", "k1", "sample_time_s", "velocity_filter_cutoff_rad_s"):
        assert type(getattr(config, name)) is float, name
    assert config.delta_m_s2 == 3.0 and config.velocity_filter_cutoff_rad_s == 500.0
    assert config.sample_time_s == CONTROL_PERIOD_S  # the float32 copy of 1 ms steps with the exact period


# ----------------------------------------------------------------------------- trajectories


def _trajectory_at(dt_s: float, duration_s: float = 2.0) -> tr.Trajectory:
    t = np.arange(int(round(duration_s / dt_s)) + 1) * dt_s
    x = 0.3 + 0.05 * np.sin(t)
    return tr.Trajectory(t, x, 0.05 * np.cos(t), -0.05 * np.sin(t), (0, t.size), 0, "slow", dt_s)


def _positions(x: np.ndarray) -> dict:
    return {"time_s": np.arange(x.size) * 1e-3, "position_m": x}


STROKE = NOMINAL.stroke_m
TRAJECTORY_CASES = [
    # a Trajectory on another sample period would be played one sample per 1 ms period
    pytest.param(_trajectory_at(0.01), ValueError, "dt_s must be the control period", id="trajectory_dt_0.01"),
    pytest.param(_trajectory_at(5e-4), ValueError, "dt_s must be the control period", id="trajectory_dt_0.5ms"),
    # dicts: dt_s is the spacing of the user's samples
    pytest.param({"time_s": np.arange(201) * 0.02, "position_m": np.full(201, 0.3), "dt_s": 0.01}, ValueError,
                 "dt_s = 0.01 s is the spacing", id="dict_dt_disagrees_with_time"),
    pytest.param({"position_m": np.full(201, 0.3), "dt_s": -0.01}, ValueError, "dt_s", id="dict_dt_negative"),
    pytest.param({"position_m": np.full(201, 0.3), "dt_s": math.nan}, ValueError, "dt_s", id="dict_dt_nan"),
    pytest.param({"position_m": np.full(201, 0.3), "dt_s": "0.01"}, TypeError, "dt_s", id="dict_dt_str"),
    pytest.param({"position_m": np.full(201, 0.3)}, ValueError, "time_s or dt_s", id="dict_no_time"),
    pytest.param({"time_s": np.arange(3.0)}, ValueError, "position_m", id="dict_no_position"),
    pytest.param({"time_s": np.arange(3.0), "position_m": np.full(3, 0.3), "speed": 1}, ValueError, "speed",
                 id="dict_unknown_key"),
    pytest.param({"time_s": np.arange(3.0), "position_m": ["a", "b", "c"]}, TypeError, "position_m", id="dict_str_pos"),
    # end stops: the env ends the episode within END_STOP_TOLERANCE_M of 0 and L_c
    pytest.param(_positions(np.linspace(0.3, 0.5 * END_STOP_TOLERANCE_M, 100)), ValueError, "end stops",
                 id="dict_near_zero"),
    pytest.param(_positions(np.linspace(0.3, END_STOP_TOLERANCE_M, 100)), ValueError, "end stops", id="dict_at_tolerance"),
    pytest.param(_positions(np.linspace(0.3, 0.0, 100)), ValueError, "end stops", id="dict_at_zero"),
    pytest.param(_positions(np.linspace(0.3, STROKE - 0.5 * END_STOP_TOLERANCE_M, 100)), ValueError, "end stops",
                 id="dict_near_stroke"),
    pytest.param(_positions(np.linspace(0.3, STROKE, 100)), ValueError, "end stops", id="dict_at_stroke"),
    pytest.param(_positions(np.linspace(0.3, 0.9, 100)), ValueError, "0.863", id="dict_past_stroke"),
    pytest.param(_positions(np.linspace(0.3, -0.01, 100)), ValueError, "0.863", id="dict_below_zero"),
    # callables must return (x, v, a)
    pytest.param((lambda t: 0.3, 1.0), TypeError, "fn\\(t\\) must return", id="callable_scalar"),
    pytest.param((lambda t: np.float64(0.3), 1.0), TypeError, "fn\\(t\\) must return", id="callable_numpy_scalar"),
    pytest.param((lambda t: np.array(0.3), 1.0), TypeError, "fn\\(t\\) must return", id="callable_0d_array"),
    pytest.param((lambda t: (0.3, 0.0), 1.0), TypeError, "fn\\(t\\) must return", id="callable_pair"),
    pytest.param((lambda t: (0.3, 0.0, 0.0, 0.0), 1.0), TypeError, "fn\\(t\\) must return", id="callable_four"),
    pytest.param((lambda t: "abc", 1.0), TypeError, "fn\\(t\\) must return", id="callable_str"),
    pytest.param((lambda t: None, 1.0), TypeError, "fn\\(t\\) must return", id="callable_none"),
    pytest.param((lambda t: {"x": 0.3}, 1.0), TypeError, "fn\\(t\\) must return", id="callable_dict"),
    pytest.param((lambda t: np.zeros((3, 1)), 1.0), TypeError, "fn\\(t\\) must return", id="callable_column"),
    pytest.param((lambda t: (0.3, True, 0.0), 1.0), TypeError, "fn\\(t\\) must return", id="callable_bool"),
    pytest.param((lambda t: (0.3, "0", 0.0), 1.0), TypeError, "fn\\(t\\) must return", id="callable_str_entry"),
    pytest.param((lambda t: (math.nan, 0.0, 0.0), 1.0), ValueError, "position_m must be finite", id="callable_nan"),
    pytest.param((lambda t: (0.3, 0.0, 0.0), -1.0), ValueError, "duration_s", id="callable_negative_duration"),
    pytest.param((lambda t: (0.0, 0.0, 0.0), 1.0), ValueError, "end stops", id="callable_at_zero"),
    pytest.param((lambda t: (0.3, 0.0, 0.0),), TypeError, "fn, duration_s", id="callable_no_duration"),
    pytest.param(lambda t: (0.3, 0.0, 0.0), TypeError, "fn, duration_s", id="bare_callable"),
    pytest.param("sine", ValueError, "spec must be one of", id="unknown_name"),
    pytest.param(np.full(100, 0.3), TypeError, "spec must be one of", id="bare_array"),
]


@pytest.mark.parametrize(("spec", "exc", "match"), TRAJECTORY_CASES)
def test_make_trajectory_refuses(spec, exc, match):
    with pytest.raises(exc, match=match):
        tr.make_trajectory(spec, 0)


ENV_TRAJECTORY_CASES = [TRAJECTORY_CASES[i] for i in (0, 2, 10, 14, 17)]


@pytest.mark.parametrize(("spec", "exc", "match"), ENV_TRAJECTORY_CASES)
def test_env_refuses_bad_trajectory(spec, exc, match):
    with pytest.raises(exc, match=match):
        gym.make("svdp_gym/SvDP-Full-v0", trajectory=spec)


def test_dict_trajectory_is_resampled_onto_the_control_period():
    """A 2 s reference sampled at 10 ms lasts 2 s in the env, not 0.2 s."""
    t = np.arange(201) * 0.01
    x = 0.3 + 0.1 * t
    for spec in ({"time_s": t, "position_m": x, "dt_s": 0.01}, {"position_m": x, "dt_s": 0.01},
                 {"time_s": t, "position_m": x}):
        traj = tr.make_trajectory(spec, 0)
        assert traj.dt_s == CONTROL_PERIOD_S and len(traj) == 2001 and traj.duration_s == pytest.approx(2.0)
        np.testing.assert_allclose(traj.position_m, 0.3 + 0.1 * traj.time_s, atol=1e-12)
        np.testing.assert_allclose(traj.velocity_m_s, 0.1, atol=1e-9)
    env = gym.make("svdp_gym/SvDP-Full-v0", trajectory={"position_m": x, "dt_s": 0.01}).unwrapped
    assert len(env.trajectory) == 2001


def test_end_stop_margin_follows_the_stroke():
    tr.make_trajectory("quintic", 1, stroke_m=0.6502)  # 0.65 m stays 0.2 mm below L_c
    with pytest.raises(ValueError, match=r"inside \(0.0001, 0.6499\) m for the stroke 0.65 m"):
        tr.make_trajectory("quintic", 1, stroke_m=0.65)
    with pytest.raises(ValueError, match="stroke_m"):
        tr.make_trajectory("quintic", 1, stroke_m=-1.0)


# ----------------------------------------------------------------------------- env kwargs

ENV_KWARG_CASES = [
    pytest.param(dict(params={"air_content_atm": 1.5}), ValueError, "air_content_atm", id="air_150_percent"),
    pytest.param(dict(params={"air_content_atm": 50.0}), ValueError, "air_content_atm", id="air_50_as_percent"),
    pytest.param(dict(params={"tank_pressure_pa": -1e5}), ValueError, "tank_pressure_pa", id="tank_negative"),
    pytest.param(dict(params={"servo_speed_limit_rad_s": 3000.0 * 60.0}), ValueError, "servo_speed_limit_rad_s",
                 id="servo_limit_rpm_for_rad_s"),
    pytest.param(dict(params={"prv_crack_piston_pa": 170.0}), ValueError, "prv_crack_piston_pa", id="relief_bar_for_pa"),
    pytest.param(dict(params={"stroke_m": 863.0}), ValueError, "stroke_m", id="stroke_mm_for_m"),
    pytest.param(dict(params={"servo_damping": math.nan}), ValueError, "servo_damping", id="damping_nan"),
    pytest.param(dict(params={"piston_area_m2": "6.2e-3"}), TypeError, "piston_area_m2", id="area_str"),
    pytest.param(dict(params={"coulomb_friction_n": None}), TypeError, "coulomb_friction_n", id="friction_none"),
    pytest.param(dict(params={"coulomb_friction_n": True}), TypeError, "coulomb_friction_n", id="friction_bool"),
    pytest.param(dict(randomize={"servo_damping": [0.65, 0.35]}), ValueError, "servo_damping", id="ranges_lo_gt_hi"),
    pytest.param(dict(randomize={"air_content_atm": [0.0, 2.0]}), ValueError, "air_content_atm", id="ranges_air"),
    pytest.param(dict(randomize={"friction_scale": 1.0}), TypeError, "friction_scale", id="ranges_scalar"),
    pytest.param(dict(sensor_noise={"position_noise_std_m": -1e-5}), ValueError, "position_noise_std_m",
                 id="sensor_noise_negative"),
    pytest.param(dict(sensor_noise={"sample_time_s": 0.01}), ValueError, "sample_time_s", id="sensor_10ms"),
    pytest.param(dict(sensor_noise={"velocity_source": None}), TypeError, "velocity_source", id="sensor_source_none"),
]


@pytest.mark.parametrize(("kwargs", "exc", "match"), ENV_KWARG_CASES)
def test_env_refuses_bad_kwargs(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        gym.make(NEGATIVE, **kwargs)


def test_env_takes_numpy_scalar_kwargs():
    env = gym.make(NEGATIVE, params={"coulomb_friction_n": np.float32(400.0), "servo_damping": np.float64(0.5)},
                   sensor_noise={"delta_m_s2": np.int64(3)}, randomize={"servo_damping": (np.float32(0.4), 0.6)}).unwrapped
    assert env.base_params.coulomb_friction_n == 400.0 and env.sensor_config.delta_m_s2 == 3.0
    env.reset(seed=0)


# ----------------------------------------------------------------------------- live env calls

BAD_ACTIONS = [
    "ab", b"ab", {"a": 1.0}, None, 0.5, [True, False], np.array([True, False]), [np.bool_(True), 0.0],
    [math.nan, 0.0], [0.0, math.inf], np.array([-math.inf, 0.0], dtype=np.float32), [0.1], [0.1, 0.2, 0.3],
    np.zeros((2, 1)), np.zeros((1, 2)), [[0.1, 0.2]], [None, 0.1], [1 + 1j, 0.0], np.zeros(0),
]
BAD_OPTIONS = [{"x": 1}, "a", [1], 5, {"seed": 1}, {"start": "650mm"}]
LIVE_CALLS = (
    [pytest.param("step", a, ValueError, id=f"step({a!r})") for a in BAD_ACTIONS]
    + [pytest.param("reset", o, ValueError, id=f"reset(options={o!r})") for o in BAD_OPTIONS]
)


def _continue(env, n: int = 5) -> list:
    out = []
    for k in range(n):
        obs, reward, terminated, truncated, info = env.step(np.array([-0.4 + 0.05 * k, 0.1 * k], dtype=np.float32))
        out.append((obs.tolist(), reward, terminated, truncated, {key: info[key] for key in sorted(info)}))
    return out


@pytest.fixture(scope="module")
def live_env():
    env = gym.make(NEGATIVE, sensor_noise=True, randomize=True).unwrapped
    env.reset(seed=4)
    for _ in range(20):
        env.step(np.array([-0.5, 0.0], dtype=np.float32))
    return env


@pytest.mark.parametrize(("call", "value", "exc"), LIVE_CALLS)
def test_refused_call_leaves_the_env_as_it_was(live_env, call, value, exc):
    env = copy.deepcopy(live_env)
    before = copy.deepcopy(env)
    with pytest.raises(exc, match="action|options"):
        if call == "step":
            env.step(value)
        else:
            env.reset(options=value)
    assert _continue(env) == _continue(before)


@pytest.mark.parametrize("action", [["0.1", "0.2"], np.array(["0.1", "0.2"]), np.array([0.1 + 1j, 0.2])],
                         ids=["str_list", "str_array", "complex_array"])
@pytest.mark.filterwarnings("ignore::numpy.exceptions.ComplexWarning")
def test_step_refuses_string_and_complex_arrays(live_env, action):
    with pytest.raises(ValueError, match="action"):
        copy.deepcopy(live_env).step(action)


# ----------------------------------------------------------------------------- messages (issue 20, section 4)


def test_unknown_trajectory_name_lists_every_accepted_value():
    with pytest.raises(ValueError) as info:
        gym.make(POSITIVE, trajectory="sine")
    message = str(info.value)
    assert message.startswith("trajectory must be one of")
    assert all(repr(name) in message for name in ("quintic", "ramp", "random")) and "'sine'" in message


def test_unknown_kwarg_names_the_accepted_ones_in_pythons_words():
    """A TypeError in Python's words (TorchRL's GymEnv drops ``frameskip`` on exactly that message),
    naming the accepted keywords; gymnasium.make appends its own kwargs after it."""
    from svdp_gym.env import KWARGS, SvdpEnv
    import inspect
    with pytest.raises(TypeError) as info:
        gym.make(POSITIVE, noise=True)
    ours = str(info.value).split(" was raised from the environment creator")[0]
    assert ours.startswith("SvdpEnv got an unexpected keyword argument 'noise'; it takes ")
    assert all(name in ours for name in KWARGS) and "direction" not in ours
    with pytest.raises(TypeError, match="unexpected keyword argument 'frameskip'"):
        SvdpEnv(frameskip=1)
    signature = [p for p in inspect.signature(SvdpEnv.__init__).parameters if p not in ("self", "unknown")]
    assert tuple(signature) == ("direction", *KWARGS)


@pytest.mark.parametrize(("name", "value"), [("sensor_noise", "yes"), ("randomize", "yes"), ("sensor_noise", 1.0)])
def test_bool_or_config_kwargs_say_true_and_false_are_accepted(name, value):
    with pytest.raises(TypeError, match=f"{name} must be True, False"):
        gym.make(POSITIVE, **{name: value})


def test_dict_trajectory_with_a_wrong_length_names_the_argument():
    t = np.linspace(0.0, 2.0, 201)
    x = 0.3 + 0.1 * t
    for spec in ({"time_s": t, "position_m": x, "velocity_m_s": np.zeros(5)},
                 {"dt_s": 0.01, "position_m": x, "velocity_m_s": np.zeros(5)}):
        with pytest.raises(ValueError, match=r"^trajectory: velocity_m_s has 5 samples, time_s has 201"):
            gym.make("svdp_gym/SvDP-Full-v0", trajectory=spec)
    with pytest.raises(ValueError, match=r"^trajectory: acceleration_m_s2 has 3 samples"):
        gym.make("svdp_gym/SvDP-Full-v0", trajectory={"time_s": t, "position_m": x, "acceleration_m_s2": [0.0] * 3})
    with pytest.raises(TypeError, match=r"^trajectory: spec must be"):
        gym.make("svdp_gym/SvDP-Full-v0", trajectory=5)


# ----------------------------------------------------------------------------- lab conditions compose (section 6)


def test_lab_conditions_keep_the_loaded_servo_under_params_and_randomisation():
    from svdp_gym.task.conditions import LAB
    loaded = (2.0 * math.pi * LAB.servo_natural_frequency_hz, LAB.servo_damping)
    env = gym.make(NEGATIVE, conditions="lab", params={"coulomb_friction_n": 400.0}).unwrapped
    assert env.base_params.coulomb_friction_n == 400.0
    assert (env.base_params.servo_natural_frequency_rad_s, env.base_params.servo_damping) == loaded
    env = gym.make(NEGATIVE, conditions="lab", randomize=True).unwrapped
    drawn = []
    for seed in range(3):
        env.reset(seed=seed)
        assert (env.params.servo_natural_frequency_rad_s, env.params.servo_damping) == loaded
        drawn.append(env.params.equivalent_mass_scale)
    assert len(set(drawn)) == 3  # the other fields are still drawn
    plain = gym.make(NEGATIVE, randomize=True).unwrapped
    plain.reset(seed=0)
    assert plain.params.servo_damping != LAB.servo_damping


def test_refused_construction_changes_no_shared_state():
    before = (dataclasses.asdict(NOMINAL), load_tables().position_grid_m.copy())
    for kwargs in (dict(params={"stroke_m": 0.9}), dict(noise=True), dict(trajectory="sine"),
                   dict(conditions="lab", params={"servo_speed_limit_rad_s": 500.0})):
        with pytest.raises((ValueError, TypeError)):
            gym.make(POSITIVE, **kwargs)
    assert dataclasses.asdict(NOMINAL) == before[0]
    np.testing.assert_array_equal(load_tables().position_grid_m, before[1])
    env = gym.make(POSITIVE).unwrapped  # and the next env is the nominal one
    assert env.base_params == NOMINAL
