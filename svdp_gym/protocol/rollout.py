"""Episode roll-outs, metric aggregation, tables and trace plots for any SvDP policy.

A *policy* is any object with the stable-baselines3 ``predict`` signature
``predict(obs, state=None, episode_start=None, deterministic=True) -> (action, state)``:
SB3 models and the thesis baselines (``baselines.make``) both qualify. Nothing here imports
torch, so the module is shared by ``studies.thesis_acceptance`` and the RL training scripts.

>>> import baselines
>>> from svdp_gym.protocol.rollout import evaluate
>>> result = evaluate(baselines.make("high_performance", "positive"), "svdp_gym/SvDP-Positive-v0")
>>> result.mean()["rms_velocity_error_mm_s"]  # doctest: +SKIP
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import gymnasium as gym
import numpy as np

import svdp_gym  # noqa: F401  (registers the env ids)
from svdp_gym.constants import CONTROL_PERIOD_S, PRESSURE_LIMIT_BAR, RAD_S_TO_RPM
from svdp_gym.task.observation import INDEX, SCALES


INFO_KEYS: tuple[str, ...] = (
    "piston_position_m",
    "piston_velocity_m_s",
    "reference_position_m",
    "reference_velocity_m_s",
    "p_piston_bar",
    "p_rod_bar",
    "servo_speed_rpm",
    "valve_spool",
    "cost",
    "reward_tracking",
    "reward_pressure",
)
"""Per-step ``info`` entries a recorded trace keeps (one value per agent step)."""

TRACE_KEYS: tuple[str, ...] = ("time_s", *INFO_KEYS, "servo_command_rpm", "valve_command", "reward",
                                "measured_position_m", "measured_velocity_m_s")
"""All arrays of a recorded trace: the info keys plus time, the commands sent, the reward
and the measured position / velocity signal of the observation returned by that step
(what the policy sees next: with ``sensor_noise`` the noisy position and SA2 estimate).

``servo_command_rpm`` is action[0] clipped to [-1, 1] times the episode's servo speed limit
(``env.unwrapped.servo_speed_limit_rad_s``: 3000 rpm nominal, another value with ``params``), ``valve_command`` the spool
command (action[1] + 1) / 2 in [0, 1]. ``time_s`` is the time at the end of each step.
"""


@dataclass(frozen=True)
class EpisodeResult:
    """One episode: the env's ``episode_metrics``, return, length (agent steps) and trace."""

    metrics: dict[str, float]
    episode_return: float
    length: int
    terminated: bool
    trace: dict[str, np.ndarray] | None = None


@dataclass(frozen=True)
class EvaluationResult:
    """Episodes of one policy on one env configuration."""

    env_id: str
    env_kwargs: dict
    episodes: tuple[EpisodeResult, ...] = field(default_factory=tuple)

    def _table(self) -> dict[str, np.ndarray]:
        keys: list[str] = []
        for ep in self.episodes:
            keys += [k for k in ep.metrics if k not in keys]
        out = {k: np.array([float(ep.metrics.get(k, math.nan)) for ep in self.episodes]) for k in keys}
        out["episode_return"] = np.array([ep.episode_return for ep in self.episodes], dtype=float)
        out["length"] = np.array([ep.length for ep in self.episodes], dtype=float)
        out["terminated"] = np.array([float(ep.terminated) for ep in self.episodes])
        return out

    def mean(self) -> dict[str, float]:
        """Mean over episodes of every metric, plus episode_return, length and terminated (fraction)."""
        if not self.episodes:
            return {}
        return {k: float(np.mean(v)) for k, v in self._table().items()}

    def std(self) -> dict[str, float]:
        """Population standard deviation over episodes (0 for a single episode)."""
        if not self.episodes:
            return {}
        return {k: float(np.std(v)) for k, v in self._table().items()}


_POS, _VEL = INDEX["position"], INDEX["velocity"]
_POS_SCALE, _VEL_SCALE = float(SCALES[_POS]), float(SCALES[_VEL])


