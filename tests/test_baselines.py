"""Thesis baseline controllers: design figures (chapter 7), discretisation (section 8.1),
linear closed loop, policy API. The figures are printed by ``python -m studies.thesis_design``."""
from __future__ import annotations

import pickle
from dataclasses import replace

import numpy as np
import pytest
from scipy import signal

import baselines
from baselines.controllers import BlendedController, CascadeController
from baselines.designs import CONTROLLER_DESIGNS, discretise
from baselines.policy import observation_signals
from svdp_gym.constants import CONTROL_PERIOD_S
from svdp_gym.plant.parameters import NOMINAL
from svdp_gym.task.observation import INDEX, SCALES, SIZE
from svdp_gym.plant.parameters import RPM_TO_RAD_S
from studies.linear_closed_loop import linear_quintic_errors, tune_anti_windup
from studies.thesis_acceptance import THESIS
from studies.thesis_design import PUBLISHED_DESIGN_FIGURES, design_deviation, design_figures, discrete_vs_continuous
from studies.transfer_functions import loop_figures

# --------------------------------------------------------------------------------------
# Design figures vs chapter 7
# --------------------------------------------------------------------------------------

THESIS_TF_TOLERANCES = {"gm": 0.3, "pm": 1.5, "bw": 0.04}
"""On the thesis' own transfer functions the largest deviations are 0.11 dB (cons- velocity
GM), 0.89 deg (HP+ velocity PM) and 2.0 % (HP+ velocity crossover)."""

PUBLISHED = [pytest.param(*row[:5], id=f"{row[0]}-{row[1]}-{row[2]}") for row in PUBLISHED_DESIGN_FIGURES]


@pytest.fixture(scope="module")
def figures():
    return {name: design_figures(name) for name in CONTROLLER_DESIGNS}


def assert_matches_published(value: float, published: float, kind: str, tolerances: dict[str, float]) -> None:
    dev = design_deviation(value, published, kind)
    assert abs(dev) <= tolerances[kind], f"{value:.3f} vs published {published} (deviation {dev:+.3f})"


@pytest.mark.parametrize("name,loop,attr,published,kind", PUBLISHED)
def test_design_figures_match_thesis(figures, name, loop, attr, published, kind):
    assert_matches_published(getattr(getattr(figures[name], loop), attr), published, kind, THESIS_TF_TOLERANCES)


@pytest.mark.parametrize("name,wn", [("high_performance_positive", 58.1), ("high_performance_negative", None)])
def test_active_damping_gives_zeta_0_71(figures, name, wn):
    """Section 7.3.2: zeta 0.71 at 58.1 rad/s (measured 0.695 / 57.9; HP- 0.706)."""
    f = figures[name]
    assert abs(f.damped_damping_ratio - 1.0 / np.sqrt(2.0)) < 0.03
    if wn is not None:
        assert abs(f.damped_natural_frequency_rad_s / wn - 1.0) < 0.02


def test_undamped_plants_match_chapter_5(figures):
    """Section 5.5: G_s+ 8.07 Hz, zeta 0.11; G_s- 84.2 rad/s, zeta 0.138."""
    assert figures["conservative_positive"].damped_natural_frequency_rad_s == pytest.approx(2 * np.pi * 8.07, rel=0.01)
    assert figures["conservative_positive"].damped_damping_ratio == pytest.approx(0.11, abs=0.01)
    assert figures["conservative_negative"].damped_natural_frequency_rad_s == pytest.approx(84.2, rel=0.01)
    assert figures["conservative_negative"].damped_damping_ratio == pytest.approx(0.138, abs=0.005)


def test_plant_can_be_passed_as_lti_or_tuple():
    """A linear model from elsewhere plugs in as (num, den) or scipy lti."""
    design = CONTROLLER_DESIGNS["conservative_positive"]
    ref = design_figures(design)
    for plant in (signal.lti([1.8], [1.0, 11.4, 2569.0]), ((1.8,), (1.0, 11.4, 2569.0))):
        f = design_figures(design, plant)
        assert f.velocity.gain_margin_db == pytest.approx(ref.velocity.gain_margin_db, abs=1e-6)
        assert f.position.bandwidth_rad_s == pytest.approx(ref.position.bandwidth_rad_s, rel=1e-6)
    with pytest.raises(ValueError, match="design must be one of"):
        design_figures("pid")


