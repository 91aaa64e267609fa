"""Training and evaluation on Ray (svdp_app.distributed), on real Ray instances started here.

The runs go through ``train.py`` in a subprocess, as a user runs them: an embedded local
instance (``--ray local --ray-cpus 2``), a two-node ``ray.cluster_utils.Cluster`` on this
machine (``--ray auto``), and a sweep one of whose trial processes is killed mid-training.
Trainings are a few hundred agent steps and the suites a few cases, so that each run takes
well under a minute of its own on two cores.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("ray.tune")

pytestmark = pytest.mark.distributed
import ray  # noqa: E402

from agents.config import ConfigError  # noqa: E402
from agents.resolver import RESOLVER  # noqa: E402
from svdp_app import distributed as dist  # noqa: E402
from svdp_app.distributed.suites import _chunks  # noqa: E402
from svdp_gym import protocol as bm  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CASES = ["--suite-cases", "*/quintic_0.9x/nominal", "*/thesis_quintic/nominal"]
"""One nominal quintic case in each suite: validation's 0.9x stroke, the test suite's thesis stroke."""
SUITE_CASE = {"validation": "positive/quintic_0.9x/nominal", "test": "positive/thesis_quintic/nominal"}
"""One deterministic case per suite and direction: the suites' plumbing without their cost."""
SWEEP = """\
num_samples: 2
seed: 0
scheduler: {grace_period: 400, reduction_factor: 2}
space:
  learning_rate: {loguniform: [1.0e-4, 1.0e-3]}
  batch_size: {choice: [64, 128]}
"""


def _train(args: list[str], log: Path, env: dict | None = None) -> subprocess.Popen:
    """``train.py --algo sac ARGS`` in the background, its output in ``log`` (a pipe could fill and block it)."""
    with open(log, "w") as f:
        return subprocess.Popen([sys.executable, "train.py", "--algo", "sac", *args, *CASES], cwd=ROOT,
                                env={**os.environ, **(env or {})}, stdout=f, stderr=subprocess.STDOUT)


def _stop(proc: subprocess.Popen) -> None:
    """End a driver still running: SIGTERM first, so that it shuts its Ray instance down."""
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def _finish(proc: subprocess.Popen, log: Path, timeout: float = 420) -> None:
    try:
        proc.wait(timeout=timeout)
    finally:
        _stop(proc)
    assert proc.returncode == 0, log.read_text()[-4000:]


def _check_run_folder(run_dir: Path, seed: int, timesteps: int) -> None:
    meta = json.loads((run_dir / "model.json").read_text())
    assert (meta["seed"], meta["n_timesteps"]) == (seed, timesteps)
    assert (run_dir / "seed.txt").read_text().strip() == str(seed)
    assert (run_dir / "evaluation.json").exists() and (run_dir / "config.yaml").exists()
    rows = (run_dir / "evaluations.csv").read_text().splitlines()
    assert rows[0].startswith("timesteps,") and int(rows[-1].split(",")[0]) == timesteps


@pytest.mark.slow
def test_two_seeds_on_local_ray(tmp_path):
    """``--seeds 0,1 --ray local``: two trials of one CPU each, both run folders, both seeds' suite figures."""
    out = tmp_path / "seeds"
    log = tmp_path / "train.log"
    _finish(_train(["--seeds", "0,1", "--ray", "local", "--ray-cpus", "2", "--timesteps", "400", "--out", str(out)],
                   log), log)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["mode"] == "seeds" and summary["ray"] == {"address": "local", "nodes": 1, "cpus": 2}
    assert [(t["name"], t["status"], t["attempts"], t["threads"]) for t in summary["trials"]] == [
        ("seed_0", "finished", 1, 1), ("seed_1", "finished", 1, 1)]
    assert summary["retried"] == [] and summary["failed"] == []
    for seed in (0, 1):
        _check_run_folder(out / f"seed_{seed}", seed, 400)
    for suite in ("validation", "test"):
        assert summary["suites"][suite]["cases"] == [SUITE_CASE[suite]]
        per = summary[suite]["per_trial"]
        assert set(per) == {"seed_0", "seed_1"}
        ratios = [per[name]["ratio"] for name in ("seed_0", "seed_1")]
        over = summary[suite]["over_trials"]["ratio"]
        assert over["n"] == 2 and over["mean"] == pytest.approx(sum(ratios) / 2)
        assert min(ratios) <= over["ci95"][0] <= over["ci95"][1] <= max(ratios)
        # the figures are the suite's own: the report beside the summary holds the same aggregate
        report = json.loads((out / f"benchmark_{suite}" / "benchmark.json").read_text())
        assert report["policies"]["seed_0"]["aggregate"]["rms_velocity_error_ratio_geomean"]["mean"] == ratios[0]
        # one case: the aggregate is the agent's rms velocity error over the conservative baseline's
        case = SUITE_CASE[suite]
        rms = {name: report["policies"][name]["cases"][case]["metrics"]["rms_velocity_error_mm_s"]["mean"]
               for name in ("seed_0", "conservative")}
        assert ratios[0] == pytest.approx(rms["seed_0"] / rms["conservative"], rel=1e-12)
    assert "seed_0" in (out / "summary.md").read_text()


