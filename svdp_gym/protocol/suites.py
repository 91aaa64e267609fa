"""The benchmark protocol: held-out validation and test suites, a parallel runner and the report.

Training, checkpoint selection and the reported figures must not all see the same episodes,
or evaluation cannot tell learning from memorising one trajectory. The protocol:

* **training** draws its references from :mod:`svdp_gym.task.references` (``trajectory="random"``)
  and seeds its environments with seeds in :data:`TRAINING_SEEDS` (below 1 000 000);
* the **validation** suite is for checkpoint selection and tuning (hyperparameters,
  controller gains, reward weights); its stochastic episodes use :data:`VALIDATION_SEEDS`;
* the **test** suite is for reported figures only; its stochastic episodes use
  :data:`TEST_SEEDS`. **Nothing is tuned or selected on the test suite**: run it once per
  finished policy and report what comes out.

Each suite holds named cases for the three ids (positive, negative, full). A case is plain
data: the env id, its kwargs (a :class:`~svdp_gym.task.trajectories.Trajectory` built with the
builders of :mod:`svdp_gym.task.references`, ``sensor_noise``, ``randomize``) and its seeds. The
trajectories: the thesis quintic and ramp (chapter 4), strokes at a quarter and half the
thesis' 187.5 mm/s over partial and shifted strokes and at the pumps' speed limit
(:func:`svdp_gym.task.references.speed_limit_m_s`: 203 / 213 mm/s; 1.25x, 234 mm/s, is more than
the 28 cc pump's ideal flow gives moving out, 226 mm/s, and than the plant reaches moving in
at full servo speed, 229 mm/s, see tests/test_references.py), and for the full id a sinusoid
and a multi-segment motion. The validation cases
use other speeds, positions and blends than the test cases. The **thesis trajectories are test
cases only**: they are the published comparison points, and no validation episode equals a test
episode (``tests/test_benchmark.py`` checks it). Validation has thesis-shaped strokes of its own
instead (quintic and ramp, 120 -> 630 mm at 0.9x the thesis speed, all four conditions). The
report gives the aggregate over all cases (none of them seen by validation) and, beside it,
over the thesis cases and over the others.

Conditions: ``nominal`` (ideal sensors, nominal plant, deterministic: one episode),
``sensor_noise`` (section 8.2 position noise and the SA2 estimate), ``randomize`` (plant
parameters drawn at reset) and ``both``; the stochastic ones run :data:`DEFAULT_EPISODES`
seeds. To keep a two-baseline test run to a few minutes on two cores, the thesis
trajectories run all four conditions and the other trajectories ``nominal`` and ``both``
(:data:`OTHER_CONDITIONS`).

:func:`run_suite` runs every (policy, case, seed) episode in a process pool and returns the
report: per policy and case the mean and 95 % bootstrap interval of the metrics in
:data:`METRICS`, and per policy the geometric mean over cases of its rms velocity error
relative to the conservative baseline's, with a bootstrap interval that resamples episodes
within cases (stratified, paired on seeds), in the spirit of rliable (Agarwal et al. 2021).
Policies are passed as picklable specs and built inside each worker by a resolver, so this
module imports neither the baselines nor the agents.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Callable

from svdp_gym.constants import DIRECTION_SIGNS, ENV_ID_OF, ENV_IDS
from svdp_gym.task import references as ref
from svdp_gym.task import trajectories as tr
from svdp_gym.task.trajectories import Trajectory


TRAINING_SEEDS = range(0, 1_000_000)
"""Seeds training may give its environments (and nothing else uses)."""
VALIDATION_SEEDS = range(1_000_000, 2_000_000)
"""Seeds of the validation suite's stochastic episodes."""
TEST_SEEDS = range(2_000_000, 3_000_000)
"""Seeds of the test suite's stochastic episodes."""
SEED_RANGES = {"training": TRAINING_SEEDS, "validation": VALIDATION_SEEDS, "test": TEST_SEEDS}

