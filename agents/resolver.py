"""The one policy resolver: a spec (a baseline name or a saved agent's path) -> the policy of a direction.

:func:`svdp_gym.protocol.run_suite` builds its policies inside the workers from picklable specs,
so it takes the resolver as the import string :data:`RESOLVER`; everything that runs a suite
on baselines and saved agents passes that constant.
"""
from __future__ import annotations

from typing import Any

import baselines  # imported here, so that the forked suite workers inherit it (scipy takes seconds)
from svdp_gym.constants import ENV_IDS

RESOLVER = "agents.resolver:resolve_policy"
"""Import string of :func:`resolve_policy`, for :func:`svdp_gym.protocol.run_suite`'s workers."""


def resolve_policy(spec: Any, direction: str) -> Any:
    """The policy ``spec`` names for ``direction``, or None where it does not apply.

    A baseline name gives ``baselines.make(name, direction)`` (None for ``blended`` outside
    "full"); anything else is the path of a saved agent, loaded with
    :func:`agents.store.load_agent` if it was trained on ``direction`` (else None).
    """
    if direction not in ENV_IDS.values():
        raise ValueError(f"direction must be one of {sorted(ENV_IDS.values())}, got {direction!r}")
    if isinstance(spec, str) and spec in baselines.available():
        try:
            return baselines.make(spec, direction)
        except ValueError:  # the family has no controller for this direction
            return None
    from .store import load_agent, read_metadata

    meta = read_metadata(spec)
    trained_on = meta.get("direction") or ENV_IDS.get(meta["env_id"])
    if trained_on != direction:
        return None
    policy, _ = load_agent(spec)
    return policy
