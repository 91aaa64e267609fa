"""svdp-gym: the SvDP hydraulic actuator of the thesis as a Gymnasium environment.

Importing the package registers ``svdp_gym/SvDP-Positive-v0``, ``svdp_gym/SvDP-Negative-v0``
and ``svdp_gym/SvDP-Full-v0``.
"""
from gymnasium.envs.registration import register, registry

from svdp_gym.constants import ENV_IDS

__version__ = "0.1.0"

for _env_id, _direction in ENV_IDS.items():
    if _env_id not in registry:
        register(id=_env_id, entry_point="svdp_gym.env:SvdpEnv", kwargs={"direction": _direction})
