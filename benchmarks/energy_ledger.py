"""The plant's energy ledger over env episodes: where the pumps' hydraulic energy goes.

Each SvDP id is run once with a feed-forward policy (servo at the ideal pump speed for the
reference velocity, A_p v / D_p; the piston-side valve at a fixed action), and once with
uniformly random actions (``action_space.sample()``, seeded: what an untrained agent sends,
the hardest case for the integrator), and the ledger of
``info["episode_metrics"]`` (the evaluation window) is printed in J and as a share of the pump
hydraulic energy, with the residuals of its two balances (svdp_gym.plant.integrator.ENERGY_NAMES):

    pump hydraulic = valve + relief + spring check + check + suction + leakage + tank return
                     + compression + piston work
    piston work    = friction + end stop + potential + kinetic

    python benchmarks/energy_ledger.py [--valve-action -1.0 -0.4] [--random-seeds 0]
"""
from __future__ import annotations

import argparse
import math

import gymnasium as gym
import numpy as np

import svdp_gym
from svdp_gym.plant.integrator import ENERGY_NAMES
from svdp_gym.task.observation import INDEX, SCALES

HYDRAULIC_SINKS = ("valve_throttled_energy_j", "relief_throttled_energy_j", "spring_check_valve_energy_j",
                   "check_valve_energy_j", "suction_valve_energy_j", "leakage_energy_j", "tank_return_energy_j",
                   "compression_energy_j", "piston_work_j")
MECHANICAL_SINKS = ("friction_energy_j", "end_stop_energy_j", "potential_energy_j", "kinetic_energy_j")


def feed_forward(env: gym.Env, valve_action: float):
    """Servo action for the ideal pump flow A_p v_ref, valve at ``valve_action``."""
    params = env.unwrapped.params
    per_rad = params.displacement_piston_m3_rev / (2.0 * math.pi)
    gain = params.piston_area_m2 / per_rad / env.unwrapped.servo_speed_limit_rad_s

    def policy(obs: np.ndarray) -> np.ndarray:
        v_ref = float(obs[INDEX["reference_velocity"]]) * SCALES[INDEX["reference_velocity"]]
        return np.array([np.clip(gain * v_ref, -1.0, 1.0), valve_action], dtype=np.float32)
    return policy


def random_actions(env: gym.Env, seed: int):
    """Uniformly random actions from the env's action space, seeded."""
    env.action_space.seed(seed)
    return lambda obs: env.action_space.sample()


def episode_ledger(env_id: str, valve_action: float | None, seed: int = 0) -> dict[str, float]:
    """The ledger of one episode's evaluation window, under the plant's names (J); random
    actions for ``valve_action`` None."""
    env = gym.make(env_id)
    obs, _ = env.reset(seed=seed)
    policy = random_actions(env, seed) if valve_action is None else feed_forward(env, valve_action)
    done = False
    while not done:
        obs, _, terminated, truncated, info = env.step(policy(obs))
        done = terminated or truncated
    env.close()
    metrics = info["episode_metrics"]
    return {"pump_hydraulic_energy_j": metrics["hydraulic_energy_j"], **{k: metrics[k] for k in ENERGY_NAMES[1:]}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--valve-action", type=float, nargs="*", default=[-1.0, -0.4],
                        help="valve actions (-1 closed) to run each id with")
    parser.add_argument("--random-seeds", type=int, nargs="*", default=[0],
                        help="seeds of the runs with uniformly random actions")
    args = parser.parse_args()
    for env_id in svdp_gym.ENV_IDS:
        runs = [(f"valve action {valve:+.1f}", valve, 0) for valve in args.valve_action]
        runs += [(f"random actions, seed {seed}", None, seed) for seed in args.random_seeds]
        for label, valve, seed in runs:
            ledger = episode_ledger(env_id, valve, seed)
            pump = ledger["pump_hydraulic_energy_j"]
            hydraulic = pump - sum(ledger[k] for k in HYDRAULIC_SINKS)
            mechanical = ledger["piston_work_j"] - sum(ledger[k] for k in MECHANICAL_SINKS)
            print(f"{env_id}, {label}: pump hydraulic energy {pump:.1f} J; residuals "
                  f"{hydraulic / pump:+.1e} (hydraulic), {mechanical / pump:+.1e} (mechanical) of it")
            for name in HYDRAULIC_SINKS + MECHANICAL_SINKS:
                indent = "      " if name in MECHANICAL_SINKS else "    "
                print(f"{indent}{name:30s} {ledger[name]:>10.1f} J {100 * ledger[name] / pump:>7.1f} %")


if __name__ == "__main__":
    main()
