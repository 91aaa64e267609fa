"""The thesis' cascade controllers (chapter 7), discretised with Tustin at 1 ms (section 8.1).

Structure of every set (figures 7.6, 7.15, 7.20), per 1 ms sample:

    v_cmd  = v_ref + K_pos (x_ref - x)          position P loop + velocity feed-forward
    e      = v_cmd - v                           velocity error (m/s)
    omega  = P e + I(F(e + K_t exc))            velocity controller C_v(s) = P + F(s)/s
             - C_L p_L / K_q                    active damping, p_L = p_p - alpha p_r (7.14)
    omega  limited to +-servo limit (3000 rpm nominal), exc = omega_limited - omega (next sample)
    spool  = clip(K_pp (p_ref - p_p), 0, 1)     piston-side PDV, only ever opening

C_v(s) is split into a proportional part P and a proper F(s) in front of a free
integrator: for the conservative sets F is the second-order input filter K/(s+a)^2 and
P = 0, for the high-performance PI sets F = K_i and P = K_p. F and the integrator are
discretised separately with ``scipy.signal.cont2discrete(method="bilinear")``; since Tustin
is a substitution of s, the product of the two is exactly the Tustin image of C_v.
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
from scipy import signal

from svdp_gym.constants import CONTROL_PERIOD_S, DIRECTION_SIGNS, PRESSURE_LIMIT_BAR
from svdp_gym.plant.parameters import NOMINAL
from svdp_gym.plant.parameters import BAR_TO_PA

SERVO_LIMIT_RAD_S = NOMINAL.servo_speed_limit_rad_s
"""Nominal servo speed limit (+-3000 rpm); an episode's own limit is passed to ``step``."""
PISTON_AREA_M2 = NOMINAL.piston_area_m2
AREA_RATIO = NOMINAL.rod_area_m2 / NOMINAL.piston_area_m2
ACTIVE_DAMPING_FLOW_GAIN_M3_RAD = NOMINAL.displacement_piston_m3_rev / (2.0 * np.pi)
"""K_q = D_p / (2 pi) = 4.456e-6 m^3/rad: turns the damping flow C_L p_L into servo speed (fig. 7.20)."""
PRESSURE_REFERENCE_PA = PRESSURE_LIMIT_BAR * BAR_TO_PA
"""p_p reference of the pressure loops (sections 7.2.2, 7.3.3): the 25 bar limit."""
DIRECTIONS = tuple(d for d, sign in DIRECTION_SIGNS.items() if sign != 0)
"""Directions a single controller set is designed for ("positive", "negative")."""


@dataclass(frozen=True)
class ControllerDesign:
    """One continuous controller set of chapter 7 (sections 7.1-7.3, docs/baselines.md).

    velocity_num/den: C_v(s) from velocity error (m/s) to servo speed (rad/s), with one
    free integrator. position_gain: K_pos, position error (m) to velocity correction
    (m/s). pressure_gain: K_pp, p_p error (Pa) to spool fraction (<= 0; 0 = no loop).
    active_damping_m3_s_pa: C_L on p_L. anti_windup_gain: K_t, servo excess (rad/s) to
    equivalent velocity error (m/s), tuned on the linear plant (see ``tune_anti_windup``).
    servo_limit_rad_s: the limit used when ``step`` is given none (nominal plant).
    """

    name: str
    direction: str
    velocity_num: tuple[float, ...]
    velocity_den: tuple[float, ...]
    position_gain: float
    pressure_gain: float = 0.0
    active_damping_m3_s_pa: float = 0.0
    anti_windup_gain: float = 0.0
    pressure_reference_pa: float = PRESSURE_REFERENCE_PA
    damping_flow_gain_m3_rad: float = ACTIVE_DAMPING_FLOW_GAIN_M3_RAD
    area_ratio: float = AREA_RATIO
    servo_limit_rad_s: float = SERVO_LIMIT_RAD_S

    def __post_init__(self) -> None:
        if self.direction not in DIRECTIONS:
            raise ValueError(f"direction must be one of {DIRECTIONS}, got {self.direction!r}")
        den = np.asarray(self.velocity_den, dtype=float)
        num = np.asarray(self.velocity_num, dtype=float)
        if den.ndim != 1 or den.size < 2 or den[-1] != 0.0 or den[0] == 0.0:
            raise ValueError("velocity_den must be 1-D, highest power first, with a free integrator (last coefficient 0)")
        if num.ndim != 1 or num.size == 0 or num.size > den.size:
            raise ValueError("velocity_num must be 1-D and not of higher degree than velocity_den")
        if self.pressure_gain > 0.0:
            raise ValueError("pressure_gain must be <= 0 (G_22 has negative gain; 0 disables the loop)")
        for name in ("position_gain", "active_damping_m3_s_pa", "anti_windup_gain"):
            if getattr(self, name) < 0.0 or not np.isfinite(getattr(self, name)):
                raise ValueError(f"{name} must be finite and >= 0, got {getattr(self, name)}")
        if self.servo_limit_rad_s <= 0.0 or self.damping_flow_gain_m3_rad <= 0.0:
            raise ValueError("servo_limit_rad_s and damping_flow_gain_m3_rad must be > 0")


