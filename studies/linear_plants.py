"""Linear plant models at the critical operating points: the thesis' (chapter 5) and the
env plant's own linearisation, with the active-damping loop closed on them (section 7.3.1).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from baselines.designs import ACTIVE_DAMPING_FLOW_GAIN_M3_RAD, PISTON_AREA_M2, PRESSURE_REFERENCE_PA
from svdp_gym.constants import RPM_TO_RAD_S
from svdp_gym.plant import analysis, compile_model
from svdp_gym.plant.parameters import NOMINAL
from svdp_gym.plant.tables import interp1

from .transfer_functions import TransferFunction, feedback, num_den, series

VISCOUS_FRICTION_N_S_M = {"positive": NOMINAL.viscous_friction_positive_n_s_m,
                          "negative": NOMINAL.viscous_friction_negative_n_s_m}
"""B_v+ and B_v- (table A.1); with M_eq they give the mechanical part p_L = (M s + B) v / A_p."""
EQUIVALENT_MASS_650MM_KG = VISCOUS_FRICTION_N_S_M["positive"] / 11.35
"""M_eq0 at the critical operating points (x_p = 650 mm), 872 kg: the s-coefficient of
eq. (7.24) is B_v+/M_eq0 = 11.35 1/s (eq. 7.20 with C_L = 0); eq. (7.25) gives the same
872 kg as B_v-/22.71."""


@dataclass(frozen=True)
class LinearPlant:
    """Linear plant [v; p_p] = G [omega_ref; spool] at one critical operating point.

    ``g12``, ``g21`` and ``g22`` are None where the thesis has no such path (G_s+: the valve
    is never active at positive speed). The mechanical data give the virtual load pressure
    the active damping feeds back, p_L = (M_eq s + B_v) v / A_p (force balance, eq. 7.15).
    """

    g11: TransferFunction
    g12: TransferFunction | None = None
    g21: TransferFunction | None = None
    g22: TransferFunction | None = None
    equivalent_mass_kg: float = EQUIVALENT_MASS_650MM_KG
    viscous_friction_n_s_m: float = VISCOUS_FRICTION_N_S_M["positive"]
    piston_area_m2: float = PISTON_AREA_M2


_NEG_DEN = np.polymul([1.0, 23.14, 7085.0], [1.0, 0.23])

THESIS_PLANTS: dict[str, LinearPlant] = {
    # G_s+ at x_p = 650 mm, +2500 rpm, eq. (5.26)
    "positive": LinearPlant(
        g11=((1.8,), (1.0, 11.4, 2569.0)),
        viscous_friction_n_s_m=VISCOUS_FRICTION_N_S_M["positive"],
    ),
    # G_s- at x_p = 650 mm, -2500 rpm, 35 % valve, eq. (5.27)
    "negative": LinearPlant(
        g11=(np.polymul([5.05], [1.0, 0.24]), _NEG_DEN),
        g12=(np.polymul([-505.3], [1.0, -0.43]), _NEG_DEN),
        g21=(np.polymul([4e5], np.polymul([1.0, 26.3], [1.0, -4.1])), _NEG_DEN),
        g22=(np.polymul([-7.1e7], [1.0, 22.3, 3062.0]), _NEG_DEN),
        viscous_friction_n_s_m=VISCOUS_FRICTION_N_S_M["negative"],
    ),
}


def damping_feedback(plant: LinearPlant, c_l: float, flow_gain: float = ACTIVE_DAMPING_FLOW_GAIN_M3_RAD) -> tuple:
    """H(s) with omega = omega_c - H v: the active damping C_L p_L / K_q expressed on v.

    p_L = (M s + B) v / A_p (eq. 7.15), and the injected 'leakage flow' C_L p_L is turned
    into servo speed through the same flow gain K_q the controller uses (figure 7.20).
    """
    gain = c_l / (flow_gain * plant.piston_area_m2)
    return (gain * plant.equivalent_mass_kg, gain * plant.viscous_friction_n_s_m), (1.0,)


def damped_plant(plant: LinearPlant, c_l: float, flow_gain: float = ACTIVE_DAMPING_FLOW_GAIN_M3_RAD) -> dict:
    """Plant entries with the active-damping loop closed (figures 7.21, 7.25).

    v/omega_c = G11 / (1 + H G11); p_p/spool = G22 - G21 H G12 / (1 + H G11).
    """
    h = damping_feedback(plant, c_l, flow_gain)
    out = {"g11": feedback(plant.g11, h)}
    if plant.g22 is not None:
        if c_l == 0.0:
            out["g22"] = num_den(plant.g22)
        else:
            cross = series(plant.g21, h, plant.g12, feedback(((1.0,), (1.0,)), series(h, plant.g11)))
            n22, d22 = num_den(plant.g22)
            nc, dc = cross
            out["g22"] = (np.polysub(np.polymul(n22, dc), np.polymul(nc, d22)), np.polymul(d22, dc))
    return out


CRITICAL_POSITION_M = 0.650
CRITICAL_SERVO_SPEED_RAD_S = 2500.0 * RPM_TO_RAD_S
"""Section 5.2: the critical operating points are x_p = 650 mm at +-2500 rpm."""


def plant_linearisation() -> dict[str, LinearPlant]:
    """G_s+ and G_s- of the env's nonlinear plant, linearised as chapter 5 does (section 5.5).

    Positive: steady state at +2500 rpm; negative: -2500 rpm with the valve holding p_p at
    25 bar, flow gain taken at 35 % opening and the pump slope read as the thesis does
    (docs/model.md section 7). M_eq is the model table's value at 650 mm.
    """
    model = compile_model()
    mass = float(interp1(model.tables.position_grid_m, model.tables.equivalent_mass_kg, CRITICAL_POSITION_M))
    plus = analysis.linearize(analysis.steady_state(CRITICAL_POSITION_M, CRITICAL_SERVO_SPEED_RAD_S, model=model),
                              model).simplified()
    op_minus = analysis.pressure_controlled_steady_state(CRITICAL_POSITION_M, -CRITICAL_SERVO_SPEED_RAD_S,
                                                         PRESSURE_REFERENCE_PA, model=model)
    minus = analysis.linearize(op_minus, model, spool_for_gain=0.35, pump_slope="speed_magnitude").simplified()
    return {
        "positive": LinearPlant(g11=plus.transfer_function(0, 0), equivalent_mass_kg=mass,
                                viscous_friction_n_s_m=VISCOUS_FRICTION_N_S_M["positive"]),
        "negative": LinearPlant(g11=minus.transfer_function(0, 0), g12=minus.transfer_function(0, 1),
                                g21=minus.transfer_function(1, 0), g22=minus.transfer_function(1, 1),
                                equivalent_mass_kg=mass, viscous_friction_n_s_m=VISCOUS_FRICTION_N_S_M["negative"]),
    }