DEFAULT_EPISODES = 10
"""Episodes (seeds) per stochastic case."""
BOOTSTRAP_RESAMPLES = 2000
BOOTSTRAP_SEED = 0
REFERENCE_POLICY = "conservative"
"""The aggregate is each policy's rms velocity error relative to this policy's."""

METRICS: dict[str, str] = {
    "rms_velocity_error_mm_s": "rms velocity error [mm/s]",
    "rms_position_error_mm": "rms position error [mm]",
    "rms_dwell_position_error_mm": "rms position error at rest [mm]",
    "dwell_duration_s": "time at rest in the window [s]",
    "time_above_limit_s": "time above 25 bar [s]",
    "max_limit_excess_bar": "max excess over 25 bar [bar]",
    "valve_throttled_energy_j": "valve-throttled energy [J]",
    "relief_throttled_energy_j": "relief-throttled energy [J]",
    "hydraulic_energy_j": "pump hydraulic energy [J]",
    "terminated": "terminated (fraction of episodes)",
}
"""Reported per case: the env's ``episode_metrics`` keys (svdp_gym.task.reward) plus ``terminated``."""



@dataclass(frozen=True)
class Condition:
    """Sensor and plant setting of a case; stochastic ones need several seeds."""

    name: str
    sensor_noise: bool
    randomize: bool

    @property
    def stochastic(self) -> bool:
        return self.sensor_noise or self.randomize


CONDITIONS = {c.name: c for c in (Condition("nominal", False, False), Condition("sensor_noise", True, False),
                                  Condition("randomize", False, True), Condition("both", True, True))}
THESIS_CONDITIONS = ("nominal", "sensor_noise", "randomize", "both")
"""Conditions of the thesis trajectories (and of the validation suite's thesis-shaped strokes)."""
OTHER_CONDITIONS = ("nominal", "both")
"""Conditions of the other trajectories (kept short so a test run takes minutes)."""


@dataclass(frozen=True)
class Case:
    """One benchmark case: an env configuration and the seeds its episodes reset with."""

    name: str
    env_id: str
    trajectory: Trajectory
    condition: str
    seeds: tuple[int, ...]
    thesis: bool = False
    """A thesis trajectory (shared by both suites); the others are held out."""

    def __post_init__(self) -> None:
        if self.env_id not in ENV_IDS:
            raise ValueError(f"env_id must be one of {sorted(ENV_IDS)}, got {self.env_id!r}")
        if self.condition not in CONDITIONS:
            raise ValueError(f"condition must be one of {sorted(CONDITIONS)}, got {self.condition!r}")
        if not self.seeds or not all(isinstance(s, int) and s >= 0 for s in self.seeds):
            raise ValueError(f"seeds must be a non-empty tuple of ints >= 0, got {self.seeds!r}")
        if self.trajectory.direction != DIRECTION_SIGNS[ENV_IDS[self.env_id]]:
            raise ValueError(f"case {self.name!r}: trajectory direction {self.trajectory.direction} does not fit {self.env_id}")

    @property
    def direction(self) -> str:
        return ENV_IDS[self.env_id]

    @property
    def env_kwargs(self) -> dict[str, Any]:
        c = CONDITIONS[self.condition]
        return {"trajectory": self.trajectory, "sensor_noise": c.sensor_noise, "randomize": c.randomize}

    @property
    def periods(self) -> int:
        """Control periods of one episode (the env runs to the end of the evaluation window)."""
        t = self.trajectory
        return len(t) if t.direction == 0 else t.evaluation_window[1]


@dataclass(frozen=True)
class Suite:
    name: str
    purpose: str
    cases: tuple[Case, ...]

    def __post_init__(self) -> None:
        names = [c.name for c in self.cases]
        if len(set(names)) != len(names):
            raise ValueError(f"suite {self.name!r} has duplicate case names")

    def episodes(self) -> int:
        return sum(len(c.seeds) for c in self.cases)