def _wait_for(predicate, timeout: float, proc: subprocess.Popen, log: Path, what: str) -> None:
    t0 = time.time()
    while not predicate():
        if proc.poll() is not None:
            raise AssertionError(f"train.py ended before {what}:\n{log.read_text()[-4000:]}")
        if time.time() - t0 > timeout:
            raise AssertionError(f"no {what} after {timeout} s")
        time.sleep(0.1)


@pytest.mark.slow
def test_sweep_survives_a_killed_trial_worker(tmp_path):
    """A two-sample ASHA sweep; one trial's worker process is SIGKILLed after its first checkpoint.

    Tune restarts that trial from the checkpoint (max_failures), the sweep completes, the summary
    records the retry, the selection uses the validation suite and the test suite runs on the
    selected sample only.
    """
    sweep = tmp_path / "sweep.yaml"
    sweep.write_text(SWEEP)
    out = tmp_path / "sweep"
    log = tmp_path / "train.log"
    proc = _train(["--sweep", str(sweep), "--seeds", "0", "--ray", "local", "--ray-cpus", "2", "--timesteps", "600",
                   "--eval-freq", "200", "--max-failures", "1", "--out", str(out)], log)
    victim = out / "sample_0" / "seed_0"
    try:
        _wait_for(lambda: (victim / "tune_reports.jsonl").exists(), 300, proc, log,
                  "first checkpoint of sample 0")
        pid = json.loads((victim / "attempts.jsonl").read_text().splitlines()[0])["pid"]
        assert Path(f"/proc/{pid}/cmdline").read_bytes().startswith(b"ray::ImplicitFunc")  # Tune's trial actor
        os.kill(pid, signal.SIGKILL)
    except BaseException:
        _stop(proc)
        raise
    _finish(proc, log)
    summary = json.loads((out / "summary.json").read_text())
    trials = {t["name"]: t for t in summary["trials"]}
    assert set(trials) == {"sample_0_seed_0", "sample_1_seed_0"} and summary["failed"] == []
    killed = trials["sample_0_seed_0"]
    assert summary["retried"] == ["sample_0_seed_0"]
    assert killed["attempts"] == 2 and killed["pids"][0] == pid and killed["pids"][1] != pid
    assert killed["resumed_from_timesteps"] == [200]  # the checkpoint of the first periodic evaluation
    assert all(t["status"] in ("finished", "stopped by the scheduler") for t in trials.values())
    if killed["status"] == "finished":  # the resumed run went on from step 200 to the end
        _check_run_folder(out / "sample_0" / "seed_0", 0, 600)
        rows = (out / "sample_0" / "seed_0" / "evaluations.csv").read_text().splitlines()[1:]
        steps = [int(r.split(",")[0]) for r in rows]
        assert steps == [200, 400, 600]
    # two distinct samples from the file's space, each run with its own hyperparameters
    samples = summary["sweep"]["samples"]
    assert len(samples) == 2 and samples[0] != samples[1]
    for j, s in enumerate(samples):
        assert 1e-4 <= s["learning_rate"] <= 1e-3 and s["batch_size"] in (64, 128)
        if trials[f"sample_{j}_seed_0"]["status"] == "finished":
            hp = json.loads((out / f"sample_{j}" / "seed_0" / "model.json").read_text())["hyperparams"]
            assert (hp["learning_rate"], hp["batch_size"]) == (s["learning_rate"], s["batch_size"])
    # selection on the validation suite; the test suite only for the selected sample's seeds
    sel = summary["selection"]
    finished = {n: t for n, t in trials.items() if t["status"] == "finished"}
    val = summary["validation"]["per_trial"]
    assert set(val) == set(finished)
    best = min(val[name]["ratio"] for name in finished)
    assert val[f"sample_{sel['sample']}_seed_0"]["ratio"] == best == sel["validation_ratio_mean_over_seeds"]
    tied = [t["sample"] for t in finished.values() if val[t["name"]]["ratio"] == best]
    assert sel["sample"] == min(tied)  # ties go to the lower sample number
    assert set(summary["test"]["per_trial"]) == {f"sample_{sel['sample']}_seed_0"}
    # each periodic evaluation reported the validation metric ASHA ranks by
    result = (out / "tune" / "sample_1_seed_0" / "result.json").read_text().splitlines()
    assert all(dist.METRIC in json.loads(line) for line in result)