# K_t: tuned with design.tune_anti_windup on the thesis' linear plants: rms velocity error
# over 1.5 s after the saturating 187.5 mm/s step of the ramp trajectory (fig. 7.8). The
# minimum is flat over 1e-3..3e-3 for all four sets (e.g. cons+ 56.9 mm/s at K_t = 0,
# 50.1 at 2e-3; HP+ 21.6 -> 20.1 at 1e-3). The conservative anti-windup loop
# K_t K / (s (s+a)^2) is unstable beyond K_t = 2 a^3 / K (5.0e-3 cons+, 5.4e-3 cons-),
# hence 2e-3 there; for the PI sets 1e-3 is a tracking time constant 1/(K_i K_t) of
# 11 ms (HP+) and 6 ms (HP-).
CONTROLLER_DESIGNS: dict[str, ControllerDesign] = {
    d.name: d
    for d in (
        ControllerDesign(  # eq. (7.2), (7.4)
            "conservative_positive", "positive",
            (15.6e6,), tuple(np.polymul([1.0, 0.0], np.polymul([1.0, 34.0], [1.0, 34.0]))),
            position_gain=4.8, anti_windup_gain=2.0e-3,
        ),
        ControllerDesign(  # eq. (7.11), (7.13), (7.10)
            "conservative_negative", "negative",
            (96.26e6,), tuple(np.polymul([1.0, 0.0], np.polymul([1.0, 64.0], [1.0, 64.0]))),
            position_gain=7.5, pressure_gain=-2e-7, anti_windup_gain=2.0e-3,
        ),
        ControllerDesign(  # eq. (7.26), (7.27), C_L+ section 7.3.1
            "high_performance_positive", "positive",
            (3000.0, 3000.0 * 30.0), (1.0, 0.0),
            position_gain=11.2, active_damping_m3_s_pa=1.215e-9, anti_windup_gain=1.0e-3,
        ),
        ControllerDesign(  # eq. (7.29), (7.30), (7.28), C_L- section 7.3.1
            "high_performance_negative", "negative",
            (2750.0, 2750.0 * 60.0), (1.0, 0.0),
            position_gain=17.8, pressure_gain=-5.8e-7, active_damping_m3_s_pa=727.5e-12,
            anti_windup_gain=1.0e-3,
        ),
    )
}


@dataclass(frozen=True)
class DiscreteParts:
    """Tustin realisation of C_v = P + F(s)/s: state-space (A, B, C, D) of F and of 1/s."""

    proportional: float
    filter_ss: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
    integrator_ss: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
    filter_tf: tuple[np.ndarray, np.ndarray]
    integrator_tf: tuple[np.ndarray, np.ndarray]


def split_integrator(num: np.ndarray, den: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """C(s) = N / (s D) -> (P, F_num, F_den) with C = P + F / s and F proper."""
    num = np.asarray(num, dtype=float)
    den = np.asarray(den, dtype=float)
    s_d = den  # = s * D
    d = den[:-1]
    p = num[0] / s_d[0] if num.size == s_d.size else 0.0
    rest = np.polysub(num, p * s_d)  # degree < deg(s D); F = rest / D
    rest = np.trim_zeros(rest, "f")
    if rest.size == 0:
        rest = np.array([0.0])
    return float(p), rest, d


def _tustin(num: np.ndarray, den: np.ndarray, ts: float):
    """Bilinear discretisation, returned as both (num_z, den_z) and discrete (A, B, C, D)."""
    num_z, den_z, _ = signal.cont2discrete((num, den), ts, method="bilinear")
    num_z = np.atleast_1d(np.squeeze(num_z))
    if den.size == 1:  # static gain: no state
        k = float(num[-1] / den[0])
        return (np.array([k]), np.array([1.0])), (np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.array([[k]]))
    a, b, c, d = signal.cont2discrete(signal.tf2ss(num, den), ts, method="bilinear")[:4]
    return (num_z, np.atleast_1d(den_z)), (a, b, c, d)


def discretise(design: ControllerDesign, sample_time_s: float = CONTROL_PERIOD_S) -> DiscreteParts:
    """Tustin (eq. 8.1) images of the velocity controller's parts at ``sample_time_s``."""
    if not sample_time_s > 0.0:
        raise ValueError(f"sample_time_s must be > 0, got {sample_time_s}")
    p, f_num, f_den = split_integrator(np.asarray(design.velocity_num), np.asarray(design.velocity_den))
    f_tf, f_ss = _tustin(f_num, f_den, sample_time_s)
    i_tf, i_ss = _tustin(np.array([1.0]), np.array([1.0, 0.0]), sample_time_s)
    return DiscreteParts(p, f_ss, i_ss, f_tf, i_tf)


# --------------------------------------------------------------------------------------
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