def test_loop_figures_known_case():
    # L = 1 / (s (s+1)^2): GM = 20 log10(2) = 6.02 dB at 1 rad/s
    f = loop_figures(((1.0,), (1.0, 2.0, 1.0, 0.0)))
    assert f.gain_margin_db == pytest.approx(6.0206, abs=1e-3)
    assert f.phase_crossover_rad_s == pytest.approx(1.0, rel=1e-4)


# --------------------------------------------------------------------------------------
# Discretisation (section 8.1)
# --------------------------------------------------------------------------------------

@pytest.mark.parametrize("name", list(CONTROLLER_DESIGNS))
def test_discrete_matches_continuous_below_100_rad_s(name):
    """Largest errors below 100 rad/s: 0.233 % (cons+) and 0.043 deg (cons-); bound 0.3 %, 0.06 deg."""
    r = discrete_vs_continuous(name, w=np.logspace(-1, 2, 300))
    assert np.max(np.abs(r["magnitude_ratio_error"])) < 0.003
    assert np.max(np.abs(r["phase_error_deg"])) < 0.06


@pytest.mark.parametrize("name", list(CONTROLLER_DESIGNS))
def test_split_realisation_equals_tustin_of_whole_controller(name):
    d = CONTROLLER_DESIGNS[name]
    num_z, den_z, _ = signal.cont2discrete((d.velocity_num, d.velocity_den), CONTROL_PERIOD_S, method="bilinear")
    parts = discretise(d)
    z = np.exp(1j * np.logspace(-1, 3.4, 50) * CONTROL_PERIOD_S)
    whole = np.polyval(np.squeeze(num_z), z) / np.polyval(den_z, z)
    split = parts.proportional + (np.polyval(parts.filter_tf[0], z) / np.polyval(parts.filter_tf[1], z)) * (
        np.polyval(parts.integrator_tf[0], z) / np.polyval(parts.integrator_tf[1], z))
    np.testing.assert_allclose(split, whole, rtol=1e-6)


def test_eq_8_2_coefficients():
    """The realisation the controller runs (filter x integrator) has the thesis' eq. (8.2)."""
    parts = discretise(CONTROLLER_DESIGNS["conservative_positive"])
    num_z = np.polymul(parts.filter_tf[0], parts.integrator_tf[0])
    den_z = np.polymul(parts.filter_tf[1], parts.integrator_tf[1])
    num_z, den_z = num_z / den_z[0], den_z / den_z[0]
    np.testing.assert_allclose(num_z, [1.9e-3, 5.7e-3, 5.7e-3, 1.9e-3], rtol=0.03)
    np.testing.assert_allclose(den_z, [1.0, -2.9, 2.9, -0.9], atol=0.05)


# --------------------------------------------------------------------------------------
# Linear closed loop: feed-forward form, K_t
# --------------------------------------------------------------------------------------

def test_linear_ramp_error_of_conservative_positive_is_the_thesis_figure():
    """The thesis' feed-forward (v_ref into the velocity setpoint) on G_s+ (eq. 5.26), the env's
    0.8 s blend and its window (stroke + 1 s dwell): 15.11 / 37.7 mm/s rms / max against the
    15.44 / 38 of section 7.1.3 (bound 5 %). The figure pins the blend time: 0.5 s gives
    24.4 mm/s (+58 %), 1.0 s 11.0 mm/s (-29 %)."""
    published = THESIS[("conservative", "positive", "quintic")]
    design = CONTROLLER_DESIGNS["conservative_positive"]
    m = linear_quintic_errors(design)
    assert m["rms_velocity_error_mm_s"] == pytest.approx(published["rms_velocity_error_mm_s"], rel=0.05)
    assert m["max_velocity_error_mm_s"] == pytest.approx(published["max_velocity_error_mm_s"], rel=0.05)
    for blend_s in (0.5, 1.0):
        other = linear_quintic_errors(design, blend_s=blend_s)["rms_velocity_error_mm_s"]
        assert abs(other / published["rms_velocity_error_mm_s"] - 1.0) > 0.2


@pytest.mark.parametrize("name,family,direction", [
    ("conservative_negative", "conservative", "negative"),
    ("high_performance_positive", "high_performance", "positive"),
    ("high_performance_negative", "high_performance", "negative")])
def test_linear_errors_below_published_nonlinear(name, family, direction):
    """Measured 5.37 / 1.14 / 0.44 mm/s against the thesis' nonlinear 8.00 / 2.45 / 1.27."""
    published = THESIS[(family, direction, "quintic")]["rms_velocity_error_mm_s"]
    assert linear_quintic_errors(CONTROLLER_DESIGNS[name])["rms_velocity_error_mm_s"] < 0.8 * published


