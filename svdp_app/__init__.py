"""The application layer: the command line of ``train.py`` and the programs built on the library.

- :mod:`svdp_app.cli`: ``train.py``'s command line, parsed once; it calls typed functions only.
- :mod:`svdp_app.suite_run`: ``--benchmark``, the suites of :mod:`svdp_gym.protocol` on
  baselines and saved agents (``python -m svdp_app.suite_run``).
- :mod:`svdp_app.variant_episodes`: ``--evaluate``, one policy's seeded episodes on one variant.
- :mod:`svdp_app.compare`: ``--compare``, the report of the baselines and the shipped agents.
- :mod:`svdp_app.distributed`: seeds and sweeps as Ray Tune trials, suite episodes as Ray tasks.
- :mod:`svdp_app.ship` and :mod:`svdp_app.targets`: ship the validation-selected seed of a run,
  check the agents' targets on a report (``python -m svdp_app.ship``, ``python -m svdp_app.targets``).

The library below it is :mod:`agents` (training, the residual wrapper, the store, the
resolver), :mod:`baselines` and :mod:`svdp_gym`; none of them imports this package.
"""