@pytest.mark.slow
def test_trials_spread_over_two_nodes(tmp_path):
    """A head and a worker node (one CPU each) on this machine; ``--ray auto`` runs one trial on each."""
    from ray.cluster_utils import Cluster

    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1, "include_dashboard": False})
    try:
        cluster.add_node(num_cpus=1)
        cluster.wait_for_nodes()
        out = tmp_path / "cluster"
        log = tmp_path / "train.log"
        _finish(_train(["--seeds", "0,1", "--ray", "auto", "--timesteps", "300", "--out", str(out)], log,
                       env={"RAY_ADDRESS": cluster.address}), log)
        nodes = {node.node_id for node in cluster.list_all_nodes()}
    finally:
        cluster.shutdown()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["ray"]["nodes"] == 2 and summary["ray"]["cpus"] == 2
    used = [t["node_ids"] for t in summary["trials"]]
    assert all(len(n) == 1 and n[0] in nodes for n in used)
    assert used[0] != used[1]  # one CPU per node and per trial: the two trials ran side by side on both nodes
    for seed in (0, 1):
        _check_run_folder(out / f"seed_{seed}", seed, 300)
        assert json.loads((out / f"seed_{seed}" / "model.json").read_text())["ray_node_id"] in nodes


@pytest.fixture
def local_ray():
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


@pytest.mark.slow
def test_benchmark_on_ray_matches_the_process_pool(local_ray):
    """The same suite subset through Ray tasks and through the process pool: identical reports."""
    suite = dist.suite_subset("validation", None, ["negative/ramp_0.9x/nominal", "full/ramp_0.9x/nominal",
                                                   "positive/ramp_0.9x/randomize"], 2)
    specs = {"conservative": "conservative", "blended": "blended"}  # blended exists for the full id only
    pooled = bm.run_suite(specs, suite, workers=2, progress=False, resolver=RESOLVER)
    on_ray = dist.run_suite_on_ray(specs, suite, progress=False, chunks_per_cpu=3)
    assert json.dumps(on_ray, sort_keys=True) == json.dumps(pooled, sort_keys=True)
    cases = on_ray["policies"]["blended"]["cases"]
    assert [c for c, e in cases.items() if e["metrics"] is not None] == ["full/ramp_0.9x/nominal"]
    randomized = on_ray["policies"]["conservative"]["cases"]["positive/ramp_0.9x/randomize"]
    assert [e["seed"] for e in randomized["episodes"]] == [1_000_000, 1_000_001]


@pytest.mark.slow
def test_benchmark_command_runs_on_ray(tmp_path, capsys):
    """train.py --benchmark ... --ray: the suite's episodes as Ray tasks, the process pool's report."""
    import train

    cases = ["positive/quintic_0.9x/nominal", "positive/ramp_0.9x/randomize"]
    common = ["--benchmark", "conservative", "high_performance", "--suite", "validation", "--suite-episodes", "2",
              "--suite-cases", *cases, "--no-progress-bar"]
    assert train.main([*common, "--ray", "--out", str(tmp_path / "ray")]) == 0
    assert "on Ray (local)" in capsys.readouterr().out
    assert not ray.is_initialized()  # the embedded instance it started is shut down again
    assert train.main([*common, "--workers", "2", "--out", str(tmp_path / "pool")]) == 0
    on_ray, pooled = (json.loads((tmp_path / d / "benchmark.json").read_text()) for d in ("ray", "pool"))
    assert json.dumps(on_ray, sort_keys=True) == json.dumps(pooled, sort_keys=True)
    assert train.main([*common, "--ray", "--workers", "2", "--out", str(tmp_path / "x")]) == 2
    assert "--workers sets the process pool" in capsys.readouterr().err


