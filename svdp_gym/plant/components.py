"""Component laws of the SvDP circuit (thesis section 2.1), as numba kernels in SI units.

Each function is one law of one component of figure 2.1, pure and scalar, so the plant's
right-hand side composes them and the tests can check each law on its own.
"""
from __future__ import annotations

import math

from numba import njit


@njit(cache=True)
def interp_uniform_1d(values, start, step, x):
    """Linear interpolation on a uniform grid ``start + i * step``, clamped at both ends."""
    position = (x - start) / step
    last = values.shape[0] - 1
    if position <= 0.0:
        return values[0]
    if position >= last:
        return values[last]
    i = int(position)
    frac = position - i
    return values[i] + frac * (values[i + 1] - values[i])


@njit(cache=True)
def interp_uniform_2d(values, start_a, step_a, start_b, step_b, a, b):
    """Bilinear interpolation on a uniform (a, b) grid, ``values[i_a, i_b]``, clamped."""
    last_a = values.shape[0] - 1
    last_b = values.shape[1] - 1
    pa = (a - start_a) / step_a
    pb = (b - start_b) / step_b
    pa = min(max(pa, 0.0), float(last_a))
    pb = min(max(pb, 0.0), float(last_b))
    ia = min(int(pa), last_a - 1)
    ib = min(int(pb), last_b - 1)
    fa = pa - ia
    fb = pb - ib
    v00 = values[ia, ib]
    v01 = values[ia, ib + 1]
    v10 = values[ia + 1, ib]
    v11 = values[ia + 1, ib + 1]
    return (1.0 - fa) * ((1.0 - fb) * v00 + fb * v01) + fa * ((1.0 - fb) * v10 + fb * v11)


@njit(cache=True)
def _air_ratio(p, air_content_atm, adiabatic_constant, p_atm):
    """eq. (2.19)'s air ratio at the (floored) gauge pressure ``p``, and its factor (p_atm / p)^(-1/kappa)."""
    k = (p_atm / p) ** (-1.0 / adiabatic_constant)
    return 1.0 / ((1.0 - air_content_atm) / air_content_atm * k + 1.0), k  # eq. (2.19)


@njit(cache=True)
def bulk_modulus(pressure, oil_bulk_modulus, air_content_atm, adiabatic_constant, p_atm, pressure_floor):
    """Effective bulk modulus of oil with entrained air, evaluated at the gauge pressure."""
    p = max(pressure, pressure_floor)
    air_fraction = _air_ratio(p, air_content_atm, adiabatic_constant, p_atm)[0]
    air_bulk_modulus = adiabatic_constant * p  # eq. (2.18)
    return 1.0 / (  # eq. (2.17)
        1.0 / oil_bulk_modulus + air_fraction * (1.0 / air_bulk_modulus - 1.0 / oil_bulk_modulus)
    )


@njit(cache=True)
def check_valve_flow(pressure_drop, gain, transition):
    """Plain check valve, eq. (2.11)-(2.12): Q = k_CV sqrt(dp) for dp > 0, closed otherwise.

    The square root has infinite conductance at dp = 0. Below ``transition`` dp_t the law is
    the cubic ``k sqrt(dp_t) (2.5 xi^2 - 1.5 xi^3)``, xi = dp / dp_t, which meets the root with
    equal value and slope at dp_t and opens with zero slope at dp = 0, so flow and conductance
    are continuous everywhere (the valve cracks smoothly). A conductance that jumped at dp = 0
    would make the integrator's Jacobian blind to a valve about to open and let it chatter.
    """
    if pressure_drop <= 0.0:
        return 0.0
    if pressure_drop < transition:
        xi = pressure_drop / transition
        return gain * math.sqrt(transition) * xi * xi * (2.5 - 1.5 * xi)
    return gain * math.sqrt(pressure_drop)


@njit(cache=True)
def relief_valve_static_flow(pressure, crack_pressure, tank_pressure, flow_gain):
    """Static relief valve flow, linear above cracking, eq. (2.9)-(2.10) without the lag."""
    excess = pressure - crack_pressure - tank_pressure
    if excess <= 0.0:
        return 0.0
    return flow_gain * excess


@njit(cache=True)
def first_order_lag(target, value, time_constant):
    """d(value)/dt of a first-order lag toward ``target`` (eq. 2.10, 2.14, PDV spool)."""
    return (target - value) / time_constant


@njit(cache=True)
def pump_flow(displacement_m3_rad, shaft_speed, pressure_difference, efficiency_table,
              speed_start, speed_step, dp_start, dp_step, efficiency_offset):
    """Gear pump flow Q = D eta_v omega, eq. (2.16), with eta_v(|dp|, |omega|) from its map.

    Returns (flow, efficiency). The offset models figure 2.14's +-2 % and is capped at 100 %.
    """
    efficiency = interp_uniform_2d(efficiency_table, speed_start, speed_step, dp_start, dp_step,
                                   abs(shaft_speed), abs(pressure_difference))
    efficiency = min(max(efficiency + efficiency_offset, 0.0), 1.0)
    return displacement_m3_rad * efficiency * shaft_speed, efficiency


