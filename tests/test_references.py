"""The seeded reference distribution (svdp_gym.task.references): determinism, ranges, coverage, builders."""
from __future__ import annotations

import copy
import dataclasses
import math
import pickle

import numpy as np
import pytest

from svdp_gym.task import references as ref
from svdp_gym.task import trajectories as tr
from svdp_gym.plant.parameters import NOMINAL

RANGES = ref.ReferenceRanges()
LOW = RANGES.end_margin_m
HIGH = NOMINAL.stroke_m - RANGES.end_margin_m
N_DRAWS = 300


@pytest.fixture(scope="module")
def draws() -> dict[int, list[tr.Trajectory]]:
    out = {}
    for d in (1, -1, 0):
        rng = np.random.default_rng(1234 + d)
        out[d] = [ref.draw(d, rng) for _ in range(N_DRAWS)]
    return out


def _strokes(traj: tr.Trajectory) -> list[tuple[float, float, float, float]]:
    """(start, end, speed, blend) of each stroke of a stroke / multi-segment description."""
    desc = traj.description
    if desc["family"] == "stroke":
        return [(desc["start_m"], desc["end_m"], desc["speed_m_s"], desc["blend_s"])]
    out, x = [], desc["start_m"]
    for i in range(1, desc["n_strokes"] + 1):
        out.append((x, desc[f"end{i}_m"], desc[f"speed{i}_m_s"], desc[f"blend{i}_s"]))
        x = desc[f"end{i}_m"]
    return out


# ----------------------------------------------------------------------------- speed limit


def test_speed_limit_is_the_pump_flow_bound_times_the_margin():
    rev_s = NOMINAL.servo_speed_limit_rad_s / (2 * math.pi)
    assert ref.speed_limit_m_s(1) == pytest.approx(0.9 * rev_s * 28e-6 / 6.2e-3)  # 203.2 mm/s
    assert ref.speed_limit_m_s(-1) == pytest.approx(0.9 * rev_s * 14.7e-6 / 3.1e-3)  # 213.4 mm/s
    assert ref.speed_limit_m_s(0) == ref.speed_limit_m_s(1)
    slower = dataclasses.replace(NOMINAL, servo_speed_limit_rad_s=NOMINAL.servo_speed_limit_rad_s / 2)
    assert ref.speed_limit_m_s(-1, slower, margin=1.0) == pytest.approx(ref.speed_limit_m_s(-1) / 0.9 / 2)
    assert tr.CRUISE_SPEED_M_S < ref.speed_limit_m_s(0)  # the thesis' speed is a legal draw
    for bad in (0.0, 1.5, True):
        with pytest.raises(ValueError, match="margin"):
            ref.speed_limit_m_s(1, margin=bad)
    with pytest.raises(ValueError, match="direction"):
        ref.speed_limit_m_s(2)


@pytest.mark.parametrize("randomize", [False, True])
@pytest.mark.parametrize("direction", [1, -1])
def test_the_plant_outruns_the_speed_limit_at_full_servo_speed(direction, randomize):
    """Open loop at the servo limit the piston is faster than any reference may ask."""
    import gymnasium as gym

    start = 0.05 if direction > 0 else 0.80
    traj = ref.stroke(start, start + direction * 0.7, 0.05, kind="ramp", initial_rest_s=0.1, final_dwell_s=0.1)
    env = gym.make("svdp_gym/SvDP-Positive-v0" if direction > 0 else "svdp_gym/SvDP-Negative-v0",
                   trajectory=traj, randomize=randomize)
    env.reset(seed=3)
    # full servo speed; valve closed moving out, half open moving in (it bleeds the piston side's surplus)
    action = np.array([direction, -1.0 if direction > 0 else 0.0], dtype=np.float32)
    velocity = [env.step(action)[4]["piston_velocity_m_s"] for _ in range(2500)]
    env.close()
    steady = direction * float(np.mean(velocity[1500:]))
    # measured 221.5 / 219.2 mm/s moving out (nominal / randomised), 228.8 / 231.8 mm/s moving in
    assert steady > 1.02 * ref.speed_limit_m_s(direction)


