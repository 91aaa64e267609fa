"""Reference trajectories of chapter 4 and the blend-time check against section 7.1.3 (docs/model.md)."""
from __future__ import annotations

import copy
import pickle

import numpy as np
import pytest
from scipy import signal

from svdp_gym.task import trajectories as tr

V = 0.1875


@pytest.mark.parametrize("direction", [1, -1])
def test_quintic_is_smooth_and_exact(direction):
    q = tr.quintic(direction)
    lo, hi = (0.1, 0.65)
    assert q.position_m[0] == pytest.approx(lo if direction > 0 else hi, abs=1e-12)
    assert q.position_m[-1] == pytest.approx(q.position_m[0], abs=1e-12)
    assert q.position_m.max() == pytest.approx(hi, abs=1e-12)
    assert q.position_m.min() == pytest.approx(lo, abs=1e-12)
    assert q.velocity_m_s.max() == pytest.approx(V, abs=1e-12)
    assert q.velocity_m_s.min() == pytest.approx(-V, abs=1e-12)
    # no velocity steps: per-sample change bounded by peak acceleration * dt
    a_peak = 15.0 / 8.0 * V / 0.8
    assert np.abs(q.acceleration_m_s2).max() == pytest.approx(a_peak, rel=1e-6)   # measured exact
    assert np.abs(np.diff(q.velocity_m_s)).max() <= a_peak * q.dt_s * 1.0001
    # no acceleration steps: per-sample change bounded by peak jerk * dt (jerk = 60 v/T^2 * u(1-u)(1-2u));
    # measured 3e-6 below the bound
    j_peak = 60.0 * V / 0.8**2 * 0.0962251
    assert np.abs(np.diff(q.acceleration_m_s2)).max() <= j_peak * q.dt_s * 1.0001
    # the arrays agree with each other: central differences measured within 2.8e-7 m/s and
    # 3.6e-6 m/s^2 (the O(dt^2) difference error); bounds 1e-6 and 1e-5
    assert np.allclose(np.gradient(q.position_m, q.dt_s), q.velocity_m_s, rtol=0.0, atol=1e-6)
    assert np.allclose(np.gradient(q.velocity_m_s, q.dt_s), q.acceleration_m_s2, rtol=0.0, atol=1e-5)
    # stroke length from the velocity integral
    moving = q.velocity_m_s * direction > 0
    v_moving = np.where(moving, q.velocity_m_s, 0.0)
    assert 0.5 * np.sum(v_moving[1:] + v_moving[:-1]) * q.dt_s == pytest.approx(direction * 0.55, rel=1e-6)


def test_default_timings():
    q = tr.quintic(1)
    stroke = 0.55 / V + 0.8  # 3.733 s
    assert q.duration_s == pytest.approx(1.0 + stroke + 1.0 + stroke + 0.5, abs=1e-3)
    assert len(q) == q.time_s.size == int(np.floor(q.duration_s / 1e-3 + 1e-6)) + 1
    assert q.time_s[0] == 0.0 and np.allclose(np.diff(q.time_s), 1e-3)
    assert q.sample(999) == (0.1, 0.0, 0.0)
    # the positive stroke decelerates over 3.93-4.73 s, covering the thesis' 4.4 s undershoot
    k = 4400
    assert 0 < q.velocity_m_s[k] < V and q.acceleration_m_s2[k] < 0
    r = tr.ramp(1)
    assert r.duration_s == pytest.approx(1.0 + 0.55 / V + 1.0 + 0.55 / V + 0.5, abs=1e-3)


@pytest.mark.parametrize("direction", [1, -1])
def test_windows(direction):
    for traj in (tr.quintic(direction), tr.ramp(direction)):
        start, stop = traj.evaluation_window
        assert traj.direction == direction
        v = traj.velocity_m_s
        assert v[start - 1] == 0.0 and v[start] * direction >= 0.0 and v[start + 1] * direction > 0.0
        assert np.all(v[start:stop] * direction >= 0.0)  # only the direction's own stroke
        assert v[stop] * direction <= 0.0 and v[stop + 2] * direction < 0.0  # return stroke starts
        # stroke plus the 1 s dwell at the far end
        far = 0.65 if direction > 0 else 0.1
        assert np.allclose(traj.position_m[stop - 1000 : stop], far, atol=1e-9)
    for traj in (tr.full(), tr.full("ramp", "650mm")):
        assert traj.direction == 0 and traj.evaluation_window == (0, len(traj))
    assert tr.full("quintic", "650mm").position_m[0] == pytest.approx(0.65)
    assert np.array_equal(tr.full().position_m, tr.quintic(1).position_m)


