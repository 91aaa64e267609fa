"""N SvDP envs in arrays, stepped in one numba call: :class:`SvdpVectorEnv` (docs/vector.md).

``gymnasium.make_vec(id, num_envs=N)`` returns it for every svdp_gym id; the
stable-baselines3 adapter is :class:`svdp_gym.vector.sb3.SvdpSB3VecEnv` (imported on its own:
it needs the optional stable-baselines3 extra).
"""
from svdp_gym.vector.env import SvdpVectorEnv

__all__ = ["SvdpVectorEnv"]