@pytest.mark.parametrize("name", list(CONTROLLER_DESIGNS))
def test_anti_windup_default_is_near_the_tuned_optimum(name):
    d = CONTROLLER_DESIGNS[name]
    candidates = np.array([0.0, d.anti_windup_gain, *np.geomspace(2e-4, 4e-3, 6)])
    _, rms = tune_anti_windup(d, candidates)
    assert rms[1] < 0.97 * rms[0]  # anti-windup helps after the saturating step (measured 6-12 % lower)
    assert rms[1] <= 1.02 * rms.min()


# --------------------------------------------------------------------------------------
# Policy API
# --------------------------------------------------------------------------------------

ALL = [(n, d) for n in ("conservative", "high_performance") for d in ("positive", "negative", "full")] + [("blended", "full")]


def _obs(n=1, **phys):
    obs = np.zeros((n, SIZE), dtype=np.float32)
    obs[:, INDEX["position"]] = 0.375 / SCALES[INDEX["position"]]
    obs[:, INDEX["reference_position"]] = 0.375 / SCALES[INDEX["reference_position"]]
    for k, v in phys.items():
        obs[:, INDEX[k]] = np.asarray(v) / SCALES[INDEX[k]]
    return obs


def test_available_and_unknown_name():
    assert baselines.available() == ["conservative", "high_performance", "blended", "scheduled"]
    with pytest.raises(ValueError, match="conservative.*high_performance.*blended"):
        baselines.make("pid", "positive")
    with pytest.raises(ValueError, match="full"):
        baselines.make("blended", "positive")
    with pytest.raises(ValueError, match="positive"):
        baselines.make("conservative", "up")


@pytest.mark.parametrize("name,direction", ALL)
def test_predict_shapes_and_dtypes(name, direction):
    policy = baselines.make(name, direction)
    a, state = policy.predict(_obs(1)[0])
    assert a.shape == (2,) and a.dtype == np.float32
    a, state = policy.predict(_obs(4), state=None, episode_start=np.ones(4, dtype=bool))
    assert a.shape == (4, 2) and a.dtype == np.float32
    assert state.shape[0] == 4
    a2, state2 = policy.predict(_obs(4), state=state, episode_start=np.zeros(4, dtype=bool), deterministic=True)
    assert a2.shape == (4, 2) and state2.shape == state.shape
    with pytest.raises(ValueError, match="observation"):
        policy.predict(np.zeros(15, dtype=np.float32))
    with pytest.raises(ValueError, match="finite"):
        policy.predict(np.full(SIZE, np.nan, dtype=np.float32))


@pytest.mark.parametrize("name,direction", ALL)
def test_actions_bounded_and_finite_on_random_observations(name, direction):
    rng = np.random.default_rng(0)
    policy = baselines.make(name, direction)
    state = None
    for k in range(300):
        obs = rng.normal(0.0, 3.0, size=(8, SIZE)).astype(np.float32)
        a, state = policy.predict(obs, state=state, episode_start=rng.random(8) < 0.05)
        assert np.all(np.isfinite(a)) and np.all(np.abs(a) <= 1.0)
        assert np.all(np.isfinite(state))


@pytest.mark.parametrize("name,direction", ALL)
def test_episode_start_resets_only_that_row(name, direction):
    policy = baselines.make(name, direction)
    obs = _obs(2, reference_velocity=[0.05, -0.05], velocity=[0.0, 0.0], p_piston=[10e5, 30e5], p_rod=[5e5, 20e5])
    state = None
    for _ in range(50):
        a, state = policy.predict(obs, state=state)
    reset_a, state_r = policy.predict(obs, state=state, episode_start=[True, False])
    fresh_a, _ = baselines.make(name, direction).predict(obs[:1], episode_start=[True])
    cont_a, _ = policy.predict(obs, state=state, episode_start=[False, False])
    np.testing.assert_allclose(reset_a[0], fresh_a[0], atol=1e-6)
    np.testing.assert_allclose(reset_a[1], cont_a[1], atol=1e-6)
    assert not np.allclose(reset_a[0], cont_a[0])


def test_internal_state_and_reset():
    policy = baselines.make("conservative", "positive")
    obs = _obs(1, reference_velocity=0.1)[0]
    first, _ = policy.predict(obs)
    for _ in range(20):
        later, _ = policy.predict(obs)
    assert later[0] > first[0]  # the integrator ramps the servo speed up
    policy.reset()
    again, _ = policy.predict(obs)
    np.testing.assert_allclose(again, first)