def test_chunks_deal_every_episode_once():
    suite = dist.suite_subset("test", "negative", [], 3)
    chunks = _chunks(suite, 4)
    dealt = sorted((c.name, s) for chunk in chunks for c in chunk.cases for s in c.seeds)
    assert dealt == sorted((c.name, s) for c in suite.cases for s in c.seeds)
    assert len(chunks) == 4 and max(ch.episodes() for ch in chunks) - min(ch.episodes() for ch in chunks) <= 1


def test_options_are_checked(tmp_path):
    assert dist.parse_seeds("3,1,2") == [3, 1, 2]
    for bad in ("0,0", "a,1", "", "2000000"):
        with pytest.raises(ConfigError, match="--seeds"):
            dist.parse_seeds(bad)
    with pytest.raises(ConfigError, match="no test-suite case matches"):
        dist.suite_subset("test", "positive", ["full/*"])
    path = tmp_path / "s.yaml"
    for text, message in (("space: {learning_rate: {loguniform: [0, 1.0e-3]}}", "low > 0"),
                          ("space: {not_a_param: {choice: [1]}}", "not a sac hyperparameter"),
                          ("space: {gamma: {normal: [0.9, 0.99]}}", "must be one of"),
                          ("space: {gamma: {uniform: [0.9]}}", "low < high"),
                          ("num_samples: 0\nspace: {gamma: {uniform: [0.9, 0.99]}}", "num_samples"),
                          ("searcher: x\nspace: {gamma: {uniform: [0.9, 0.99]}}", "a mapping with 'space'")):
        path.write_text(text)
        with pytest.raises(ConfigError, match=message):
            dist.load_sweep(path, "sac")
    path.write_text(SWEEP)
    sweep = dist.load_sweep(path, "sac")
    assert sweep.samples() == sweep.samples()  # drawn from the file's seed
    assert len({json.dumps(s, sort_keys=True) for s in sweep.samples()}) == 2


def test_ray_training_gets_every_training_option(monkeypatch):
    """train.py --seeds ... --ray: the distributed run's configuration is the single run's, so that
    --hyperparams (once dropped on this path) and the other training options reach the trials."""
    import svdp_app.distributed
    from svdp_app.cli import main

    calls = []

    def record(config, options, out=None, **kwargs):
        calls.append((config, options, kwargs))
        return {"failed": []}

    monkeypatch.setattr(svdp_app.distributed, "run_distributed", record)
    assert main(["--seeds", "1,2", "--ray", "auto", "--hyperparams", "learning_rate=0.0001", "batch_size=64",
                 "--timesteps", "500", "--n-envs", "2", "--eval-freq", "100", "--env-kwargs", "sensor_noise=true",
                 "--suite-episodes", "2", "--episodes", "3"]) == 0
    (config, options, kwargs), = calls
    assert config.hyperparams["learning_rate"] == 0.0001 and config.hyperparams["batch_size"] == 64
    assert (config.seed, config.n_timesteps, config.n_envs, config.eval_freq) == (1, 500, 2, 100)
    assert config.env_kwargs["sensor_noise"] is True
    assert (options.seeds, options.address, options.suite_episodes) == ((1, 2), "auto", 2)
    assert kwargs == {"episodes": 3, "eval_seed": 0}


def test_cli_refuses_ray_with_evaluate(capsys):
    from svdp_app.cli import main

    assert main(["--evaluate", "conservative", "--ray"]) == 2
    assert "--ray" in capsys.readouterr().err


@pytest.mark.slow
def test_single_machine_workflow_does_not_import_ray():
    """The env, train.py's modules and svdp_app.distributed itself load without Ray (installed here)."""
    code = ("import sys, gymnasium as gym, svdp_gym, svdp_app.cli, agents.training, svdp_app.suite_run, svdp_app.distributed; "
            "gym.make('svdp_gym/SvDP-Positive-v0').reset(seed=0); print(sorted(m for m in sys.modules if m == 'ray' "
            "or m.startswith('ray.')))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"
