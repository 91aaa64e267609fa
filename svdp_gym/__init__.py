"""svdp-gym: the SvDP hydraulic actuator of the thesis as a Gymnasium environment.

Importing the package registers ``svdp_gym/SvDP-Positive-v0``, ``svdp_gym/SvDP-Negative-v0``
and ``svdp_gym/SvDP-Full-v0``.
"""
from gymnasium.envs.registration import register, registry

__version__ = "0.1.0"

ENV_IDS = {
    "svdp_gym/SvDP-Positive-v0": "positive",
    "svdp_gym/SvDP-Negative-v0": "negative",
    "svdp_gym/SvDP-Full-v0": "full",
}

for _env_id, _direction in ENV_IDS.items():
    if _env_id not in registry:
        register(id=_env_id, entry_point="svdp_gym.env:SvdpEnv", kwargs={"direction": _direction})
