"""The chapter 10 design studies (studies.virtual_tank_pressure, studies.displacement_ratio) on
short settings: two crack pressures, two displacement ratios."""
import csv
import json
import math

import pytest

from studies import design_variants as dv
from studies import displacement_ratio as dr
from studies import virtual_tank_pressure as vtp
from svdp_gym.plant.parameters import NOMINAL


@pytest.fixture(scope="module")
def crack_rows():
    return {crack: vtp.pressure_row(crack) for crack in (2.5, 10.0)}


@pytest.fixture(scope="module")
def ratio_rows():
    return {ratio: dr.ratio_row(ratio) for ratio in (0.9, 1.1)}


def test_crack_variant_sets_both_spring_check_valves_and_refuses_bad_input():
    assert vtp.crack_variant(10.0).spring_check_valve_crack_pa == 10e5
    assert vtp.crack_variant(10.0).prv_crack_rod_pa == NOMINAL.prv_crack_rod_pa
    for bad in (0.0, 25.0, math.nan):
        with pytest.raises(ValueError, match="crack_pressure_bar"):
            vtp.crack_variant(bad)
    with pytest.raises(TypeError, match="crack_pressure_bar"):
        vtp.crack_variant("5")


def test_minimum_pressure_rises_with_the_crack_pressure(crack_rows):
    low, high = crack_rows[2.5], crack_rows[10.0]
    for row in (low, high):
        assert row["min_p_rod_bar"] == pytest.approx(row["crack_pressure_bar"], abs=0.01)  # the rod side sits at p_spring
    # eq. (10.2): p_p = F_L / A_p + alpha p_r, so p_p rises by alpha times the rise of p_r
    rise = high["min_p_piston_bar"] - low["min_p_piston_bar"]
    assert rise == pytest.approx(NOMINAL.area_ratio * (high["min_p_rod_bar"] - low["min_p_rod_bar"]), rel=1e-3)


def test_table_10_2_is_the_thesis_load_plus_the_creep_viscous_force(crack_rows):
    viscous_bar = NOMINAL.viscous_friction_positive_n_s_m * vtp.CREEP_VELOCITY_M_S / NOMINAL.piston_area_m2 / 1e5
    for row in crack_rows.values():
        assert row["min_p_piston_bar"] == pytest.approx(row["thesis_min_p_piston_bar"] + viscous_bar, abs=0.02)
        load_n = (row["min_p_piston_bar"] - NOMINAL.area_ratio * row["min_p_rod_bar"]) * 1e5 * NOMINAL.piston_area_m2
        assert load_n == pytest.approx(-200.0 + NOMINAL.viscous_friction_positive_n_s_m * vtp.CREEP_VELOCITY_M_S, abs=5.0)


def test_positive_eigenfrequency_rises_toward_the_negative_one(crack_rows):
    low, high = crack_rows[2.5], crack_rows[10.0]
    assert high["positive_natural_frequency_rad_s"] > 1.5 * low["positive_natural_frequency_rad_s"]
    assert high["positive_natural_frequency_rad_s"] < high["negative_natural_frequency_rad_s"]
    thesis_w, thesis_zeta = vtp.mode_of(vtp.THESIS_G_S11_MINUS)
    for row in (low, high):  # p_p is held at 25 bar at the negative point: the crack pressure barely moves it
        assert row["negative_natural_frequency_rad_s"] == pytest.approx(thesis_w, rel=0.01)
        assert row["negative_damping"] == pytest.approx(thesis_zeta, rel=0.05)


def test_matching_crack_pressure_brackets_a_sign_change_of_the_gap(monkeypatch):
    def rows(gaps):
        return [{"crack_pressure_bar": c, "positive_natural_frequency_rad_s": 80.0 + g,
                 "negative_natural_frequency_rad_s": 80.0} for c, g in gaps]

    assert vtp.matching_crack_pressure(rows([(2.5, -40.0), (20.0, -5.0)])) is None
    monkeypatch.setattr(vtp, "frequency_gap", lambda crack: 2.0 * (crack - 12.0))
    assert vtp.matching_crack_pressure(rows([(2.5, -19.0), (10.0, -4.0), (20.0, 16.0)]), xtol_bar=1e-6) == \
        pytest.approx(12.0, abs=1e-5)


def test_sweep_refuses_an_empty_list():
    with pytest.raises(ValueError, match="crack_pressures_bar"):
        vtp.sweep([])
    with pytest.raises(ValueError, match="ratios"):
        dr.sweep([])


