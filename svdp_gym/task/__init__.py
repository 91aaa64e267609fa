"""The task wing: what the plant is asked to do and how doing it is scored.

``trajectories`` and ``references`` (the reference motions: the thesis' and drawn ones),
``reward`` (the per-period reward, the cost and the episode metrics), ``sensors`` (section 8.2
noise and the SA2 estimate), ``observation`` (the layout and scales), ``conditions`` (the lab
preset of chapter 8), ``rendering`` and ``wrappers``. It builds on :mod:`svdp_gym.plant` and
knows nothing of the env or the protocol.
"""
