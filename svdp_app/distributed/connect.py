"""The Ray connection of a distributed run and the thread limits of its processes.

Ray is imported inside the functions only: the env and the single-machine workflow never load it.
"""
from __future__ import annotations

import importlib
import os
import sys

from agents.config import ConfigError

LOCAL = "local"
"""``--ray`` address that starts an embedded Ray instance in this process."""


def require_tune() -> None:
    """ConfigError where Ray Tune is not installed (the ``distributed`` extra)."""
    try:
        importlib.import_module("ray.tune")
    except ImportError:
        raise ConfigError("--seeds, --sweep and --ray need Ray Tune: pip install 'svdp-gym[distributed]'") from None


def connect(address: str = LOCAL, num_cpus: int | None = None) -> bool:
    """Connect this process to Ray; True when it started an embedded instance (``local``).

    ``local`` starts one with ``num_cpus`` CPUs (default: all); ``auto`` joins the cluster of this
    machine (``ray start`` or ``RAY_ADDRESS``); ``ray://host:port`` (Ray Client) or a GCS
    ``host:port`` joins that cluster. Already connected: nothing happens.
    """
    import ray

    if not isinstance(address, str) or not address:
        raise ConfigError(f"--ray address must be 'local', 'auto', 'ray://host:port' or 'host:port', got {address!r}")
    if num_cpus is not None and (isinstance(num_cpus, bool) or not isinstance(num_cpus, int) or num_cpus < 1):
        raise ConfigError(f"--ray-cpus must be an integer >= 1, got {num_cpus!r}")
    if ray.is_initialized():
        return False
    if address == LOCAL:
        ray.init(address="local", num_cpus=num_cpus, include_dashboard=False)  # a new cluster, never one found on this machine
        return True
    if num_cpus is not None:
        raise ConfigError("--ray-cpus applies to --ray local only (a cluster has the CPUs its nodes started with)")
    try:
        ray.init(address=address)
    except (ConnectionError, RuntimeError, ValueError) as exc:
        raise ConfigError(f"cannot connect to the Ray cluster at {address!r}: {exc}") from None
    return False


def limit_threads(cpus: int, load: bool = True) -> int:
    """Keep torch, numba and OpenMP to ``cpus`` threads in this process (and the ones it starts);
    the torch thread count. ``load=False`` leaves torch and numba unloaded if they are: the
    environment variables then set their thread counts when something imports them."""
    n = max(1, int(cpus))
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
        os.environ[var] = str(n)
    if load or "numba" in sys.modules:
        import numba

        numba.set_num_threads(min(n, numba.config.NUMBA_NUM_THREADS))
    if load or "torch" in sys.modules:
        import torch

        torch.set_num_threads(n)
        return torch.get_num_threads()
    return n