def test_ratio_variant_changes_the_rod_pump_only_and_refuses_bad_input():
    params = dr.ratio_variant(1.0)
    assert params.displacement_rod_m3_rev == pytest.approx(NOMINAL.area_ratio * NOMINAL.displacement_piston_m3_rev)
    assert params.displacement_piston_m3_rev == NOMINAL.displacement_piston_m3_rev
    assert dr.NOMINAL_RATIO == pytest.approx(1.05)
    for bad in (0.0, 3.0, math.inf):
        with pytest.raises(ValueError, match="ratio"):
            dr.ratio_variant(bad)
    with pytest.raises(TypeError, match="ratio"):
        dr.ratio_variant(None)


def test_pressure_behaviour_reverses_through_delta_over_alpha_one(ratio_rows):
    below, above = ratio_rows[0.9], ratio_rows[1.1]
    # delta < alpha: positive velocity fills the circuit, negative empties it (section 10.2.1)
    assert below["positive_regime"] == "relief" and below["negative_regime"] == "floor"
    assert above["positive_regime"] == "floor" and above["negative_regime"] == "relief"
    assert below["positive_lowest_p_bar"] > 25.0 > above["positive_lowest_p_bar"]
    assert below["negative_lowest_p_bar"] < 25.0 < above["negative_lowest_p_bar"]
    for direction in ("positive", "negative"):
        assert below[f"{direction}_weighted_ratio"] < 1.0 < above[f"{direction}_weighted_ratio"]
        assert below[f"{direction}_velocity_mm_s"] * above[f"{direction}_velocity_mm_s"] > 0.0
    assert dr.regime_changes([below, above], "positive") == [(0.9, 1.1, "relief", "floor")]
    assert dr.regime_changes([below, above], "negative") == [(0.9, 1.1, "floor", "relief")]


def test_write_tables_writes_markdown_csv_and_json(tmp_path):
    rows = [{"a": 1.0, "b": math.nan, "c": "floor"}, {"a": 2.0, "b": 3.0, "c": "relief", "d": 4.0}]
    text = dv.write_tables(rows, [[("a", "A"), ("b", "B")], [("c", "C")]], tmp_path, "t", {"a": ".1f"}, "intro")
    first, second = text.split("\n\n")
    assert first.splitlines()[0].split() == ["|", "A", "|", "B", "|"] and first.splitlines()[2].split()[3] == "-"
    assert second.splitlines()[0].split() == ["|", "C", "|"]
    assert (tmp_path / "t.md").read_text().startswith("intro\n\n")
    assert json.loads((tmp_path / "t.json").read_text())[0]["b"] is None
    with open(tmp_path / "t.csv") as handle:
        assert list(csv.DictReader(handle))[1]["d"] == "4.0"


def test_conservative_episodes_refuses_unknown_choices():
    with pytest.raises(ValueError, match="directions"):
        dv.conservative_episodes(NOMINAL, ["full"])
    with pytest.raises(ValueError, match="trajectories"):
        dv.conservative_episodes(NOMINAL, ["positive"], "quintic")
    with pytest.raises(TypeError, match="params"):
        dv.conservative_episodes({"stroke_m": 0.8})


@pytest.mark.slow
def test_spring_check_valves_take_energy_in_proportion_to_their_crack_pressure():
    low = dv.conservative_episodes(vtp.crack_variant(2.5), ["positive"], ["quintic"])
    high = dv.conservative_episodes(vtp.crack_variant(5.0), ["positive"], ["quintic"])
    key = "positive_quintic_spring_check_valve_energy_j"
    # the rod pump returns the rod chamber's whole flow to tank over the valve: Q times p_spring
    assert high[key] / low[key] == pytest.approx(2.0, rel=0.1)
    assert high["positive_quintic_hydraulic_energy_j"] - low["positive_quintic_hydraulic_energy_j"] == \
        pytest.approx(high[key] - low[key], rel=0.1)
    assert high["positive_quintic_rms_velocity_error_mm_s"] < 30.0


@pytest.mark.slow
def test_both_commands_write_their_outputs(tmp_path, capsys):
    assert vtp.main(["--crack-pressures-bar", "2.5", "20", "--skip-tracking", "--out", str(tmp_path / "v")]) == 0
    assert dr.main(["--ratios", "0.9", "1.1", "--skip-tracking", "--out", str(tmp_path / "d")]) == 0
    for stem, folder in (("virtual_tank_pressure", "v"), ("displacement_ratio", "d")):
        for suffix in ("md", "csv", "json", "png"):
            assert (tmp_path / folder / f"{stem}.{suffix}").stat().st_size > 0
    rows = json.loads((tmp_path / "v" / "virtual_tank_pressure.json").read_text())
    assert [r["crack_pressure_bar"] for r in rows] == [2.5, 20.0]
    assert rows[1]["thesis_min_p_piston_bar"] == 9.68
    printed = capsys.readouterr().out
    assert "no crack pressure from 2.5 to 20 bar matches" in printed
    assert "Positive: relief at delta/alpha 0.900, floor at 1.100" in printed