# ----------------------------------------------------------------------------- determinism


@pytest.mark.parametrize("direction", [1, -1, 0])
def test_same_seed_same_reference_other_seed_other_reference(direction):
    a = [ref.draw(direction, np.random.default_rng(s)) for s in range(5)]
    b = [ref.draw(direction, np.random.default_rng(s)) for s in range(5)]
    for x, y in zip(a, b):
        assert x == y and x.description == y.description
    assert len({tuple(sorted(t.description.items())) for t in a}) == 5
    assert not np.array_equal(a[0].position_m[: min(len(a[0]), len(a[1]))], a[1].position_m[: min(len(a[0]), len(a[1]))])


def test_draw_uses_only_the_given_generator():
    rng = np.random.default_rng(7)
    first = ref.draw(0, rng)
    state = rng.bit_generator.state
    again = np.random.default_rng(7)
    assert ref.draw(0, again) == first and again.bit_generator.state == state
    np.random.seed(0)
    x = ref.draw(1, np.random.default_rng(3))
    np.random.seed(99)  # the legacy global state plays no part
    assert ref.draw(1, np.random.default_rng(3)) == x


# ----------------------------------------------------------------------------- ranges


@pytest.mark.parametrize("direction", [1, -1, 0])
def test_every_draw_is_inside_the_documented_ranges(draws, direction):
    limit = ref.speed_limit_m_s(direction)
    for traj in draws[direction]:
        n = len(traj)
        assert traj.direction == direction and traj.evaluation_window == (0, n)
        assert LOW - 1e-12 <= traj.position_m.min() and traj.position_m.max() <= HIGH + 1e-12
        assert traj.velocity_m_s.max() <= ref.speed_limit_m_s(1) * (1 + 1e-12)
        assert -traj.velocity_m_s.min() <= ref.speed_limit_m_s(-1) * (1 + 1e-12)
        assert traj.velocity_m_s[0] == 0.0 and traj.velocity_m_s[-1] == 0.0
        if direction != 0:
            assert np.all(direction * traj.velocity_m_s >= 0.0)
        else:
            assert traj.velocity_m_s.max() > 0.0 > traj.velocity_m_s.min()  # both ways
        desc = traj.description
        assert RANGES.initial_rest_s[0] <= desc["initial_rest_s"] <= RANGES.initial_rest_s[1]
        if desc["family"] == "sinusoid":
            a, f = desc["amplitude_m"], desc["frequency_hz"]
            assert RANGES.amplitude_m[0] <= a <= RANGES.amplitude_m[1]
            assert RANGES.frequency_hz[0] <= f <= RANGES.frequency_hz[1]
            assert a * 2 * math.pi * f <= limit * (1 + 1e-12)
            assert RANGES.cycles[0] <= desc["cycles"] <= RANGES.cycles[1]
            assert desc["cycles"] == 1 or desc["cycles"] / f <= RANGES.max_periodic_s
            assert traj.position_m[-1] == pytest.approx(desc["centre_m"] + (a if desc["start"] == "high" else -a), abs=1e-9)
            continue
        strokes = _strokes(traj)
        if desc["family"] == "multi_segment":
            assert RANGES.segments[0] <= desc["n_strokes"] <= RANGES.segments[1]
            signs = [np.sign(e - s) for s, e, _, _ in strokes]
            assert all(a == -b for a, b in zip(signs, signs[1:]))  # alternating
        for start, end, speed, blend in strokes:
            assert LOW <= min(start, end) and max(start, end) <= HIGH
            assert abs(end - start) >= RANGES.min_stroke_m - 1e-12
            sign = 1 if end > start else -1
            assert RANGES.min_speed_m_s <= speed <= ref.speed_limit_m_s(sign)
            if desc["kind"] == "quintic":
                assert blend <= RANGES.blend_time_s[1]
                assert blend >= RANGES.blend_time_s[0] or blend == pytest.approx(abs(end - start) / speed)
            else:
                assert blend == 0.0
        assert traj.position_m[0] == pytest.approx(strokes[0][0], abs=1e-12)
        assert traj.position_m[-1] == pytest.approx(strokes[-1][1], abs=1e-9)