def rollout(policy: Any, env: gym.Env, seed: int, record: bool = False) -> EpisodeResult:
    """Run one episode of ``policy`` on ``env`` from ``env.reset(seed=seed)``.

    Calls ``policy.reset()`` if it exists, passes ``episode_start=[True]`` on the first step
    (False afterwards) and feeds back the recurrent ``state`` ``predict`` returns, as
    stable-baselines3's ``evaluate_policy`` does. ``deterministic=True`` throughout.
    ``record=True`` keeps per-step arrays of :data:`TRACE_KEYS` in ``trace``.
    """
    if not hasattr(policy, "predict"):
        raise TypeError(f"policy must have a predict method, got {type(policy).__name__}")
    reset = getattr(policy, "reset", None)
    if callable(reset):
        reset()
    obs, _ = env.reset(seed=int(seed))
    servo_limit_rad_s = env.unwrapped.servo_speed_limit_rad_s
    set_servo_limit = getattr(policy, "set_servo_limit", None)
    if callable(set_servo_limit):
        set_servo_limit(servo_limit_rad_s)  # a randomised or user-set limit reaches the baselines
    state = None
    start = np.ones(1, dtype=bool)
    not_start = np.zeros(1, dtype=bool)
    total = 0.0
    length = 0
    terminated = truncated = False
    info: dict = {}
    rows: list[tuple[float, ...]] | None = [] if record else None
    scale_rpm = servo_limit_rad_s * RAD_S_TO_RPM
    dt = float(getattr(env.unwrapped, "action_repeat", 1)) * CONTROL_PERIOD_S
    while not (terminated or truncated):
        action, state = policy.predict(obs, state=state, episode_start=start if length == 0 else not_start,
                                       deterministic=True)
        action = np.asarray(action, dtype=np.float32).reshape(env.action_space.shape)
        obs, reward, terminated, truncated, info = env.step(action)
        total += float(reward)
        length += 1
        if rows is not None:
            a0 = min(max(float(action[0]), -1.0), 1.0)
            a1 = min(max(float(action[1]), -1.0), 1.0)
            rows.append((length * dt, *(float(info.get(k, math.nan)) for k in INFO_KEYS),
                         a0 * scale_rpm, 0.5 * (a1 + 1.0), float(reward),
                         float(obs[_POS]) * _POS_SCALE, float(obs[_VEL]) * _VEL_SCALE))
    metrics = {k: float(v) for k, v in info.get("episode_metrics", {}).items()}
    trace = None
    if rows is not None:
        arr = np.array(rows, dtype=np.float64).reshape(-1, len(TRACE_KEYS))
        trace = {k: arr[:, i].copy() for i, k in enumerate(TRACE_KEYS)}
    return EpisodeResult(metrics, total, length, bool(terminated), trace)


def evaluate(policy: Any, env_id: str, env_kwargs: dict | None = None, n_episodes: int = 1,
             seed: int = 0, record_first: bool = False) -> EvaluationResult:
    """``n_episodes`` roll-outs of ``policy`` on ``gym.make(env_id, **env_kwargs)``.

    Episode i starts from ``reset(seed=seed + i)``; with ``record_first`` the first episode
    keeps its trace. The env is closed afterwards.
    """
    if isinstance(n_episodes, bool) or not isinstance(n_episodes, (int, np.integer)) or n_episodes < 1:
        raise ValueError(f"n_episodes must be an integer >= 1, got {n_episodes!r}")
    kwargs = dict(env_kwargs or {})
    env = gym.make(env_id, **kwargs)
    try:
        episodes = tuple(rollout(policy, env, seed + i, record=record_first and i == 0)
                         for i in range(int(n_episodes)))
    finally:
        env.close()
    return EvaluationResult(env_id, kwargs, episodes)


def _cell(value: Any, fmt: str | None) -> str:
    if value is None:
        return ""
    if isinstance(value, (float, np.floating)):
        if not math.isfinite(value):
            return "-" if math.isnan(value) else str(value)
        return format(float(value), fmt or ".3g")
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool) and fmt:
        return format(int(value), fmt)
    return str(value)


def format_table(rows: list[dict], columns: list[tuple[str, str]], floatfmt: str | Mapping[str, str] = ".2f") -> str:
    """A GitHub-markdown table (also readable as plain text) of ``rows``.

    ``columns`` is a list of (key, header); a missing key or None gives an empty cell,
    NaN gives "-", floats use ``floatfmt`` (one format, or a dict key -> format), anything
    else ``str``. Columns are padded to a common width.
    """
    if not columns:
        raise ValueError("columns must not be empty")
    fmts = floatfmt if isinstance(floatfmt, Mapping) else {}
    default = None if isinstance(floatfmt, Mapping) else floatfmt
    header = [h for _, h in columns]
    body = [[_cell(row.get(k), fmts.get(k, default)) for k, _ in columns] for row in rows]
    widths = [max([len(header[j])] + [len(r[j]) for r in body] + [3]) for j in range(len(columns))]
    numeric = [all(_looks_numeric(r[j]) for r in body) and bool(body) for j in range(len(columns))]

    def line(cells: Sequence[str]) -> str:
        return "| " + " | ".join(c.rjust(w) if num else c.ljust(w)
                                 for c, w, num in zip(cells, widths, numeric)) + " |"

    sep = "|" + "|".join(("-" * (w + 1) + ":") if num else ("-" * (w + 2)) for w, num in zip(widths, numeric)) + "|"
    return "\n".join([line(header), sep, *(line(r) for r in body)])


