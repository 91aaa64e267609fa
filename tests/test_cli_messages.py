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
