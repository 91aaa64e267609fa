"""The batched suite runner, the own-policy API and Ctrl-C on the pool (svdp_gym.protocol)."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from agents.resolver import RESOLVER
from svdp_gym import protocol as bm
from svdp_gym.task import references as ref


def _tiny_suite(seeds=(2_000_000, 2_000_001, 2_000_002)) -> bm.Suite:
    traj = ref.stroke(0.30, 0.38, 0.1, kind="quintic", blend_time_s=0.3, initial_rest_s=0.1, final_dwell_s=0.2)
    both = bm.Case("positive/tiny/both", "svdp_gym/SvDP-Positive-v0", traj, "both", tuple(seeds))
    nominal = bm.Case("positive/tiny/nominal", "svdp_gym/SvDP-Positive-v0", traj, "nominal", (2_000_000,))
    return bm.Suite("tiny", "test", (both, nominal))


@pytest.mark.slow
def test_a_batched_run_gives_the_pool_runners_report():
    pool = bm.run_suite(["conservative", "high_performance"], _tiny_suite(), workers=2, progress=False,
                        resolver=RESOLVER)
    batched = bm.run_suite(["conservative", "high_performance"], _tiny_suite(), workers=1, progress=False,
                           resolver=RESOLVER, batched=True)
    assert batched == pool
    rms = [e["rms_velocity_error_mm_s"] for e in batched["policies"]["high_performance"]["cases"]["positive/tiny/both"]["episodes"]]
    assert len(set(rms)) == 3


@pytest.mark.slow
def test_own_policy_objects_and_callables_in_process_and_in_fork_workers():
    import baselines

    mine = baselines.make("conservative", "positive")
    report = bm.evaluate_policy(mine, _tiny_suite(), env_id="svdp_gym/SvDP-Positive-v0", name="mine",
                                others={"conservative": baselines.make("conservative", "positive")})
    ratio = report["policies"]["mine"]["aggregate"]["rms_velocity_error_ratio_geomean"]
    assert ratio["mean"] == pytest.approx(1.0)
    still = np.array([0.0, -1.0], dtype=np.float32)
    by_fn = bm.run_suite({"still": lambda obs: still}, _tiny_suite(), workers=2, progress=False, resolver=None)
    by_fn_batched = bm.evaluate_policy(lambda obs: still, _tiny_suite(), name="still")
    assert by_fn["policies"]["still"]["cases"] == by_fn_batched["policies"]["still"]["cases"]
    assert by_fn["policies"]["still"]["cases"]["positive/tiny/nominal"]["metrics"]["rms_velocity_error_mm_s"]["mean"] > 10


def test_own_policy_api_refuses_bad_input():
    with pytest.raises(TypeError, match="callable"):
        bm.evaluate_policy(42, _tiny_suite())
    with pytest.raises(ValueError, match="env_id"):
        bm.evaluate_policy(lambda obs: obs[:2], _tiny_suite(), env_id="SvDP-Sideways-v0")
    with pytest.raises(ValueError, match="cases"):
        bm.evaluate_policy(lambda obs: obs[:2], _tiny_suite(), cases=["negative/*"])
    with pytest.raises(TypeError, match="batched"):
        bm.run_suite({"p": lambda obs: obs[:2]}, _tiny_suite(), resolver=None, batched="yes")


@pytest.mark.slow
def test_a_batched_run_in_a_fresh_process_gives_the_pool_runners_figures():
    code = textwrap.dedent("""
        import dataclasses, json, sys
        from agents.resolver import RESOLVER
        from svdp_gym import protocol as bm
        suite = bm.get_suite("validation", 1)
        case = next(c for c in suite.cases if c.condition == "nominal")  # 5.8 s: the runs part after 1.2 s
        r = bm.run_suite(["conservative"], dataclasses.replace(suite, cases=(case,)), workers=1, progress=False,
                         resolver=RESOLVER, batched=sys.argv[1] == "1")
        print(json.dumps(r["policies"]["conservative"]["cases"][case.name]["episodes"]))
    """)
    out = [subprocess.run([sys.executable, "-c", code, flag], capture_output=True, text=True, check=True).stdout
           for flag in ("1", "0")]
    assert out[0] == out[1]


@pytest.mark.slow
def test_ctrl_c_stops_the_pool_and_its_workers():
    code = textwrap.dedent("""
        import os, signal, sys
        # a terminal's Python: a shell runs background jobs with SIGINT ignored, and children inherit it
        signal.signal(signal.SIGINT, signal.default_int_handler)
        from svdp_app.cli import main
        sys.exit(main(["--benchmark", "conservative", "high_performance", "--suite", "validation",
                       "--workers", "2", "--out", sys.argv[1], "--no-progress-bar"]))
    """)
    proc = subprocess.Popen([sys.executable, "-c", code, "unused_out"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    line = proc.stdout.readline()  # the suite's headline: the pool starts right after it
    assert "validation suite" in line
    time.sleep(8)
    children = subprocess.run(["pgrep", "-P", str(proc.pid)], capture_output=True, text=True).stdout.split()
    assert children, "the pool's workers should be running"
    os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C in a terminal does: the whole process group
    try:
        rc = proc.wait(timeout=60)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        raise
    assert rc == 130
    time.sleep(1)
    alive = [pid for pid in children if os.path.exists(f"/proc/{pid}")
             and "Z" not in open(f"/proc/{pid}/stat").read().split()[2]]
    assert not alive


@pytest.mark.slow
def test_a_batched_run_of_a_saved_agent_gives_the_pool_runners_report():
    from agents.store import shipped_agents

    agent = next(str(p) for p in shipped_agents() if "ppo_residual" in p.name and p.suffix == ".zip")
    traj = ref.stroke(0.45, 0.37, 0.1, kind="quintic", blend_time_s=0.3, initial_rest_s=0.1, final_dwell_s=0.2)
    case = bm.Case("negative/tiny/both", "svdp_gym/SvDP-Negative-v0", traj, "both", (2_000_000, 2_000_001))
    suite = bm.Suite("tiny", "test", (case,))
    pool = bm.run_suite({"agent": agent}, suite, workers=1, progress=False, resolver=RESOLVER)
    batched = bm.run_suite({"agent": agent}, suite, workers=1, progress=False, resolver=RESOLVER, batched=True)
    assert batched == pool