def test_ramp_has_velocity_steps():
    r = tr.ramp(1)
    dv = np.diff(r.velocity_m_s)
    steps = np.flatnonzero(np.abs(dv) > 1e-9)
    assert len(steps) == 4 and np.allclose(np.abs(dv[steps]), V)
    assert np.all(r.acceleration_m_s2 == 0.0)
    assert r.position_m.max() == pytest.approx(0.65, abs=1e-12)
    assert r.position_m[-1] == pytest.approx(0.1, abs=1e-12)
    cruising = (r.velocity_m_s[:-1] == V) & (r.velocity_m_s[1:] == V)
    assert cruising.sum() > 2900 and np.allclose(np.diff(r.position_m)[cruising], V * 1e-3, atol=1e-12)


def test_sample_clamps_and_pickles():
    q = tr.quintic(-1)
    assert q.sample(len(q)) == (q.position_m[-1], 0.0, 0.0)
    assert q.sample(10**9) == (q.position_m[-1], 0.0, 0.0)
    assert q.sample(2000) == (q.position_m[2000], q.velocity_m_s[2000], q.acceleration_m_s2[2000])
    assert all(type(x) is float for x in q.sample(5))
    with pytest.raises(ValueError, match="k"):
        q.sample(-1)
    assert pickle.loads(pickle.dumps(q)) == q and copy.deepcopy(q) == q
    with pytest.raises(ValueError):
        q.position_m[0] = 0.3  # read-only


def test_custom_trajectories():
    t = np.linspace(0.0, 2.0, 41)  # 50 ms samples
    x = 0.3 + 0.05 * np.sin(np.pi * t)
    a = tr.from_arrays(t, x)
    assert len(a) == 2001 and a.evaluation_window == (0, 2001) and a.direction == 0
    # velocity of the interpolated 50 ms samples: measured within 1.12e-3 m/s of the exact one
    assert np.allclose(a.velocity_m_s, 0.05 * np.pi * np.cos(np.pi * a.time_s), rtol=0.0, atol=1.5e-3)
    b = tr.from_arrays(t + 5.0, x, 0.05 * np.pi * np.cos(np.pi * t), np.zeros_like(t), direction=1)
    assert b.time_s[0] == 0.0 and b.direction == 1
    fn = lambda s: (0.3 + 0.1 * s, 0.1, 0.0)  # noqa: E731
    c = tr.from_callable(fn, 1.0)
    assert len(c) == 1001 and c.position_m[-1] == pytest.approx(0.4)
    assert tr.make_trajectory((fn, 1.0), 0) == c
    assert tr.make_trajectory({"time_s": t, "position_m": x}, 0) == a
    assert tr.make_trajectory(c, 0) is c


def test_make_trajectory():
    assert tr.make_trajectory("quintic", 1) == tr.quintic(1)
    assert tr.make_trajectory("ramp", -1, "650mm") == tr.ramp(-1)
    assert tr.make_trajectory("quintic", 0, "650mm") == tr.full("quintic", "650mm")
    assert tr.make_trajectory("ramp", 0).name == "full_ramp_100mm"
    with pytest.raises(ValueError, match="quintic"):
        tr.make_trajectory("sine", 1)
    with pytest.raises(ValueError, match="100mm"):
        tr.make_trajectory("quintic", 1, "650mm")
    with pytest.raises(ValueError, match="650mm"):
        tr.make_trajectory("quintic", -1, "100mm")
    with pytest.raises(ValueError, match="start"):
        tr.make_trajectory("quintic", 0, "200mm")
    with pytest.raises(ValueError, match="direction"):
        tr.make_trajectory(tr.quintic(1), -1)
    with pytest.raises(ValueError, match="starts at"):
        tr.make_trajectory((lambda s: (0.3, 0.0, 0.0), 1.0), 0, "100mm")
    with pytest.raises(TypeError, match="duration_s"):
        tr.make_trajectory(lambda s: (0.3, 0.0, 0.0), 0)
    with pytest.raises(TypeError):
        tr.make_trajectory(3.0, 1)
    with pytest.raises(ValueError, match="direction"):
        tr.make_trajectory("quintic", 2)


