"""svdp-gym: the SvDP hydraulic actuator of the thesis as a Gymnasium environment.

Importing the package registers ``svdp_gym/SvDP-Positive-v0``, ``svdp_gym/SvDP-Negative-v0``
and ``svdp_gym/SvDP-Full-v0``; ``gymnasium.make_vec(id, num_envs=N)`` gives the batched
``svdp_gym.vector.SvdpVectorEnv`` of that id (``vectorization_mode="sync"`` a
``SyncVectorEnv`` over the single env). ``svdp_gym/ValveCylinder-Positive-v0`` (and
``-Negative-v0``, ``-Full-v0``) are the same task on the valve-cylinder reference plant
(``svdp_gym.valve_cylinder_env``).
"""
from gymnasium.envs.registration import register, registry

from svdp_gym.constants import ENV_IDS, VALVE_CYLINDER_ENV_IDS

__version__ = "0.1.0"

for _env_id, _direction in ENV_IDS.items():
    if _env_id not in registry:
        register(id=_env_id, entry_point="svdp_gym.env:SvdpEnv", vector_entry_point="svdp_gym.vector:SvdpVectorEnv",
                 kwargs={"direction": _direction})
for _env_id, _direction in VALVE_CYLINDER_ENV_IDS.items():
    if _env_id not in registry:
        register(id=_env_id, entry_point="svdp_gym.valve_cylinder_env:ValveCylinderEnv", kwargs={"direction": _direction})