@pytest.mark.parametrize("name,direction", ALL)
def test_pickle_roundtrip_continues_identically(name, direction):
    policy = baselines.make(name, direction)
    obs = _obs(3, reference_velocity=[0.1, -0.1, 0.0], p_piston=[5e5, 30e5, 20e5])
    for _ in range(10):
        policy.predict(obs)
    clone = pickle.loads(pickle.dumps(policy))
    a1, s1 = policy.predict(obs)
    a2, s2 = clone.predict(obs)
    np.testing.assert_array_equal(a1, a2)
    np.testing.assert_array_equal(s1, s2)



def test_action_is_servo_command_over_the_servo_limit():
    """action[0] = controller command / limit: same rad/s for any limit until it saturates there."""
    nominal = NOMINAL.servo_speed_limit_rad_s
    lower = 2000.0 * RPM_TO_RAD_S
    obs = _obs(1, reference_velocity=0.05)[0]
    a_nom, _ = baselines.make("conservative", "positive").predict(obs)
    a_low, _ = baselines.make("conservative", "positive", servo_limit_rad_s=lower).predict(obs)
    assert 0.0 < abs(a_nom[0]) < 1.0
    assert a_low[0] * lower == pytest.approx(a_nom[0] * nominal, rel=1e-6)
    obs = _obs(1, reference_velocity=0.25)[0]
    policy = baselines.make("conservative", "positive")
    policy.set_servo_limit(lower)
    for _ in range(3000):
        a, state = policy.predict(obs)
    assert a[0] == pytest.approx(1.0)
    servo, _, _ = policy.controller.step(observation_signals(obs[None, :]), state, policy.servo_limit_rad_s)
    assert servo[0] == pytest.approx(lower)


def test_per_row_servo_limits_match_single_limit_policies():
    limits = np.array([2000.0, 3000.0]) * RPM_TO_RAD_S
    obs = _obs(2, reference_velocity=[0.05, 0.05])
    policy = baselines.make("high_performance", "full", servo_limit_rad_s=limits)
    a, _ = policy.predict(obs, episode_start=[True, True])
    for row, limit in enumerate(limits):
        single, _ = baselines.make("high_performance", "full", servo_limit_rad_s=limit).predict(
            obs[row], episode_start=[True])
        np.testing.assert_allclose(a[row], single, rtol=1e-6)
    with pytest.raises(ValueError, match="servo_limit_rad_s has 2 entries"):
        policy.predict(_obs(3))


@pytest.mark.parametrize("bad,error", [(0.0, ValueError), (-1.0, ValueError), (np.nan, ValueError),
                                       (np.inf, ValueError), ([[300.0]], ValueError), ([], ValueError),
                                       ("fast", TypeError), (None, TypeError)])
def test_servo_limit_validation(bad, error):
    with pytest.raises(error, match="servo_limit_rad_s"):
        baselines.make("conservative", "positive").set_servo_limit(bad)


@pytest.mark.parametrize("name,direction,gain", [
    ("conservative", "negative", 2e-7), ("high_performance", "negative", 5.8e-7),
    ("conservative", "full", 2e-7), ("blended", "full", 5.8e-7)])
def test_pressure_loop_only_opens_above_25_bar(name, direction, gain):
    policy = baselines.make(name, direction)
    a, _ = policy.predict(_obs(3, p_piston=[10e5, 25e5, 30e5]), episode_start=[True] * 3)
    np.testing.assert_allclose(a[:2, 1], -1.0)  # closed
    assert a[2, 1] == pytest.approx(2.0 * gain * 5e5 - 1.0, abs=1e-5)


def test_positive_sets_keep_valve_closed():
    for name in ("conservative", "high_performance"):
        a, _ = baselines.make(name, "positive").predict(_obs(1, p_piston=80e5)[0])
        assert a[1] == -1.0


def test_active_damping_sign_and_bumpless_start():
    policy = baselines.make("high_performance", "positive")
    obs = _obs(1, p_piston=8e5, p_rod=2e5)[0]
    a, _ = policy.predict(obs, episode_start=[True])
    assert a[0] == pytest.approx(0.0, abs=1e-6)  # integrator preset cancels C_L p_L / K_q
    # a rising load pressure must reduce the servo speed (injected leakage, eq. 7.19)
    a2, _ = policy.predict(_obs(1, p_piston=9e5, p_rod=2e5)[0])
    d = CONTROLLER_DESIGNS["high_performance_positive"]
    expected = -d.active_damping_m3_s_pa * 1e5 / d.damping_flow_gain_m3_rad / policy.servo_limit_rad_s
    assert a2[0] == pytest.approx(expected, rel=1e-3)


