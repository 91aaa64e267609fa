"""Plain-data form of the frozen configuration dataclasses.

Every env kwarg that takes a configuration object (``params``, ``reward``, ``sensor_noise``,
``randomize``) also takes a plain dict, so that YAML files, RLlib's ``env_config`` and
command lines can configure the env. :func:`asdict` gives the dict form of a config (tuples as
lists, so it is YAML- and JSON-friendly) and :func:`from_plain` builds the config back from it:
``from_plain(Cls, asdict(config)) == config``.
"""
from __future__ import annotations

import dataclasses
import typing
from typing import Any, Mapping, TypeVar

import numpy as np

T = TypeVar("T")


def asdict(config: Any) -> dict[str, Any]:
    """Plain dict of a config dataclass: numbers, strings, bools and lists only."""
    if not dataclasses.is_dataclass(config) or isinstance(config, type):
        raise TypeError(f"config must be a dataclass instance, got {type(config).__name__}")
    return {f.name: _plain(getattr(config, f.name)) for f in dataclasses.fields(config) if f.init}


def from_plain(cls: type[T], value: Any, name: str = "config") -> T:
    """``value`` as an instance of the dataclass ``cls``: an instance passes through, a Mapping is
    validated (unknown keys are named with the accepted ones) and converted (lists to tuples,
    numpy scalars to Python numbers); the dataclass' own checks then validate the values."""
    if isinstance(value, cls):
        return value
    if not isinstance(value, Mapping):
        raise TypeError(f"{name} must be a {cls.__name__} or a dict of its fields, got {type(value).__name__}")
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(str(k) for k in value if k not in fields)
    if unknown:
        raise ValueError(f"{name} has unknown keys {unknown}; accepted keys: {sorted(fields)}")
    hints = typing.get_type_hints(cls)
    kwargs = {key: _from_plain_value(f"{name}[{key!r}]", hints.get(key), item) for key, item in value.items()}
    return cls(**kwargs)


def _plain(value: Any) -> Any:
    if isinstance(value, (tuple, list)):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def _from_plain_value(name: str, hint: Any, value: Any) -> Any:
    if isinstance(value, np.generic):
        value = value.item()
    if typing.get_origin(hint) is tuple and isinstance(value, (list, tuple)):
        args = typing.get_args(hint)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_from_plain_value(name, args[0], v) for v in value)
        if len(value) != len(args):
            raise ValueError(f"{name} must have {len(args)} entries, got {len(value)}")
        return tuple(_from_plain_value(name, a, v) for a, v in zip(args, value))
    if hint is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value