def test_validation_errors():
    t = np.arange(5) * 1e-3
    ok = dict(time_s=t, position_m=np.full(5, 0.1), velocity_m_s=np.zeros(5), acceleration_m_s2=np.zeros(5),
              evaluation_window=(0, 5), direction=0, name="x")
    tr.Trajectory(**ok)
    bad = [
        (dict(position_m=np.full(4, 0.1)), ValueError, "lengths"),
        (dict(position_m=np.full(5, 0.9)), ValueError, r"\[0, 0.863\]"),
        (dict(velocity_m_s=np.array([0, 0, np.nan, 0, 0])), ValueError, "finite"),
        (dict(acceleration_m_s2=np.zeros((5, 1))), ValueError, "1-D"),
        (dict(time_s=t[:1], position_m=[0.1], velocity_m_s=[0.0], acceleration_m_s2=[0.0]), ValueError, "2 samples"),
        (dict(time_s=t * 2), ValueError, "dt_s"),
        (dict(evaluation_window=(3, 3)), ValueError, "evaluation_window"),
        (dict(evaluation_window=(0, 6)), ValueError, "evaluation_window"),
        (dict(direction=2), ValueError, "direction"),
        (dict(direction=1.0), TypeError, "direction"),
    ]
    for change, exc, match in bad:
        with pytest.raises(exc, match=match):
            tr.Trajectory(**{**ok, **change})
    with pytest.raises(ValueError, match="direction"):
        tr.quintic(0)
    with pytest.raises(TypeError, match="direction"):
        tr.ramp(True)
    with pytest.raises(ValueError, match="blend_time_s"):
        tr.quintic(1, blend_time_s=3.0)
    with pytest.raises(ValueError, match="blend_time_s"):
        tr.quintic(1, blend_time_s=0.0)
    with pytest.raises(ValueError, match="high_m"):
        tr.quintic(1, high_m=0.9)
    with pytest.raises(ValueError, match="initial_dwell_s"):
        tr.ramp(1, initial_dwell_s=-1.0)
    with pytest.raises(ValueError, match="kind"):
        tr.full("step")
    with pytest.raises(ValueError, match="strictly increasing"):
        tr.from_arrays([0.0, 0.0, 1.0], [0.1, 0.1, 0.1])
    with pytest.raises(ValueError, match=r"\[0, 0.863\]"):
        tr.from_arrays([0.0, 1.0], [0.1, 1.0])
    with pytest.raises(TypeError, match="fn"):
        tr.from_callable(3, 1.0)
    with pytest.raises(ValueError, match="duration_s"):
        tr.from_callable(lambda s: (0.1, 0, 0), -1.0)


# --------------------------------------------------------------------------- blend time, section 7.1.3


def _conservative_positive_closed_loop() -> signal.StateSpace:
    """Linear figure-7.6 loop: G_s+ (7.1), C_v (7.2), P position gain 4.8 (7.4), v_ref feed-forward.

    The feed-forward enters the velocity command: v_cmd = v_ref + 4.8 (x_ref - x), the
    velocity controller acts on v_cmd - v. Inputs (x_ref, v_ref), outputs (v, x).
    """
    ag, bg, cg, _ = signal.tf2ss([1.8], [1.0, 11.4, 2569.0])
    ac, bc, cc, _ = signal.tf2ss([15.6e6], np.polymul([1.0, 0.0], np.polymul([1.0, 34.0], [1.0, 34.0])))
    kp = 4.8
    n = 2 + 3 + 1
    g, c, x = slice(0, 2), slice(2, 5), 5
    a = np.zeros((n, n))
    b = np.zeros((n, 2))
    a[g, g] = ag
    a[g, c] = bg @ cc
    a[c, c] = ac
    a[c, g] = -bc @ cg
    a[c, x] = -kp * bc[:, 0]
    b[c, 0] = kp * bc[:, 0]
    b[c, 1] = bc[:, 0]
    a[x, g] = cg[0]
    out = np.zeros((2, n))
    out[0, g] = cg[0]
    out[1, x] = 1.0
    return signal.StateSpace(a, b, out, np.zeros((2, 2)))


@pytest.mark.parametrize(("blend", "rms_mm_s", "max_mm_s", "window_rms_mm_s"),
                         [(0.5, 25.88, 69.76, 26.35), (0.8, 16.15, 37.56, 15.29), (1.0, 11.85, 24.26, 10.95)])
def test_blend_time_linear_closed_loop_error(blend, rms_mm_s, max_mm_s, window_rms_mm_s):
    """Why the default blend is 0.8 s (docs/model.md): on the linear loop the velocity error is the
    type-1 ramp error, set by the blend's peak acceleration. The thesis' nonlinear simulation of
    this controller reports 15.44 / 38 mm/s rms / max (section 7.1.3); 0.8 s gives 16.15 / 37.56,
    0.5 s and 1.0 s miss by far. Figures measured here (scipy lsim); bound 1 %."""
    q = tr.quintic(1, blend_time_s=blend)
    _, y, _ = signal.lsim(_conservative_positive_closed_loop(), np.c_[q.position_m - 0.1, q.velocity_m_s], q.time_s)
    err = q.velocity_m_s - y[:, 0]
    # the positive stroke while it moves (start of motion to end of motion)
    t0 = 1.0
    t1 = t0 + 0.55 / V + blend
    stroke = (q.time_s >= t0) & (q.time_s <= t1)
    rms = np.sqrt(np.mean(err[stroke] ** 2)) * 1e3
    peak = np.abs(err[stroke]).max() * 1e3
    assert rms == pytest.approx(rms_mm_s, rel=0.01)
    assert peak == pytest.approx(max_mm_s, rel=0.01)
    # the evaluation window (stroke + 1 s dwell), over which the env's metrics are taken
    s, e = q.evaluation_window
    assert np.sqrt(np.mean(err[s:e] ** 2)) * 1e3 == pytest.approx(window_rms_mm_s, rel=0.01)