def test_switched_full_picks_set_by_reference_direction():
    pol = baselines.make("high_performance", "full")
    obs = _obs(3, reference_velocity=[0.1, -0.1, 0.0])
    obs[2, INDEX["reference_velocity_preview_50ms"]] = -0.05 / SCALES[INDEX["reference_velocity_preview_50ms"]]
    _, state = pol.predict(obs, episode_start=[True] * 3)
    np.testing.assert_array_equal(state[:, 2], [1.0, -1.0, -1.0])


def test_blend_weight():
    ctrl = BlendedController(switching_velocity_m_s=0.0, switching_margin_m_s=0.02)
    w = ctrl.weight(np.array([-0.1, 0.0, 0.1]))
    np.testing.assert_allclose(w, [0.0, 0.5, 1.0], atol=1e-4)
    with pytest.raises(ValueError, match="switching_margin_m_s"):
        BlendedController(switching_margin_m_s=0.0)
    with pytest.raises(ValueError, match="input filter"):
        BlendedController(positive=CONTROLLER_DESIGNS["conservative_positive"],
                          negative=CONTROLLER_DESIGNS["conservative_negative"])


def test_blended_equals_hp_set_far_from_switching_velocity():
    obs = _obs(1, reference_velocity=0.18, velocity=0.17, p_piston=6e5, p_rod=3e5)
    a_b, _ = baselines.make("blended", "full").predict(obs, episode_start=[True])
    a_p, _ = baselines.make("high_performance", "positive").predict(obs, episode_start=[True])
    np.testing.assert_allclose(a_b, a_p, atol=1e-5)


def test_design_validation():
    d = CONTROLLER_DESIGNS["conservative_positive"]
    with pytest.raises(ValueError, match="direction"):
        replace(d, direction="up")
    with pytest.raises(ValueError, match="velocity_den"):
        replace(d, velocity_den=(1.0, 34.0))
    with pytest.raises(ValueError, match="pressure_gain"):
        replace(d, pressure_gain=1e-7)
    with pytest.raises(ValueError, match="anti_windup_gain"):
        replace(d, anti_windup_gain=-1.0)
    with pytest.raises(ValueError, match="design"):
        CascadeController("conservative_positive")


# --------------------------------------------------------------------------------------
# python -m studies.thesis_acceptance output
# --------------------------------------------------------------------------------------

def test_write_markdown_keeps_the_hand_written_text(tmp_path):
    from types import SimpleNamespace

    from studies.thesis_acceptance import MARKER_CHATTER, MARKER_TABLE, write_markdown

    args = SimpleNamespace(episodes=1, seed=0, sensor_noise=False, randomize=False)
    page = tmp_path / "baselines.md"
    page.write_text(f"# head\nprose\n{MARKER_TABLE}\nold table\n{MARKER_TABLE}\nmiddle\n"
                    f"{MARKER_CHATTER}\nold chatter\n{MARKER_CHATTER}\ntail\n")
    write_markdown(page, "cmd", "| new table |", "| new chatter |", [], args)
    text = page.read_text()
    assert "old" not in text and "| new table |" in text and "| new chatter |" in text
    assert text.startswith("# head\nprose\n") and "\nmiddle\n" in text and text.endswith("tail\n")
    # a page that mentions a marker outside its pair is refused, not overwritten
    broken = f"see {MARKER_TABLE} below\n{MARKER_TABLE}\nold\n{MARKER_TABLE}\n{MARKER_TABLE}\n"
    page.write_text(broken)
    with pytest.raises(ValueError, match="not overwriting"):
        write_markdown(page, "cmd", "| new table |", None, [], args)
    assert page.read_text() == broken


@pytest.mark.slow  # four env episodes, ~5 s
def test_evaluate_writes_to_runs_by_default(tmp_path, monkeypatch, capsys):
    """A plain run must not touch tracked files: it writes runs/baselines/ (git-ignored)."""
    from studies.thesis_acceptance import main

    monkeypatch.chdir(tmp_path)
    assert main(["--quick", "--no-plots"]) == 0
    written = sorted(p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*") if p.is_file())
    assert written == ["runs/baselines/baselines.md"]
    assert "| cons+ " in (tmp_path / "runs" / "baselines" / "baselines.md").read_text()