@njit(cache=True)
def proportional_valve_flow(spool, pressure_drop, flow_table, spool_start, spool_step, dp_start, dp_step):
    """2/2 PDV flow from the pressure-compensated map of figure 2.3, odd in the pressure drop."""
    if spool <= 0.0:  # the map is 0 along spool = 0; the closed rod-side valve skips the lookup
        return 0.0
    magnitude = interp_uniform_2d(flow_table, spool_start, spool_step, dp_start, dp_step,
                                  spool, abs(pressure_drop))
    return magnitude if pressure_drop >= 0.0 else -magnitude


@njit(cache=True)
def spring_check_valve_static_flow(pressure_drop, crack_pressure, table_crack_pressure,
                                   flow_table, dp_start, dp_step):
    """Spring-loaded check valve, eq. (2.13): closed below p_spring, figure 2.4's curve above.

    The curve is tabulated for a 2.5 bar spring; another ``crack_pressure`` shifts it.
    """
    if pressure_drop < crack_pressure:
        return 0.0
    return interp_uniform_1d(flow_table, dp_start, dp_step, pressure_drop - crack_pressure + table_crack_pressure)


@njit(cache=True)
def friction_force(velocity, viscous_positive, viscous_negative, coulomb, coulomb_scale):
    """Direction-dependent viscous friction plus tanh-smoothed Coulomb friction, eq. (2.1)."""
    viscous = viscous_positive if velocity >= 0.0 else viscous_negative
    return viscous * velocity + coulomb * math.tanh(velocity / coulomb_scale)


@njit(cache=True)
def end_stop_force(position, velocity, stroke, stiffness, damping):
    """Contact force of the two end stops (positive pushes toward +x).

    A one-sided spring-damper acting only while the piston is past 0 or L_c; the force never
    pulls, so the piston leaves the stop freely. At the relief-limited thrust (A_p * 170 bar =
    105 kN) the penetration is F / k, about 0.1 mm.
    """
    if position < 0.0:
        return max(-stiffness * position - damping * velocity, 0.0)
    if position > stroke:
        return min(-stiffness * (position - stroke) - damping * velocity, 0.0)
    return 0.0


@njit(cache=True)
def free_air_ratio(pressure, air_content_atm, adiabatic_constant, p_atm, pressure_floor):
    """(epsilon_A, d epsilon_A / d epsilon_A0): eq. (2.19)'s air ratio at ``pressure`` and its
    slope in the air content, the volume fraction that air coming out of solution takes."""
    ratio, k = _air_ratio(max(pressure, pressure_floor), air_content_atm, adiabatic_constant, p_atm)
    return ratio, ratio * ratio * k / (air_content_atm * air_content_atm)


@njit(cache=True)
def equilibrium_free_air(pressure, content_high, content_low, release_pressure, dissolution_pressure):
    """Free air the oil holds at equilibrium: ``content_low`` at and below ``release_pressure``,
    ``content_high`` above ``dissolution_pressure`` and a smoothstep between, so that more
    air stays dissolved the higher the pressure (Henry's law) with a continuous slope."""
    s = (pressure - release_pressure) / (dissolution_pressure - release_pressure)
    if s <= 0.0:
        return content_low
    if s >= 1.0:
        return content_high
    return content_low + (content_high - content_low) * s * s * (3.0 - 2.0 * s)


@njit(cache=True)
def air_exchange_rate(free_air, equilibrium, release_time_constant, absorption_time_constant):
    """d(free air)/dt: release toward a higher equilibrium, absorption (slower) toward a lower one."""
    tau = release_time_constant if equilibrium > free_air else absorption_time_constant
    return (equilibrium - free_air) / tau


CAVITATION_BAND_PA = 2e4
"""Width above the vapour pressure over which the cavitation floor softens the fluid."""
CAVITATION_FLOOR_FACTOR = 1e-6
"""The factor on beta at and below the vapour pressure."""


@njit(cache=True)
def cavitation_factor(pressure, net_inflow, p_atm, vapour_pressure):
    """Factor on beta while a volume is emptied near the vapour pressure: it falls linearly to 0
    over CAVITATION_BAND_PA above it (vapour fills the volume instead of the pressure falling),
    1 while fluid flows in; held at CAVITATION_FLOOR_FACTOR below it (beta must stay > 0 for the
    ledger's p V / beta), so the absolute pressure sinks below ``vapour_pressure`` only that much slower."""
    if net_inflow >= 0.0:
        return 1.0
    return min(max((pressure + p_atm - vapour_pressure) / CAVITATION_BAND_PA, CAVITATION_FLOOR_FACTOR), 1.0)
