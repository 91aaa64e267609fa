"""The protocol wing: held-out validation and test suites, the runner and the report.

``suites`` (seed ranges, conditions, the cases of each suite), ``runner`` (:func:`run_suite`: every
(policy, case, seed) episode in a process pool), ``report`` (bootstrap statistics, the aggregate,
JSON / Markdown / plot) and ``rollout`` (one episode of a policy, the single-run evaluation).
It names no package above svdp_gym: policies reach it as specs and a resolver.
"""
from svdp_gym.protocol.suites import (  # noqa: F401
    TRAINING_SEEDS, VALIDATION_SEEDS, TEST_SEEDS, SEED_RANGES, DEFAULT_EPISODES,
    BOOTSTRAP_RESAMPLES, BOOTSTRAP_SEED, REFERENCE_POLICY, METRICS, ENV_ID_OF, Condition,
    CONDITIONS, THESIS_CONDITIONS, OTHER_CONDITIONS, Case, Suite, SUITES, PURPOSE, get_suite,
)
from svdp_gym.protocol.report import (  # noqa: F401
    bootstrap_ci, summarize, ratio_geomean, format_stat, build_report, write_json, reduction, markdown,
    write_markdown, plot_report, write_report,
)
from svdp_gym.protocol.runner import (  # noqa: F401
    load_resolver, spec_name, named_specs, run_suite, evaluate_policy,
)