def _looks_numeric(text: str) -> bool:
    if text in ("", "-"):
        return True
    try:
        float(text.rstrip("%x"))
        return True
    except ValueError:
        return False


def plot_traces(traces: dict[str, dict[str, np.ndarray]], path, title: str) -> None:
    """Overlay several policies' traces of one episode: velocity error and both pressures.

    ``traces`` maps a label to a recorded trace (:func:`rollout` with ``record=True``).
    Top: velocity error (reference - true, mm/s); bottom: p_p (solid) and p_r (dashed) in
    bar with the 25 bar limit line. Written with a bare Figure + FigureCanvasAgg (no pyplot
    state), so it is safe in threads and headless runs.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    if not traces:
        raise ValueError("traces must not be empty")
    fig = Figure(figsize=(10, 6.5), constrained_layout=True)
    FigureCanvasAgg(fig)
    ax_v, ax_p = fig.subplots(2, 1, sharex=True)
    for i, (label, tr) in enumerate(traces.items()):
        color = f"C{i % 10}"
        t = np.asarray(tr["time_s"])
        err = 1e3 * (np.asarray(tr["reference_velocity_m_s"]) - np.asarray(tr["piston_velocity_m_s"]))
        ax_v.plot(t, err, color=color, lw=0.9, label=label)
        ax_p.plot(t, tr["p_piston_bar"], color=color, lw=0.9, label=f"{label} p_p")
        ax_p.plot(t, tr["p_rod_bar"], color=color, lw=0.9, ls="--", label=f"{label} p_r")
    ax_p.axhline(PRESSURE_LIMIT_BAR, color="k", lw=0.8, ls=":", label="25 bar")
    ax_v.set_ylabel("velocity error [mm/s]")
    ax_p.set_ylabel("pressure [bar]")
    ax_p.set_xlabel("time [s]")
    for ax in (ax_v, ax_p):
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, ncol=2, loc="best")
    fig.suptitle(title)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def plot_run(trace: dict[str, np.ndarray], path, title: str) -> None:
    """Four panels of one recorded episode: position, velocity with reference, pressures
    (with the 25 bar line) and the servo command / measured servo speed."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10, 9), constrained_layout=True)
    FigureCanvasAgg(fig)
    axes = fig.subplots(4, 1, sharex=True)
    t = trace["time_s"]
    axes[0].plot(t, 1e3 * trace["reference_position_m"], "k--", lw=0.9, label="reference")
    axes[0].plot(t, 1e3 * trace["piston_position_m"], "C0", lw=0.9, label="piston")
    axes[0].set_ylabel("position [mm]")
    axes[1].plot(t, 1e3 * trace["reference_velocity_m_s"], "k--", lw=0.9, label="reference")
    axes[1].plot(t, 1e3 * trace["piston_velocity_m_s"], "C0", lw=0.9, label="piston")
    axes[1].set_ylabel("velocity [mm/s]")
    axes[2].plot(t, trace["p_piston_bar"], "C0", lw=0.9, label="p_p")
    axes[2].plot(t, trace["p_rod_bar"], "C1", lw=0.9, label="p_r")
    axes[2].axhline(PRESSURE_LIMIT_BAR, color="k", lw=0.8, ls=":", label="25 bar")
    axes[2].set_ylabel("pressure [bar]")
    axes[3].plot(t, trace["servo_command_rpm"], "C2", lw=0.7, label="servo command")
    axes[3].plot(t, trace["servo_speed_rpm"], "C3", lw=0.7, alpha=0.7, label="servo speed")
    axes[3].set_ylabel("servo [rpm]")
    axes[3].set_xlabel("time [s]")
    if np.any(trace["valve_command"] > 0):
        ax2 = axes[3].twinx()
        ax2.plot(t, 100 * trace["valve_command"], "C4", lw=0.7, label="valve command")
        ax2.set_ylabel("valve [%]")
        ax2.legend(fontsize=7, loc="lower right")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="upper right")
    fig.suptitle(title)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
