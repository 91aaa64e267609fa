#!/usr/bin/env bash
# RLlib check: RLlib pins its own Gymnasium, so it gets a venv of its own (ray[rllib] beside
# svdp-gym, torch as in .ci/run), where the env tests and an RLlib PPO iteration run.
# Usage: bash .ci/rllib.sh  (RLLIB_VENV overrides the venv path; the venv is made anew)
set -euo pipefail
cd "$(dirname "$0")/.."
venv="${RLLIB_VENV:-${TMPDIR:-/tmp}/rllib-venv}"
rm -rf "$venv"
python3 -m venv "$venv"
# shellcheck disable=SC1091
source "$venv/bin/activate"
python -m pip install --upgrade pip >/dev/null
# stable-baselines3 too: tests/test_env.py runs its env checker, here under RLlib's Gymnasium
pip install torch==2.13.0 "ray[rllib]>=2.60,<3" stable-baselines3 pytest pyyaml -e .
pip list 2>/dev/null | grep -iE '^(ray|gymnasium|torch|numpy|stable.baselines3) '
python -m pytest tests/test_rllib.py tests/test_env.py -m "not slow" -q
python -m pytest tests/test_rllib_benchmark.py -m distributed -q   # -m: the default addopts deselect the distributed marker