@pytest.mark.parametrize("direction", [1, -1, 0])
def test_quintic_draws_have_continuous_velocity(draws, direction):
    checked = 0
    for traj in draws[direction]:
        desc = traj.description
        if desc.get("kind") != "quintic":
            continue
        a_peak = max(15.0 / 8.0 * v / b for _, _, v, b in _strokes(traj))
        assert np.abs(np.diff(traj.velocity_m_s)).max() <= a_peak * traj.dt_s * 1.0001
        assert np.abs(traj.acceleration_m_s2).max() <= a_peak * 1.0001
        assert np.allclose(np.gradient(traj.position_m, traj.dt_s), traj.velocity_m_s, atol=1e-5)
        assert np.allclose(np.gradient(traj.velocity_m_s, traj.dt_s), traj.acceleration_m_s2, atol=5e-3)
        checked += 1
    assert checked > 0.5 * N_DRAWS * (0.7 if direction else 0.6 * 0.7)


def test_sinusoid_draws_have_continuous_velocity(draws):
    sines = [t for t in draws[0] if t.description["family"] == "sinusoid"]
    assert sines
    for traj in sines:
        a, f = traj.description["amplitude_m"], traj.description["frequency_hz"]
        omega = 2 * math.pi * f
        assert np.abs(np.diff(traj.velocity_m_s)).max() <= a * omega**2 * traj.dt_s * 1.0001
        assert np.allclose(np.gradient(traj.position_m, traj.dt_s), traj.velocity_m_s, atol=a * omega**2 * traj.dt_s)


# ----------------------------------------------------------------------------- coverage


def _span(values, lo, hi) -> float:
    return (max(values) - min(values)) / (hi - lo)


@pytest.mark.parametrize("direction", [1, -1])
def test_stroke_draws_cover_their_ranges(draws, direction):
    trajs = draws[direction]
    starts = [t.description["start_m"] for t in trajs]
    ends = [t.description["end_m"] for t in trajs]
    speeds = [t.description["speed_m_s"] for t in trajs]
    lengths = [abs(e - s) for s, e in zip(starts, ends)]
    lowest, highest = (starts, ends) if direction > 0 else (ends, starts)
    assert min(lowest) - LOW < 0.02 * (HIGH - LOW) and HIGH - max(highest) < 0.02 * (HIGH - LOW)
    assert _span(starts, LOW, HIGH) > 0.8 and _span(ends, LOW, HIGH) > 0.8
    assert max(lengths) > 0.8 * (HIGH - LOW) and min(lengths) < 2 * RANGES.min_stroke_m
    assert _span(speeds, RANGES.min_speed_m_s, ref.speed_limit_m_s(direction)) > 0.95
    quintic = [t.description for t in trajs if t.description["kind"] == "quintic"]
    blends = [d["blend_s"] for d in quintic]
    assert _span(blends, *RANGES.blend_time_s) > 0.9
    assert _span([t.description["initial_rest_s"] for t in trajs], *RANGES.initial_rest_s) > 0.95
    assert _span([t.description["final_dwell_s"] for t in trajs], *RANGES.final_dwell_s) > 0.95
    # 300 draws at p = 0.7: standard deviation of the share 0.026
    assert len(quintic) / N_DRAWS == pytest.approx(0.7, abs=0.08)


def test_full_draws_cover_both_families(draws):
    trajs = draws[0]
    families = [t.description["family"] for t in trajs]
    assert families.count("multi_segment") / N_DRAWS == pytest.approx(0.6, abs=0.08)
    multi = [t.description for t in trajs if t.description["family"] == "multi_segment"]
    assert {d["n_strokes"] for d in multi} == set(range(RANGES.segments[0], RANGES.segments[1] + 1))
    assert {d["kind"] for d in multi} == {"quintic", "ramp"}
    sines = [t.description for t in trajs if t.description["family"] == "sinusoid"]
    assert _span([d["amplitude_m"] for d in sines], *RANGES.amplitude_m) > 0.8
    assert _span([d["frequency_hz"] for d in sines], *RANGES.frequency_hz) > 0.8
    assert {d["cycles"] for d in sines} == set(range(RANGES.cycles[0], RANGES.cycles[1] + 1))
    assert {d["start"] for d in sines} == {"low", "high"}
    peak = [d["speed_m_s"] for d in sines]
    assert max(peak) > 0.9 * ref.speed_limit_m_s(0)


