"""Which suites a distributed run evaluates on after its trials (no Ray needed): a small run gets
the validation sample and a thin test suite, and its summary says so."""
from __future__ import annotations

import dataclasses

from agents.run_config import resolve_config
from agents.validation_sample import validation_sample
from svdp_app.distributed.suites import SMALL_RUN_STEPS, evaluation_suites
from svdp_app.distributed.summary import summary_markdown

POS = "svdp_gym/SvDP-Positive-v0"


def test_a_small_run_evaluates_on_the_validation_sample_and_a_thin_test_suite():
    config = resolve_config("sac", POS, n_timesteps=400)
    validation, test, note = evaluation_suites(config)
    assert [c.name for c in validation.cases] == [c.name for c in validation_sample(config).cases]
    assert validation.name == "validation" and test.name == "test"
    assert {c.direction for c in test.cases} == {"positive"} and max(len(c.seeds) for c in test.cases) == 1
    assert len(test.cases) == 14 and test.episodes() == 14  # every positive test case, one episode each
    assert note.startswith("a small run (400 < 10000 agent steps)") and "--suite-episodes 10" in note
    assert "3 of 14 cases, 3 of 95 episodes" in note and "14 of 95 per policy" in note


def test_a_full_budget_or_an_explicit_subset_keeps_the_named_suites():
    config = resolve_config("sac", POS, n_timesteps=400)
    big = dataclasses.replace(config, n_timesteps=SMALL_RUN_STEPS)
    validation, test, note = evaluation_suites(big)
    assert note is None and validation.episodes() == 95 and test.episodes() == 95
    for patterns, episodes in (((), 10), (("*/quintic_0.9x/nominal", "*/thesis_quintic/nominal"), None)):
        validation, test, note = evaluation_suites(config, patterns, episodes)
        assert note is None
    assert [c.name for c in validation.cases] == ["positive/quintic_0.9x/nominal"]


def test_summary_names_the_small_run_scope():
    summary = {"algo": "sac", "env_id": POS, "n_timesteps": 400, "mode": "seeds", "cpus_per_trial": 1,
               "max_failures": 2, "ray": {"address": "local", "nodes": 1, "cpus": 2}, "trials": [], "retried": [],
               "suite_scope": "a small run (400 < 10000 agent steps): ..."}
    text = summary_markdown(summary)
    assert "Suites: a small run (400 < 10000 agent steps)" in text
    assert "Suites:" not in summary_markdown({**summary, "suite_scope": None})
