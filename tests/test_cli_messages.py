"""train.py's messages: one option named per refusal, a help text on every option."""
from __future__ import annotations

import pytest

from svdp_app.cli import main, parser


@pytest.mark.parametrize("option", ["--timesteps", "--n-envs", "--eval-freq"])
def test_a_bad_count_names_its_own_option(capsys, option):
    assert main([option, "0", "--out", "unused"]) == 2
    err = capsys.readouterr().err
    assert f"{option} must be an integer >= 1, got 0" in err
    others = {"--timesteps", "--n-envs", "--eval-freq"} - {option}
    assert not any(o in err for o in others)


def test_every_option_has_a_help_text_and_benchmark_names_the_baselines():
    p = parser()
    missing = [a.option_strings for a in p._actions if a.option_strings and not a.help]
    assert missing == []
    benchmark = next(a for a in p._actions if "--benchmark" in a.option_strings)
    assert all(name in benchmark.help for name in ("conservative", "high_performance", "blended"))


def test_options_are_grouped_by_mode_and_seeds_has_one_meaning():
    """--help lists the options under their mode; --seeds is the training seeds only."""
    groups = {g.title.split(" ")[0]: {s for a in g._group_actions for s in a.option_strings}
              for g in parser()._action_groups}
    assert {"--timesteps", "--seed", "--algo"} <= groups["training"]
    assert {"--benchmark", "--suite-episodes", "--suite-cases"} <= groups["benchmark"]
    assert {"--compare", "--agent", "--plot-dir"} <= groups["compare"]
    assert {"--seeds", "--ray", "--sweep"} <= groups["ray"]
    assert {"--out", "--tensorboard", "--no-progress-bar", "--verbose"} <= groups["output"]
    assert groups["options"] == {"-h", "--help"}  # every other option sits in a mode's group
    seeds = next(a for a in parser()._actions if "--seeds" in a.option_strings)
    assert "training seeds" in seeds.help and "episodes" not in seeds.metavar


@pytest.mark.parametrize("mode", [["--benchmark", "conservative"], ["--compare"], ["--evaluate", "conservative"]])
def test_seeds_outside_training_points_to_suite_episodes(capsys, mode):
    assert main([*mode, "--seeds", "3", "--out", "unused"]) == 2
    err = capsys.readouterr().err
    assert f"not with {mode[0]}" in err and "--suite-episodes N" in err and len(err.strip().splitlines()) == 1
