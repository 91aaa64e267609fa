"""The thesis' cascade controllers (chapter 7), run on the 1 ms Tustin images of their sets.

Structure of every set (figures 7.6, 7.15, 7.20), per 1 ms sample:

    v_cmd  = v_ref + K_pos (x_ref - x)          position P loop + velocity feed-forward
    e      = v_cmd - v                           velocity error (m/s)
    omega  = P e + I(F(e + K_t exc))            velocity controller C_v(s) = P + F(s)/s
             - C_L p_L / K_q                    active damping, p_L = p_p - alpha p_r (7.14)
    omega  limited to +-servo limit (3000 rpm nominal), exc = omega_limited - omega (next sample)
    spool  = clip(K_pp (p_ref - p_p), 0, 1)     piston-side PDV, only ever opening

The sets and the split of C_v into P, F and the integrator are in ``baselines.designs``.
The anti-windup excess enters in front of F, i.e. through the input filter and the
integrator as the thesis implements it (section 7.1.2), and in front of the integrator
only for the PI sets (conventional back-calculation).

The velocity feed-forward is the thesis' one: the reference velocity is added to the
velocity-loop setpoint, not converted to a servo speed. Only this form gives the thesis'
type-1 ramp error of conservative + (section 7.1.3: 15.44 mm/s rms, 38 mm/s max on the
quintic; docs/baselines.md).

The servo limit is the plant's (``SvdpParameters.servo_speed_limit_rad_s``): every
controller's ``step`` takes the limit of the running episode, so a randomised or user-set
limit reaches the saturation and the anti-windup; ``ControllerDesign.servo_limit_rad_s`` is
only the nominal default.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Union

import numpy as np

from svdp_gym.constants import CONTROL_PERIOD_S

from .designs import CONTROLLER_DESIGNS, ControllerDesign, discretise

# Vectorised controllers: one state row per environment
# --------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Signals:
    """Controller inputs, each of shape (n,), SI units."""

    position: np.ndarray
    velocity: np.ndarray
    p_piston: np.ndarray
    p_rod: np.ndarray
    reference_position: np.ndarray
    reference_velocity: np.ndarray
    reference_velocity_previews: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    """(n, k) future reference velocities, nearest first; used to pick a set at standstill."""


ServoLimit = Union[float, np.ndarray, None]
"""Servo speed limit (rad/s) for ``step``: a scalar, one value per row, or None (the design's)."""


def _pressure_spool(gain: float | np.ndarray, p_ref: float, p_p: np.ndarray) -> np.ndarray:
    """P pressure loop (eq. 7.10/7.28): only ever opens the valve, spool fraction in [0, 1]."""
    return np.clip(gain * (p_ref - p_p), 0.0, 1.0)


class _Loop:
    """Velocity-loop arithmetic of one discretised design, on a slice of rows."""

    def __init__(self, design: ControllerDesign, sample_time_s: float) -> None:
        self.design = design
        self.parts = discretise(design, sample_time_s)
        a, b, c, d = self.parts.filter_ss
        self.af, self.bf, self.cf, self.df = a, b[:, 0], c[0], float(d[0, 0])
        ai, bi, ci, di = self.parts.integrator_ss
        self.ai, self.bi, self.ci, self.di = float(ai[0, 0]), float(bi[0, 0]), float(ci[0, 0]), float(di[0, 0])
        self.nf = a.shape[0]
        self.damping_gain = design.active_damping_m3_s_pa / design.damping_flow_gain_m3_rad

    def damping(self, s: Signals) -> np.ndarray:
        """Servo speed the active damping subtracts, C_L p_L / K_q (figure 7.20)."""
        return self.damping_gain * (s.p_piston - self.design.area_ratio * s.p_rod)  # eq. (7.14)

    def servo(self, s: Signals, xf: np.ndarray, xi: np.ndarray, exc: np.ndarray):
        """Unlimited servo speed, next filter state and next integrator state."""
        d = self.design
        e = s.reference_velocity + d.position_gain * (s.reference_position - s.position) - s.velocity
        e_aw = e + d.anti_windup_gain * exc
        w = xf @ self.cf + self.df * e_aw
        xf_next = xf @ self.af.T + np.outer(e_aw, self.bf)
        u_i = self.ci * xi + self.di * w
        xi_next = self.ai * xi + self.bi * w
        u = self.parts.proportional * e + u_i - self.damping(s)
        return u, xf_next, xi_next


class CascadeController:
    """One thesis controller set: position P + velocity C_v (+ damping, + pressure P).

    State row layout: [integrator, previous excess, filter states...].
    """

    def __init__(self, design: ControllerDesign, sample_time_s: float = CONTROL_PERIOD_S) -> None:
        if not isinstance(design, ControllerDesign):
            raise ValueError(f"design must be a ControllerDesign, got {type(design).__name__}")
        self.design = design
        self.sample_time_s = sample_time_s
        self._loop = _Loop(design, sample_time_s)
        self.state_size = 2 + self._loop.nf

    def initial_state(self, n: int) -> np.ndarray:
        """Zero integrators and filters for ``n`` rows."""
        return np.zeros((n, self.state_size))

    def start(self, s: Signals, rows: np.ndarray, state: np.ndarray) -> None:
        """Reset ``rows`` in place, integrator preset to cancel the static damping term.

        With C_L on the absolute p_L (a static gain, as the thesis implements it) a zero
        integrator would command -C_L p_L / K_q (about -100 rad/s from the gravity load
        alone) at the first sample; presetting it makes the start bumpless.
        """
        state[rows] = 0.0
        state[rows, 0] = self._loop.damping(s)[rows] / self._loop.ci

    def step(self, s: Signals, state: np.ndarray,
             servo_limit_rad_s: ServoLimit = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(servo speed rad/s limited to ``servo_limit_rad_s``, spool fraction in [0, 1], next state)."""
        d = self.design
        u, xf, xi = self._loop.servo(s, state[:, 2:], state[:, 0], state[:, 1])
        lim = d.servo_limit_rad_s if servo_limit_rad_s is None else servo_limit_rad_s
        u_sat = np.clip(u, -lim, lim)
        new = np.empty_like(state)
        new[:, 0], new[:, 1], new[:, 2:] = xi, u_sat - u, xf
        return u_sat, _pressure_spool(d.pressure_gain, d.pressure_reference_pa, s.p_piston), new


class SwitchedController:
    """Positive and negative set of one family, picked by the sign of the reference velocity.

    The set follows the sign of v_ref; while |v_ref| is below ``deadband_m_s`` it follows
    the first preview beyond it, else it keeps the current set (start: positive). The free
    integrator is shared, so the servo command has no bump at a switch; the newly active
    input filter starts from zero. The negative set's pressure loop stays active in both
    directions (it only ever opens the valve above 25 bar).

    State row layout: [integrator, previous excess, set (+1/-1, 0 = undecided), filter+, filter-].
    """

    def __init__(self, positive: ControllerDesign, negative: ControllerDesign,
                 sample_time_s: float = CONTROL_PERIOD_S, deadband_m_s: float = 1e-3) -> None:
        if positive.direction != "positive" or negative.direction != "negative":
            raise ValueError("positive/negative must be designs of direction 'positive' and 'negative'")
        if deadband_m_s < 0.0:
            raise ValueError(f"deadband_m_s must be >= 0, got {deadband_m_s}")
        self.positive, self.negative = _Loop(positive, sample_time_s), _Loop(negative, sample_time_s)
        self.deadband_m_s = deadband_m_s
        self.sample_time_s = sample_time_s
        self.state_size = 3 + self.positive.nf + self.negative.nf

    def initial_state(self, n: int) -> np.ndarray:
        return np.zeros((n, self.state_size))

    def direction(self, s: Signals, current: np.ndarray) -> np.ndarray:
        """+1 / -1 per row from the reference velocity and its previews."""
        refs = np.column_stack([s.reference_velocity, s.reference_velocity_previews]) \
            if s.reference_velocity_previews.size else s.reference_velocity[:, None]
        big = np.abs(refs) > self.deadband_m_s
        first = np.argmax(big, axis=1)
        sign = np.sign(refs[np.arange(refs.shape[0]), first])
        keep = np.where(current == 0.0, 1.0, current)
        return np.where(big.any(axis=1), sign, keep)

    def start(self, s: Signals, rows: np.ndarray, state: np.ndarray) -> None:
        """Reset ``rows`` in place: pick the set, preset the integrator (see CascadeController.start)."""
        state[rows] = 0.0
        sel = self.direction(s, np.zeros(state.shape[0]))
        damp = np.where(sel > 0, self.positive.damping(s), self.negative.damping(s))
        state[rows, 0] = damp[rows] / self.positive.ci
        state[rows, 2] = sel[rows]

    def step(self, s: Signals, state: np.ndarray,
             servo_limit_rad_s: ServoLimit = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """See :meth:`CascadeController.step`."""
        nfp = self.positive.nf
        sel = self.direction(s, state[:, 2])
        switched = sel != state[:, 2]
        xfp, xfn = state[:, 3:3 + nfp].copy(), state[:, 3 + nfp:].copy()
        xfp[switched & (sel > 0)] = 0.0
        xfn[switched & (sel < 0)] = 0.0
        up, xfp_n, xip = self.positive.servo(s, xfp, state[:, 0], state[:, 1])
        un, xfn_n, xin = self.negative.servo(s, xfn, state[:, 0], state[:, 1])
        pos = sel > 0
        u = np.where(pos, up, un)
        lim = servo_limit_rad_s
        if lim is None:
            lim = np.where(pos, self.positive.design.servo_limit_rad_s, self.negative.design.servo_limit_rad_s)
        u_sat = np.clip(u, -lim, lim)
        new = state.copy()
        new[:, 0] = np.where(pos, xip, xin)
        new[:, 1] = u_sat - u
        new[:, 2] = sel
        new[pos, 3:3 + nfp] = xfp_n[pos]
        new[~pos, 3 + nfp:] = xfn_n[~pos]
        d = self.negative.design
        return u_sat, _pressure_spool(d.pressure_gain, d.pressure_reference_pa, s.p_piston), new


class BlendedController:
    """Section 7.4 (proposed, never tested in the thesis): tanh blend of the two HP sets.

    lambda = (1 + tanh((v_ref - v_switch) / margin)) / 2 weights the positive set; the PI
    gains K_p and K_i, the position gain and C_L are blended, and the integrator integrates
    K_i(lambda) e (Tustin), so the command stays continuous while the gains move. The
    negative set's pressure loop is always active (only opens above 25 bar).

    State row layout: [integrator, previous excess].
    """

    def __init__(self, positive: ControllerDesign | None = None, negative: ControllerDesign | None = None,
                 switching_velocity_m_s: float = 0.0, switching_margin_m_s: float = 0.02,
                 sample_time_s: float = CONTROL_PERIOD_S) -> None:
        positive = positive or CONTROLLER_DESIGNS["high_performance_positive"]
        negative = negative or CONTROLLER_DESIGNS["high_performance_negative"]
        if positive.direction != "positive" or negative.direction != "negative":
            raise ValueError("positive/negative must be designs of direction 'positive' and 'negative'")
        if not switching_margin_m_s > 0.0:
            raise ValueError(f"switching_margin_m_s must be > 0, got {switching_margin_m_s}")
        self.loops = (_Loop(positive, sample_time_s), _Loop(negative, sample_time_s))
        for lp in self.loops:
            if lp.nf != 0:
                raise ValueError(f"blending needs PI velocity controllers; {lp.design.name} has an input filter")
        self.switching_velocity_m_s = switching_velocity_m_s
        self.switching_margin_m_s = switching_margin_m_s
        self.sample_time_s = sample_time_s
        self.state_size = 2

    def initial_state(self, n: int) -> np.ndarray:
        return np.zeros((n, self.state_size))

    def weight(self, reference_velocity: np.ndarray) -> np.ndarray:
        """Weight of the positive set, 0..1 (figure 7.29)."""
        return 0.5 * (1.0 + np.tanh((reference_velocity - self.switching_velocity_m_s) / self.switching_margin_m_s))

    def _blend(self, lam: np.ndarray, attr) -> np.ndarray:
        a, b = (attr(lp) for lp in self.loops)
        return lam * a + (1.0 - lam) * b

    def start(self, s: Signals, rows: np.ndarray, state: np.ndarray) -> None:
        """Reset ``rows`` in place, integrator preset to cancel the blended damping term."""
        lam = self.weight(s.reference_velocity)
        damp = lam * self.loops[0].damping(s) + (1.0 - lam) * self.loops[1].damping(s)
        state[rows] = 0.0
        state[rows, 0] = damp[rows] / self.loops[1].ci

    def step(self, s: Signals, state: np.ndarray,
             servo_limit_rad_s: ServoLimit = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """See :meth:`CascadeController.step`."""
        lam = self.weight(s.reference_velocity)
        kp = self._blend(lam, lambda lp: lp.parts.proportional)
        ki = self._blend(lam, lambda lp: lp.df)
        kpos = self._blend(lam, lambda lp: lp.design.position_gain)
        kt = self._blend(lam, lambda lp: lp.design.anti_windup_gain)
        kd = self._blend(lam, lambda lp: lp.damping_gain)
        neg = self.loops[1]
        e = s.reference_velocity + kpos * (s.reference_position - s.position) - s.velocity
        w = ki * (e + kt * state[:, 1])
        u_i = neg.ci * state[:, 0] + neg.di * w
        xi = neg.ai * state[:, 0] + neg.bi * w
        u = kp * e + u_i - kd * (s.p_piston - neg.design.area_ratio * s.p_rod)
        lim = neg.design.servo_limit_rad_s if servo_limit_rad_s is None else servo_limit_rad_s
        u_sat = np.clip(u, -lim, lim)
        new = np.column_stack([xi, u_sat - u])
        d = neg.design
        return u_sat, _pressure_spool(d.pressure_gain, d.pressure_reference_pa, s.p_piston), new
