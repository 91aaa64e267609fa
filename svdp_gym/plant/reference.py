"""The reference solution: the plant's right-hand side under scipy's stiff solver, and its inputs.

:func:`reference_open_loop` integrates piecewise-constant inputs with ``solve_ivp`` (Radau,
rtol 1e-8) on the same kernel as the fast integrator; :func:`bang_bang_segments` gives the
inputs an untrained agent sends, :func:`segment_inputs` the same as rows for
:func:`svdp_gym.plant.simulate`.
"""
from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from svdp_gym.constants import CONTROL_PERIOD_S
from svdp_gym.plant import model as md
from svdp_gym.plant.linearisation import state_jacobian
from svdp_gym.plant.parameters import SvdpParameters


def segment_inputs(segments: list[tuple[float, np.ndarray]]) -> np.ndarray:
    """One input row per control period of piecewise-constant ``[(duration_s, u), ...]``
    (the input format of :func:`svdp_gym.plant.simulate`)."""
    return np.concatenate([np.tile(u, (int(round(d / CONTROL_PERIOD_S)), 1)) for d, u in segments])


def bang_bang_segments(period_ms: int, valve: bool, seed: int, servo_limit_rad_s: float,
                       duration_s: float = 1.0) -> list[tuple[float, np.ndarray]]:
    """The inputs an untrained RL agent gives: the servo at +-``servo_limit_rad_s`` with a random
    sign every ``period_ms``, the piston-side valve shut or (``valve``) shut / fully open at
    random at each switch; piecewise constant, for :func:`reference_open_loop`."""
    rng = np.random.default_rng(seed)
    n = int(round(duration_s / CONTROL_PERIOD_S))
    segments, k = [], 0
    while k < n:
        periods = min(period_ms, n - k)
        sign = rng.choice([-1.0, 1.0])
        spool = float(rng.choice([0.0, 1.0])) if valve else 0.0
        segments.append((periods * CONTROL_PERIOD_S, np.array([sign * servo_limit_rad_s, spool, 0.0])))
        k += periods
    return segments


def reference_open_loop(x0: np.ndarray, segments: list[tuple[float, np.ndarray]],
                        model: md.PlantModel | SvdpParameters | None = None, rtol: float = 1e-8,
                        method: str = "Radau") -> tuple[np.ndarray, np.ndarray]:
    """Integrate piecewise-constant inputs ``[(duration_s, u), ...]`` with a stiff scipy solver.

    Returns (time_s, states) sampled every 1 ms after t = 0 (row k is the state at (k+1) ms),
    aligned with :func:`svdp_gym.plant.simulate`.
    """
    m = md.as_model(model)
    alg = np.empty(md.N_ALGEBRAIC)

    def jac(u):
        def jacobian(t, x):
            return state_jacobian(x, u, m)
        return jacobian

    x = np.array(x0, dtype=np.float64)
    times, states = [], []
    t0 = 0.0
    for duration, u in segments:
        u = np.asarray(u, dtype=np.float64)
        n = int(round(duration / CONTROL_PERIOD_S))
        t_eval = t0 + CONTROL_PERIOD_S * np.arange(1, n + 1)

        def f(t, y, u=u):
            dx = np.empty(md.N_STATES)
            md.rhs_into(y, u, m.vector, m.arrays, alg, dx)
            return dx

        sol = solve_ivp(f, (t0, t_eval[-1]), x, method=method, t_eval=t_eval, rtol=rtol,
                        atol=md.STATE_SCALE * rtol, jac=jac(u))
        if not sol.success:
            raise RuntimeError(f"reference solver failed: {sol.message}")
        times.append(sol.t)
        states.append(sol.y.T)
        x = sol.y[:, -1].copy()
        t0 = t_eval[-1]
    return np.concatenate(times), np.concatenate(states)