def test_ranges_change_the_draws():
    narrow = ref.ReferenceRanges(stroke_families=(("ramp", 1.0),), min_speed_m_s=0.1, final_dwell_s=(0.5, 0.5))
    rng = np.random.default_rng(5)
    for _ in range(20):
        desc = ref.draw(-1, rng, narrow).description
        assert desc["kind"] == "ramp" and desc["speed_m_s"] >= 0.1 and desc["final_dwell_s"] == 0.5


@pytest.mark.parametrize("change, match", [
    (dict(end_margin_m=0.0), "end_margin_m"),
    (dict(min_speed_m_s=0.5), "min_speed_m_s"),
    (dict(blend_time_s=(1.0, 0.5)), "blend_time_s"),
    (dict(segments=(1, 3)), "segments"),
    (dict(stroke_families=(("sine", 1.0),)), "stroke_families"),
    (dict(full_families=(("sinusoid", 0.0),)), "full_families"),
    (dict(speed_margin=1.2), "speed_margin"),
])
def test_bad_ranges_are_refused(change, match):
    with pytest.raises((TypeError, ValueError), match=match):
        ref.ReferenceRanges(**change)


def test_draw_refuses_bad_arguments():
    with pytest.raises(ValueError, match="direction"):
        ref.draw(2, np.random.default_rng(0))
    with pytest.raises(TypeError, match="rng"):
        ref.draw(1, 0)
    with pytest.raises(TypeError, match="ranges"):
        ref.draw(1, np.random.default_rng(0), ranges={})


# ----------------------------------------------------------------------------- builders


def test_stroke_reproduces_the_thesis_quintic_stroke():
    thesis = tr.quintic(1)
    mine = ref.stroke(tr.LOW_M, tr.HIGH_M, tr.CRUISE_SPEED_M_S, blend_time_s=tr.BLEND_TIME_S,
                      initial_rest_s=tr.INITIAL_DWELL_S, final_dwell_s=tr.MIDDLE_DWELL_S)
    n = len(mine)
    assert n == thesis.evaluation_window[1]  # rest + stroke + dwell at the far end
    for key in ("position_m", "velocity_m_s", "acceleration_m_s2"):
        assert np.allclose(getattr(mine, key), getattr(thesis, key)[:n], atol=1e-12, rtol=0)
    assert mine.direction == 1 and mine.evaluation_window == (0, n)


def test_ramp_stroke_steps_the_velocity():
    r = ref.stroke(0.7, 0.3, 0.1, kind="ramp", initial_rest_s=0.5, final_dwell_s=0.25)
    assert r.direction == -1 and r.duration_s == pytest.approx(0.5 + 4.0 + 0.25)
    assert np.abs(np.diff(r.velocity_m_s)).max() == pytest.approx(0.1)
    assert not r.acceleration_m_s2.any()
    assert r.position_m[-1] == pytest.approx(0.3, abs=1e-12)
    assert r.description == {"family": "stroke", "kind": "ramp", "start_m": 0.7, "end_m": 0.3, "speed_m_s": 0.1,
                             "blend_s": 0.0, "initial_rest_s": 0.5, "final_dwell_s": 0.25}


