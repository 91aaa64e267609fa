"""Training and evaluation on Ray: seeds and sweeps as Ray Tune trials, suite episodes as Ray tasks.

    python train.py --seeds 0,1,2 --ray                  # embedded local Ray instance (same as --ray local)
    python train.py --seeds 0,1,2 --ray auto             # an existing cluster (ray start --head ...)
    python train.py --sweep sweep.yaml --seeds 0,1 --ray auto

Every (hyperparameter sample, seed) pair is one Tune trial (``tune.with_resources``,
``--cpus-per-trial`` CPUs, torch / numba / OpenMP limited to them). A trial trains with the
building blocks of :mod:`agents.training` into its usual run folder (``OUT/seed_<k>/`` or, for a
sweep, ``OUT/sample_<j>/seed_<k>/``) and, after each periodic evaluation
(:class:`agents.periodic_evaluation.PeriodicEvaluation`), reports to Tune with a checkpoint (model, replay
buffer, evaluation log); in a sweep the report carries the validation-suite metric that ASHA
compares. A trial whose worker dies is restarted from its last checkpoint
(``FailureConfig(max_failures=...)``); each start is logged in the run folder's ``attempts.jsonl``,
each report Tune has taken (with its checkpoint) in ``tune_reports.jsonl``.

Afterwards the driver runs the suites (:mod:`svdp_gym.protocol`) restricted to the
trained direction (and ``--suite-cases``) on Ray: the validation suite on every finished trial,
the test suite on every seed (a sweep: on the seeds of the sample selected on the validation
suite only) and writes ``OUT/summary.json`` / ``summary.md`` and the suites' reports
(``OUT/benchmark_validation/``, ``OUT/benchmark_test/``).

The run folders must be on a filesystem every node sees (the trials write there, the driver
reads there, and Tune keeps its checkpoints in ``OUT/tune``). See docs/distributed.md.

By concern: :mod:`.connect` (the Ray connection, thread limits), :mod:`.suites` (a suite's
episodes as Ray tasks), :mod:`.sweeps` (sweep files, seed lists), :mod:`.trials` (one trial),
:mod:`.selection` (a sweep's sample), :mod:`.summary` (the figures and table), :mod:`.driver`
(the run). Ray is imported inside the functions only: the env and the single-machine workflow
never load it.
"""
from .connect import LOCAL, connect, limit_threads, require_tune
from .driver import Options, run_distributed
from .selection import select_sample
from .summary import suite_figures, summary_markdown
from .suites import Episodes, combine, episodes_of, run_suite_on_ray, suite_subset
from .sweeps import METRIC, Sweep, load_sweep, parse_seeds
from .trials import Plan, read_attempts, train_trial

__all__ = ["Episodes", "LOCAL", "METRIC", "Options", "Plan", "Sweep", "combine", "connect", "episodes_of",
           "limit_threads", "load_sweep", "parse_seeds", "read_attempts", "require_tune", "run_distributed",
           "run_suite_on_ray", "select_sample", "suite_figures", "suite_subset", "summary_markdown", "train_trial"]