# ----------------------------------------------------------------------------- the suites

_V = tr.CRUISE_SPEED_M_S
_SHORT = dict(initial_rest_s=0.5, final_dwell_s=1.0)
_LOW, _HIGH = 0.12, 0.63
"""The validation suite's thesis-shaped strokes: inside the thesis' 100 -> 650 mm, 20 mm from each end."""
_V_THESIS_LIKE = 0.9 * tr.CRUISE_SPEED_M_S


def _thesis(builder: Callable[[], Trajectory], kind: str) -> Trajectory:
    t = builder()
    return dataclasses.replace(t, description={"family": "thesis", "kind": kind, "speed_m_s": tr.CRUISE_SPEED_M_S,
                                               "blend_s": tr.BLEND_TIME_S if kind == "quintic" else 0.0})


def _trajectories(suite: str) -> dict[str, list[tuple[str, Trajectory, bool, tuple[str, ...]]]]:
    """(name, trajectory, is_thesis, conditions) per direction. The thesis trajectories are test cases only;
    validation has its own thesis-shaped strokes, so no validation episode equals a test one."""
    lim_p, lim_n = ref.speed_limit_m_s(1), ref.speed_limit_m_s(-1)
    s = ref.stroke
    if suite == "test":
        out: dict[str, list[tuple[str, Trajectory, bool, tuple[str, ...]]]] = {
            "positive": [("thesis_quintic", _thesis(lambda: tr.quintic(1), "quintic"), True, THESIS_CONDITIONS),
                         ("thesis_ramp", _thesis(lambda: tr.ramp(1), "ramp"), True, THESIS_CONDITIONS),
                         ("slow_partial_0.25x", s(0.30, 0.45, 0.25 * _V, blend_time_s=0.8, **_SHORT), False, OTHER_CONDITIONS),
                         ("half_shifted_0.5x", s(0.45, 0.80, 0.5 * _V, blend_time_s=0.8, **_SHORT), False, OTHER_CONDITIONS),
                         ("fast_limit", s(0.05, 0.80, lim_p, blend_time_s=1.0, **_SHORT), False, OTHER_CONDITIONS)],
            "negative": [("thesis_quintic", _thesis(lambda: tr.quintic(-1), "quintic"), True, THESIS_CONDITIONS),
                         ("thesis_ramp", _thesis(lambda: tr.ramp(-1), "ramp"), True, THESIS_CONDITIONS),
                         ("slow_partial_0.25x", s(0.60, 0.45, 0.25 * _V, blend_time_s=0.8, **_SHORT), False, OTHER_CONDITIONS),
                         ("half_shifted_0.5x", s(0.80, 0.45, 0.5 * _V, blend_time_s=0.8, **_SHORT), False, OTHER_CONDITIONS),
                         ("fast_limit", s(0.80, 0.05, lim_n, blend_time_s=1.0, **_SHORT), False, OTHER_CONDITIONS)],
            "full": [("thesis_quintic", _thesis(lambda: tr.full("quintic"), "quintic"), True, THESIS_CONDITIONS),
                     ("thesis_ramp", _thesis(lambda: tr.full("ramp"), "ramp"), True, THESIS_CONDITIONS),
                     ("sinusoid", ref.sinusoid(0.45, 0.20, 0.15, 1, start="low", **_SHORT), False, OTHER_CONDITIONS),
                     ("multi_segment", ref.multi_segment(0.15, [0.60, 0.35, 0.55], [0.15, 0.20, 0.06], [0.5, 0.5, 1.0],
                                                         blend_time_s=0.5, initial_rest_s=0.5), False, OTHER_CONDITIONS)],
        }
    elif suite == "validation":
        def both_ways(kind: str) -> Trajectory:
            return ref.multi_segment(_LOW, [_HIGH, _LOW], [_V_THESIS_LIKE] * 2, [1.0, 0.5], kind=kind,
                                     blend_time_s=0.8, initial_rest_s=1.0, name=f"both_ways_{kind}")

        out = {
            "positive": [("quintic_0.9x", s(_LOW, _HIGH, _V_THESIS_LIKE, blend_time_s=0.8), False, THESIS_CONDITIONS),
                         ("ramp_0.9x", s(_LOW, _HIGH, _V_THESIS_LIKE, kind="ramp"), False, THESIS_CONDITIONS),
                         ("slow_partial_0.35x", s(0.55, 0.75, 0.35 * _V, blend_time_s=0.6, **_SHORT), False, OTHER_CONDITIONS),
                         ("half_shifted_0.6x", s(0.15, 0.50, 0.6 * _V, blend_time_s=0.6, **_SHORT), False, OTHER_CONDITIONS),
                         ("fast_1.04x", s(0.08, 0.78, 1.04 * _V, blend_time_s=0.6, **_SHORT), False, OTHER_CONDITIONS)],
            "negative": [("quintic_0.9x", s(_HIGH, _LOW, _V_THESIS_LIKE, blend_time_s=0.8), False, THESIS_CONDITIONS),
                         ("ramp_0.9x", s(_HIGH, _LOW, _V_THESIS_LIKE, kind="ramp"), False, THESIS_CONDITIONS),
                         ("slow_partial_0.35x", s(0.30, 0.10, 0.35 * _V, blend_time_s=0.6, **_SHORT), False, OTHER_CONDITIONS),
                         ("half_shifted_0.6x", s(0.75, 0.40, 0.6 * _V, blend_time_s=0.6, **_SHORT), False, OTHER_CONDITIONS),
                         ("fast_1.04x", s(0.78, 0.08, 1.04 * _V, blend_time_s=0.6, **_SHORT), False, OTHER_CONDITIONS)],
            "full": [("quintic_0.9x", both_ways("quintic"), False, THESIS_CONDITIONS),
                     ("ramp_0.9x", both_ways("ramp"), False, THESIS_CONDITIONS),
                     ("sinusoid", ref.sinusoid(0.40, 0.15, 0.20, 1, start="high", **_SHORT), False, OTHER_CONDITIONS),
                     ("multi_segment", ref.multi_segment(0.70, [0.30, 0.55, 0.20], [0.18, 0.08, 0.12], [0.5, 0.5, 1.0],
                                                         blend_time_s=0.6, initial_rest_s=0.5), False, OTHER_CONDITIONS)],
        }
    else:
        raise ValueError(f"suite must be one of {SUITES}, got {suite!r}")
    assert lim_p > 1.04 * _V and lim_n > 1.04 * _V  # every case speed is within the pumps' limit
    return out


SUITES = ("validation", "test")
PURPOSE = {"validation": "checkpoint selection and tuning", "test": "reported figures only: nothing is tuned or selected on it"}


def get_suite(name: str = "test", episodes: int | None = None) -> Suite:
    """The named suite; ``episodes`` seeds per stochastic case (default :data:`DEFAULT_EPISODES`)."""
    if name not in SUITES:
        raise ValueError(f"suite must be one of {SUITES}, got {name!r}")
    n = DEFAULT_EPISODES if episodes is None else episodes
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"episodes must be an integer >= 1, got {episodes!r}")
    first = SEED_RANGES[name].start
    cases = []
    for direction, entries in _trajectories(name).items():
        for traj_name, traj, thesis, conditions in entries:
            for condition in conditions:
                seeds = tuple(range(first, first + n)) if CONDITIONS[condition].stochastic else (first,)
                cases.append(Case(f"{direction}/{traj_name}/{condition}", ENV_ID_OF[direction], traj, condition,
                                  seeds, thesis))
    return Suite(name, PURPOSE[name], tuple(cases))
