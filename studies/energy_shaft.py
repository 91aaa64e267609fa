"""Shaft energy of one episode, for the SvDP and the valve-cylinder alike (studies.energy_comparison).

The plants' ledgers (``info["episode_metrics"]``) stop at the fluid: the pump hydraulic power
sum Q dp. The shaft also pays the pumps' own losses. :class:`EpisodeRecorder` records the plant's
state after every 1 ms control period of a :func:`svdp_gym.protocol.rollout.rollout` and
integrates, over the same evaluation window as the ledger (trapezoidal rule on the recorded
states), the pumps' volumetric and mechanical losses:

- SvDP (two gear pumps on the servo shaft, eq. 2.16): the displaced power D omega dp of each
  pump while it pumps (its maps' volumetric efficiency is the part that reaches the fluid),
  eta_v times the hydraulic power while the fluid drives it (motoring: the map's leakage passes
  the pump without torque), plus Wilson's Coulomb friction C_f |omega| D |dp| and a viscous
  drag (D_p + D_r) p_drag |omega| |omega| / omega_ref (:class:`GearPumpLosses`). The thesis gives
  the pumps' volumetric efficiencies only (figures 2.5, 2.6); the mechanical coefficients are
  an external gear pump class (docs/energy.md, "Shaft energy").
- valve-cylinder: :func:`svdp_gym.plant.valve_cylinder.efficiency.shaft_power_w`.

Shaft energy = the ledger's hydraulic energy + the integrated losses, so the terms add up by
construction; the recorded hydraulic power integrated the same way is kept beside the
ledger's (``hydraulic_sampled_j``) as the check of the quadrature.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from svdp_gym.constants import BAR_TO_PA, CONTROL_PERIOD_S, RPM_TO_RAD_S
from svdp_gym.plant import model as svdp_model
from svdp_gym.plant.valve_cylinder import ValveCylinderPlant
from svdp_gym.plant.valve_cylinder.efficiency import AXIAL_PISTON_PUMP, PumpLosses, check_real_fields, shaft_power_w
from svdp_gym.protocol.rollout import rollout

LOSS_TERMS = ("volumetric", "friction", "drag")
"""The pump losses between the shaft and the fluid, in the order the tables give them."""


@dataclass(frozen=True)
class GearPumpLosses:
    """Mechanical loss coefficients of the SvDP's external gear pumps (module docstring)."""

    friction_coefficient: float = 0.08
    """C_f: Coulomb friction torque (bearings, tooth flanks, side plates) over D dp / 2 pi."""
    drag_pressure_pa: float = 1.5 * BAR_TO_PA
    """p_drag: viscous drag torque D p_drag / 2 pi at ``drag_reference_speed_rad_s``, linear in speed."""
    drag_reference_speed_rad_s: float = 1500.0 * RPM_TO_RAD_S
    """The speed p_drag is given at (the valve-cylinder pump's constant speed: one drag law for both)."""

    def __post_init__(self) -> None:
        check_real_fields(self, {"friction_coefficient": (0.0, 1.0), "drag_pressure_pa": (0.0, 1e7),
                                 "drag_reference_speed_rad_s": (1.0, 1e4)})


GEAR_PUMPS = GearPumpLosses()


