"""The SvDP / valve-cylinder shaft-energy comparison (studies.energy_comparison, docs/energy.md)."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

import baselines
from studies import energy_comparison as ec
from studies.energy_report import write
from studies.energy_shaft import GEAR_PUMPS, GearPumpLosses, svdp_shaft_power_w
from svdp_gym.constants import CONTROL_PERIOD_S
from svdp_gym.plant import model as svdp_model
from svdp_gym.plant.simulation import rest_state as svdp_rest_state
from svdp_gym.plant.tables import interp2, load_tables
from svdp_gym.plant.valve_cylinder import ValveCylinderParameters
from svdp_gym.plant.valve_cylinder.efficiency import AXIAL_PISTON_PUMP

CASE = "positive/thesis_ramp/nominal"
"""The shortest test case, with an evaluation window that starts after the initial rest (period 1000)."""


@pytest.fixture(scope="module")
def case_rows():
    case, = ec.select_cases([CASE])
    rows, why = ec.run_case(case, {"svdp_conservative": baselines.make("conservative", "positive")}, log=lambda _: None)
    assert why is None
    return case, {r["policy"]: r for r in rows}


def test_terms_add_up_to_the_shaft_energy(case_rows):
    _, rows = case_rows
    assert set(rows) == {"svdp_conservative", "vc_load_sensing", "vc_constant_pressure"}
    for row in rows.values():
        terms = ec.loss_terms(row)
        assert math.isclose(sum(terms.values()), row["shaft_energy_j"], rel_tol=1e-6), row["policy"]
        # the recorded states integrated over the ledger's window give the ledger's pump energy
        assert math.isclose(row["hydraulic_sampled_j"], row["hydraulic_energy_j"], rel_tol=1e-4), row["policy"]
        for term in ("pump_volumetric_j", "pump_friction_j", "pump_drag_j"):
            assert row[term] >= 0.0, (row["policy"], term)
        assert row["shaft_energy_in_j"] >= row["shaft_energy_j"] * (1 - 1e-4)  # in: the positive part only


def test_ratio_is_computed_from_the_rows(case_rows):
    _, rows = case_rows
    svdp, ls, cp = rows["svdp_conservative"], rows["vc_load_sensing"], rows["vc_constant_pressure"]
    assert svdp["ratio_shaft_ls"] == pytest.approx(svdp["shaft_energy_in_j"] / ls["shaft_energy_in_j"], rel=1e-12)
    assert svdp["ratio_shaft_cp"] == pytest.approx(svdp["shaft_energy_in_j"] / cp["shaft_energy_in_j"], rel=1e-12)
    assert svdp["ratio_hydraulic_ls"] == pytest.approx(svdp["hydraulic_energy_j"] / ls["hydraulic_energy_j"], rel=1e-12)
    tracks = svdp["rms_velocity_error_mm_s"] <= ls["rms_velocity_error_mm_s"] + ec.TRACKING_TOLERANCE_MM_S
    assert svdp["tracks_as_well_ls"] == tracks
    gaps = {k: ec.loss_terms(ls)[k] - ec.loss_terms(svdp)[k] for k in ec.loss_terms(ls)}
    assert svdp["largest_loss_ls"] == max(gaps, key=gaps.get)
    assert "ratio_shaft_ls" not in ls


def test_valve_cylinder_drag_is_the_constant_speed_torque_over_the_window(case_rows):
    case, rows = case_rows
    start, stop = case.trajectory.evaluation_window
    supply = ValveCylinderParameters()
    drag_w = supply.pump_displacement_m3_rev / (2 * math.pi) * AXIAL_PISTON_PUMP.drag_pressure_pa * supply.pump_speed_rad_s
    expected = drag_w * (stop - 1 - start) * CONTROL_PERIOD_S  # the ledger's window: after period start .. stop - 1
    assert rows["vc_load_sensing"]["pump_drag_j"] == pytest.approx(expected, rel=1e-9)


def test_report_files(case_rows, tmp_path):
    _, rows = case_rows
    write(list(rows.values()), {"some/case": "why"}, tmp_path, reduced="reduced run: one case", wall_s=1.0)
    text = (tmp_path / "table.md").read_text()
    assert "reduced run: one case" in text and "some/case: why" in text and "47.7 %" in text
    data = json.loads((tmp_path / "table.json").read_text())
    assert data["summary"]["svdp_conservative"]["cases"] == 1
    assert (tmp_path / "energy.png").stat().st_size > 0


def test_gear_pump_shaft_power_by_hand():
    model = svdp_model.compile_model()
    x = svdp_rest_state(0.4, model).copy()
    speed = 2000.0 * 2 * math.pi / 60
    x[svdp_model.X_W] = speed
    x[svdp_model.X_PP], x[svdp_model.X_PPP] = 40e5, 3e5  # piston pump: pumps up 37 bar
    x[svdp_model.X_PR], x[svdp_model.X_PRP] = 30e5, 2.5e5  # rod pump: driven down 27.5 bar (motoring)
    power = svdp_shaft_power_w(x[None, :], model)
    t = load_tables()
    eta_p = interp2(t.pump_speed_grid_rad_s, t.pump_dp_grid_pa, t.eta_piston_pump, speed, 37e5)
    eta_r = interp2(t.pump_speed_grid_rad_s, t.pump_dp_grid_pa, t.eta_rod_pump, speed, 27.5e5)
    d_p = model.params.displacement_piston_m3_rev / (2 * math.pi)
    d_r = model.params.displacement_rod_m3_rev / (2 * math.pi)
    hydraulic_p = d_p * eta_p * speed * 37e5
    hydraulic_r = d_r * eta_r * speed * -27.5e5  # < 0: the fluid drives the rod pump
    ideal = d_p * speed * 37e5 + eta_r * hydraulic_r
    friction = GEAR_PUMPS.friction_coefficient * speed * (d_p * 37e5 + d_r * 27.5e5)
    drag = (d_p + d_r) * GEAR_PUMPS.drag_pressure_pa * speed ** 2 / GEAR_PUMPS.drag_reference_speed_rad_s
    assert power["hydraulic"][0] == pytest.approx(hydraulic_p + hydraulic_r, rel=1e-9)
    assert power["shaft"][0] == pytest.approx(ideal + friction + drag, rel=1e-9)
    assert power["volumetric"][0] > 0.0


def test_bad_arguments():
    with pytest.raises(ValueError, match="friction_coefficient"):
        GearPumpLosses(friction_coefficient=2.0)
    with pytest.raises(ValueError, match="states"):
        svdp_shaft_power_w(np.zeros((3, 4)), svdp_model.compile_model())
    with pytest.raises(ValueError, match="cases"):
        ec.select_cases(["no/such/case"])
