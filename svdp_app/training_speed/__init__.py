"""The pieces of ``benchmarks/training_speed.py``: wall time to reach the conservative baseline's
validation aggregate, per training set-up (see that script's docstring).

:mod:`.setups` (the set-ups, read from the hyperparameter files and the shipped agents),
:mod:`.measure` (one set-up trained to the stopping criterion, the plan every set-up's process
shares), :mod:`.overhead` (the vector envs' cost per agent step, the batched env's own rate) and
:mod:`.report` (the machine's state, the tables).
"""