def svdp_shaft_power_w(states: np.ndarray, plant_model: svdp_model.PlantModel,
                       losses: GearPumpLosses = GEAR_PUMPS) -> dict[str, np.ndarray]:
    """Per SvDP state row (n, n_states): ``hydraulic`` (the ledger's pump power, eq. 2.16 flows),
    the loss terms of :data:`LOSS_TERMS` and ``shaft``, the servo shaft's power (W)."""
    x = np.ascontiguousarray(states, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != svdp_model.N_STATES:
        raise ValueError(f"states must be an (n, {svdp_model.N_STATES}) array of SvDP states, got shape {x.shape}")
    pv, tabs = plant_model.vector, plant_model.arrays
    alg = np.empty(svdp_model.N_ALGEBRAIC)
    u = np.zeros(svdp_model.N_INPUTS)
    q = np.empty((x.shape[0], 2))
    eta = np.empty((x.shape[0], 2))
    for i in range(x.shape[0]):
        svdp_model.algebraic_into(x[i], u, pv, tabs, alg)
        q[i] = alg[svdp_model.A_QPP], alg[svdp_model.A_QRP]
        eta[i] = alg[svdp_model.A_EP], alg[svdp_model.A_ER]
    speed = x[:, svdp_model.X_W]
    rise = np.stack([x[:, svdp_model.X_PP] - x[:, svdp_model.X_PPP], x[:, svdp_model.X_PRP] - x[:, svdp_model.X_PR]], 1)
    displacement = np.array([pv[svdp_model.P_DP], pv[svdp_model.P_DR]])  # m^3/rad
    hydraulic = q * rise
    displaced = displacement * speed[:, None] * rise
    ideal = np.where(displaced >= 0.0, displaced, eta * hydraulic)  # pumping / motoring (module docstring)
    abs_speed = np.abs(speed)
    friction = losses.friction_coefficient * abs_speed * (np.abs(rise) @ displacement)
    drag = displacement.sum() * losses.drag_pressure_pa * abs_speed * abs_speed / losses.drag_reference_speed_rad_s
    volumetric = (ideal - hydraulic).sum(1)
    hydraulic = hydraulic.sum(1)
    return {"hydraulic": hydraulic, "volumetric": volumetric, "friction": friction, "drag": drag,
            "shaft": hydraulic + volumetric + friction + drag}


def _window_energy(power_w: np.ndarray, window: tuple[int, int], periods: int) -> float:
    """Trapezoidal energy over the periods (start, min(stop - 1, periods)] the ledger's window
    covers (``task.episode.EpisodeScore``: the ledger after period start to after stop - 1)."""
    start, stop = window
    end = min(stop - 1, periods)
    if end <= start:
        return 0.0
    p = power_w[start:end + 1]
    return float(CONTROL_PERIOD_S * (0.5 * (p[0] + p[-1]) + p[1:-1].sum()))


class EpisodeRecorder:
    """Runs episodes on one env and records its plant's state before the first and after every
    control period (the env's own plant only: its ``advance_period`` is wrapped on the instance)."""

    def __init__(self, env: Any, gear_pumps: GearPumpLosses = GEAR_PUMPS,
                 axial_pump: PumpLosses = AXIAL_PISTON_PUMP) -> None:
        self.env = env
        self.gear_pumps = gear_pumps
        self.axial_pump = axial_pump
        self.rows: list[list[float]] = []
        plant = env.unwrapped.plant
        self._plant = plant
        self._advance = plant.advance_period
        plant.advance_period = self._advance_and_record

    def _advance_and_record(self, *inputs: float) -> bool:
        if not self.rows:
            self.rows.append(self._plant.state.tolist())
        ok = self._advance(*inputs)
        if ok:
            self.rows.append(self._plant.state.tolist())
        return ok

    def run(self, policy: Any, seed: int) -> dict[str, float]:
        """One episode of ``policy`` from ``reset(seed=seed)``: the ledger's ``episode_metrics``,
        ``terminated`` and the shaft terms (module docstring), in J."""
        self.rows = []
        result = rollout(policy, self.env, seed)
        states = np.array(self.rows)
        plant = self._plant
        if isinstance(plant, ValveCylinderPlant):
            power = shaft_power_w(states, plant.supply, plant.params.tank_pressure_pa, self.axial_pump)
        else:
            power = svdp_shaft_power_w(states, plant.model, self.gear_pumps)
        window = self.env.unwrapped.trajectory.evaluation_window
        periods = states.shape[0] - 1
        out = dict(result.metrics)
        out["terminated"] = float(result.terminated)
        out["hydraulic_sampled_j"] = _window_energy(power["hydraulic"], window, periods)
        for term in LOSS_TERMS:
            out[f"pump_{term}_j"] = _window_energy(power[term], window, periods)
        out["shaft_energy_j"] = out["hydraulic_energy_j"] + sum(out[f"pump_{t}_j"] for t in LOSS_TERMS)
        out["shaft_energy_in_j"] = _window_energy(np.maximum(power["shaft"], 0.0), window, periods)
        return out


def efficiency_points() -> list[tuple[str, float, float, float, float]]:
    """(pump, speed rpm, dp bar, eta_v, eta_hm) of both loss models at a few operating points
    (docs/energy.md, "Shaft energy"): one pump alone, pumping."""
    from svdp_gym.plant.parameters import NOMINAL
    from svdp_gym.plant.tables import interp2, load_tables
    from svdp_gym.plant.valve_cylinder import ValveCylinderParameters
    t, g, a = load_tables(), GEAR_PUMPS, AXIAL_PISTON_PUMP
    out = []
    for name, d_rev, table in (("28 cc gear pump", NOMINAL.displacement_piston_m3_rev, t.eta_piston_pump),
                               ("14.7 cc gear pump", NOMINAL.displacement_rod_m3_rev, t.eta_rod_pump)):
        for rpm, bar in ((1000, 25), (2500, 25), (2500, 100)):
            speed, dp = rpm * RPM_TO_RAD_S, bar * BAR_TO_PA
            eta_v = interp2(t.pump_speed_grid_rad_s, t.pump_dp_grid_pa, table, speed, dp)
            drag = g.drag_pressure_pa * speed / g.drag_reference_speed_rad_s
            out.append((name, rpm, bar, eta_v, dp / (dp * (1 + g.friction_coefficient) + drag)))
    vc = ValveCylinderParameters()
    for bar in (20, 50, 150):
        dp = bar * BAR_TO_PA
        slip = a.slip_coefficient_m3_s_pa(vc) * dp
        eta_v = 1.0 - slip / vc.pump_max_flow_m3_s
        ideal = vc.pump_max_flow_m3_s * dp
        drag = vc.pump_displacement_m3_rev / (2 * math.pi) * a.drag_pressure_pa * vc.pump_speed_rad_s
        out.append(("71 cc swash-plate pump, full stroke", 1500, bar, eta_v,
                    ideal / (ideal * (1 + a.friction_coefficient) + drag)))
    return out


if __name__ == "__main__":
    print("| pump | speed rpm | dp bar | eta_v | eta_hm | eta_total |\n|---|---|---|---|---|---|")
    for name, rpm, bar, eta_v, eta_hm in efficiency_points():
        print(f"| {name} | {rpm} | {bar} | {eta_v:.3f} | {eta_hm:.3f} | {eta_v * eta_hm:.3f} |")
