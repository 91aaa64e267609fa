"""The env's keyword arguments, checked and turned into the objects the env composes.

Every refusal names the argument and what it accepts, and happens before the env builds
anything, so a refused construction leaves nothing half made. Plain dicts stand for the
frozen configuration objects (``svdp_gym.plain``). The lab preset (``conditions="lab"``,
``svdp_gym.task.conditions``) composes with the user's arguments: its loaded servo goes on
top of ``params`` (and, in the env's reset, of every randomised draw); an explicit
``sensor_noise`` replaces its sensor.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from svdp_gym.constants import DIRECTION_SIGNS
from svdp_gym.plain import from_plain
from svdp_gym.plant.parameters import RandomizationRanges, SvdpParameters, check_randomization, check_table_coverage
from svdp_gym.plant.tables import load_tables
from svdp_gym.task.conditions import LAB, LabConditions
from svdp_gym.task.reward import RewardConfig
from svdp_gym.task.sensors import SensorConfig
from svdp_gym.task.trajectories import KINDS, STARTS, Trajectory, make_trajectory

RANDOM_TRAJECTORY = "random"
"""``trajectory="random"``: a new reference drawn at every reset (``svdp_gym.task.references``)."""
TRAJECTORY_NAMES = (*KINDS, RANDOM_TRAJECTORY)
"""The names ``trajectory=`` accepts (besides a Trajectory, a dict of arrays or ``(fn, duration_s)``)."""
CONDITION_PRESETS: dict[str, LabConditions] = {"lab": LAB}
"""Presets of ``conditions=`` (``svdp_gym.task.conditions``)."""
RENDER_MODES = ("rgb_array", "human")
KWARGS = ("trajectory", "start", "sensor_noise", "randomize", "action_repeat", "params", "reward", "substeps",
          "render_mode", "conditions")
"""The keyword arguments a user passes (``direction`` is set by the env id)."""


@dataclass(frozen=True)
class EnvArguments:
    """The checked arguments of one env (configuration objects, never plain dicts).

    trajectory: the first episode's reference (with ``random_reference`` the thesis trajectory
    of the direction, until the first reset draws one). params: the base parameters, the
    preset's choices included. conditions: the preset, or None.
    """

    direction: str
    trajectory: Trajectory
    random_reference: bool
    params: SvdpParameters
    reward: RewardConfig
    sensor: SensorConfig
    randomization: RandomizationRanges | None
    conditions: LabConditions | None
    action_repeat: int
    render_mode: str | None


def unexpected_keywords(owner: str, unknown: dict[str, Any], accepted: tuple[str, ...]) -> str:
    """Python's message for unknown keywords, with the accepted ones named."""
    names = ", ".join(repr(name) for name in sorted(unknown))
    noun = "argument" if len(unknown) == 1 else "arguments"
    return f"{owner} got an unexpected keyword {noun} {names}; it takes {list(accepted)}"


def check_arguments(direction: str = "positive", trajectory: Any = "quintic", start: str | None = None,
                    sensor_noise: Any = None, randomize: Any = False, action_repeat: Any = 1, params: Any = None,
                    reward: Any = None, render_mode: str | None = None, conditions: str | None = None,
                    **unknown: Any) -> EnvArguments:
    """The env's keyword arguments (``substeps`` aside, the plant checks it) as :class:`EnvArguments`.

    Raises ValueError / TypeError naming the argument and what it accepts. An unknown keyword
    raises Python's TypeError, in Python's words, which libraries rely on: TorchRL's ``GymEnv``
    offers ``frameskip`` and drops it on "unexpected keyword argument 'frameskip'".
    """
    if unknown:
        raise TypeError(unexpected_keywords("SvdpEnv", unknown, KWARGS))
    if conditions is not None and (not isinstance(conditions, str) or conditions not in CONDITION_PRESETS):
        raise ValueError(f"conditions must be None or one of {sorted(CONDITION_PRESETS)}, got {conditions!r}")
    preset = None if conditions is None else CONDITION_PRESETS[conditions]
    if not isinstance(direction, str) or direction not in DIRECTION_SIGNS:
        raise ValueError(f"direction must be one of {sorted(DIRECTION_SIGNS)}, got {direction!r}")
    if isinstance(action_repeat, bool) or not isinstance(action_repeat, (int, np.integer)) or not 1 <= action_repeat <= 1000:
        raise ValueError(f"action_repeat must be an integer in [1, 1000], got {action_repeat!r}")
    if render_mode is not None and render_mode not in RENDER_MODES:
        raise ValueError(f"render_mode must be None or one of {list(RENDER_MODES)}, got {render_mode!r}")
    if isinstance(trajectory, str) and trajectory not in TRAJECTORY_NAMES:
        raise ValueError(f"trajectory must be one of {TRAJECTORY_NAMES}, a Trajectory, (fn, duration_s) or a "
                         f"dict of arrays; got {trajectory!r}")
    base_params = SvdpParameters() if params is None else from_plain(SvdpParameters, params, "params")
    if preset is not None:
        base_params = preset.params(base_params)
    check_table_coverage(base_params, load_tables())
    reward_config = RewardConfig() if reward is None else from_plain(RewardConfig, reward, "reward")
    if sensor_noise is None:
        sensor_noise = False if preset is None else preset.sensor_config()
    if isinstance(sensor_noise, (bool, np.bool_)):
        sensor_config = SensorConfig() if sensor_noise else SensorConfig.ideal()
    elif isinstance(sensor_noise, (SensorConfig, Mapping)):
        sensor_config = from_plain(SensorConfig, sensor_noise, "sensor_noise")
    else:
        raise TypeError(f"sensor_noise must be True, False, None, a SensorConfig or a dict of its fields, "
                        f"got {type(sensor_noise).__name__} {sensor_noise!r}")
    if isinstance(randomize, (bool, np.bool_)):
        randomization = RandomizationRanges() if randomize else None
    elif isinstance(randomize, (RandomizationRanges, Mapping)):
        randomization = from_plain(RandomizationRanges, randomize, "randomize")
    else:
        raise TypeError(f"randomize must be True, False, a RandomizationRanges or a dict of its fields, "
                        f"got {type(randomize).__name__} {randomize!r}")
    if randomization is not None:
        check_randomization(base_params, randomization)
    random_reference = isinstance(trajectory, str) and trajectory == RANDOM_TRAJECTORY
    if random_reference:
        if start is not None:
            raise ValueError(f"start must be None with trajectory={RANDOM_TRAJECTORY!r} (the draw picks it), got {start!r}")
        trajectory = "quintic"
    if start is not None and start not in STARTS:
        raise ValueError(f"start must be None or one of {STARTS}, got {start!r}")
    try:
        first = make_trajectory(trajectory, DIRECTION_SIGNS[direction], start, stroke_m=base_params.stroke_m)
    except (TypeError, ValueError) as exc:
        if isinstance(trajectory, str):  # the message is about start or the stroke, and says so
            raise
        raise type(exc)(f"trajectory: {exc}") from None
    return EnvArguments(direction, first, random_reference, base_params, reward_config, sensor_config, randomization,
                        preset, int(action_repeat), render_mode)