def test_multi_segment_visits_every_end():
    m = ref.multi_segment(0.2, [0.6, 0.4, 0.8], [0.15, 0.2, 0.05], [0.5, 0.3, 1.0], blend_time_s=[0.5, 0.5, 1.0])
    durations = [0.4 / 0.15 + 0.5, 0.2 / 0.2 + 0.5, 0.4 / 0.05 + 1.0]
    assert m.duration_s == pytest.approx(1.0 + sum(durations) + 0.5 + 0.3 + 1.0, abs=1e-3)
    t_end_1 = 1.0 + durations[0]
    k = int(round(t_end_1 / m.dt_s))
    assert m.position_m[k] == pytest.approx(0.6, abs=1e-9)
    assert m.position_m[-1] == pytest.approx(0.8, abs=1e-9)
    assert m.velocity_m_s.max() == pytest.approx(0.15, abs=1e-9) and m.velocity_m_s.min() == pytest.approx(-0.2, abs=1e-9)
    assert m.direction == 0 and m.description["n_strokes"] == 3


@pytest.mark.parametrize("kwargs, match", [
    (dict(start_m=0.2, ends_m=[0.6, 0.4], speeds_m_s=[0.1, 0.1], dwells_s=[0, 0], direction=1), "direction"),
    (dict(start_m=0.2, ends_m=[0.25], speeds_m_s=[0.1], dwells_s=[0], blend_time_s=0.8), "blend_time_s"),
    (dict(start_m=0.2, ends_m=[0.9], speeds_m_s=[0.1], dwells_s=[0]), "ends_m"),
    (dict(start_m=0.2, ends_m=[0.2], speeds_m_s=[0.1], dwells_s=[0]), "repeats"),
    (dict(start_m=0.2, ends_m=[0.5], speeds_m_s=[0.0], dwells_s=[0]), "speeds_m_s"),
    (dict(start_m=0.2, ends_m=[0.5], speeds_m_s=[0.1], dwells_s=[0, 1]), "equal length"),
    (dict(start_m=0.2, ends_m=[0.5], speeds_m_s=[0.1], dwells_s=[0], kind="sine"), "kind"),
])
def test_multi_segment_refuses_bad_input(kwargs, match):
    with pytest.raises((TypeError, ValueError), match=match):
        ref.multi_segment(**kwargs)


def test_sinusoid_shape_and_limits():
    s = ref.sinusoid(0.4, 0.2, 0.15, 2, start="high", initial_rest_s=0.5, final_dwell_s=0.5)
    assert s.duration_s == pytest.approx(0.5 + 2 / 0.15 + 0.5, abs=1e-3)
    assert s.position_m.max() == pytest.approx(0.6, abs=1e-9) and s.position_m.min() == pytest.approx(0.2, abs=1e-6)
    assert np.abs(s.velocity_m_s).max() == pytest.approx(0.2 * 2 * math.pi * 0.15, rel=1e-4)
    assert s.velocity_m_s[0] == 0.0 and s.velocity_m_s[-1] == 0.0
    first_move = np.flatnonzero(s.velocity_m_s)[0]
    assert s.velocity_m_s[first_move + 10] < 0.0  # "high" starts downwards
    with pytest.raises(ValueError, match="centre_m"):
        ref.sinusoid(0.1, 0.2, 0.15, 1)
    with pytest.raises(ValueError, match="cycles"):
        ref.sinusoid(0.4, 0.2, 0.15, 0)
    with pytest.raises(ValueError, match="start"):
        ref.sinusoid(0.4, 0.2, 0.15, 1, start="middle")


def test_description_is_plain_copied_and_ignored_by_equality():
    base = ref.stroke(0.2, 0.5, 0.1)
    same = dataclasses.replace(base, description={"family": "other"})
    assert same == base and same.description != base.description
    source = {"family": "stroke", "n": np.int64(3), "x": np.float32(0.5)}
    traj = dataclasses.replace(base, description=source)
    source["family"] = "changed"
    assert traj.description == {"family": "stroke", "n": 3, "x": 0.5}
    assert type(traj.description["n"]) is int and type(traj.description["x"]) is float
    assert pickle.loads(pickle.dumps(traj)).description == traj.description
    assert copy.deepcopy(traj).description == traj.description
    assert tr.quintic(1).description == {}
    for bad in ({"x": [1.0]}, {"x": math.nan}, {"x": True}, {1: 1.0}, [("x", 1.0)]):
        with pytest.raises(TypeError, match="description"):
            dataclasses.replace(base, description=bad)
