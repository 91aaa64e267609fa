"""Milliseconds per ``rgb_array`` frame of the SvDP env, at points along a full episode.

One episode of ``--id`` is run with a thesis baseline policy and ``env.render()`` is called
after every step, as ``gymnasium.wrappers.RecordVideo`` does; each call is timed. The
figure at a point of the episode is the median over the ``--window`` frames ending there.
Then three cold cases on the finished history: the first frame of a new renderer (its
matplotlib background and glyphs are drawn), a full redraw onto a cached background (a new
episode, or an axis that grew), and ``render_history`` (a new renderer per call).

    python benchmarks/render_speed.py [--id svdp_gym/SvDP-Negative-v0] [--window 200]
"""
from __future__ import annotations

import argparse
import statistics
import time

import gymnasium as gym
import numpy as np

import svdp_gym  # noqa: F401  (registers the ids)
from baselines.policy import make as make_policy
from svdp_gym.constants import ENV_IDS
from svdp_gym.task.rendering import TraceRenderer, render_history


def _episode_frame_times(env_id: str, policy_name: str, action_repeat: int) -> tuple[list[float], list[float], gym.Env]:
    """(plant time s, render ms) of every frame of one episode, and the finished env."""
    env = gym.make(env_id, render_mode="rgb_array", action_repeat=action_repeat)
    policy = make_policy(policy_name, ENV_IDS[env_id])
    obs, _ = env.reset(seed=0)
    times_s, frame_ms = [], []
    done = False
    while True:
        start = time.perf_counter()
        frame = env.render()
        frame_ms.append((time.perf_counter() - start) * 1e3)
        times_s.append(env.unwrapped._history[-1][0])
        assert frame.shape == (480, 640, 3)
        if done:
            return times_s, frame_ms, env
        action, _ = policy.predict(obs)
        obs, _, terminated, truncated, _ = env.step(action)
        done = terminated or truncated


def _best_ms(fn, repeats: int = 3) -> float:
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best * 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--id", default="svdp_gym/SvDP-Negative-v0", choices=sorted(ENV_IDS))
    parser.add_argument("--policy", default="conservative")
    parser.add_argument("--action-repeat", type=int, default=1)
    parser.add_argument("--window", type=int, default=200, help="frames per median")
    args = parser.parse_args()

    times_s, frame_ms, env = _episode_frame_times(args.id, args.policy, args.action_repeat)
    n = len(frame_ms)
    print(f"{args.id}, policy {args.policy}, action_repeat {args.action_repeat}: "
          f"{n} frames over {times_s[-1]:.3f} s of plant time")
    print(f"first frame (new renderer: background, glyphs): {frame_ms[0]:8.2f} ms")
    print("per-frame time along the episode (median of the frames ending there, max in brackets):")
    for fraction in (0.1, 0.25, 0.5, 0.75, 1.0):
        end = max(2, round(fraction * n))
        window = frame_ms[max(1, end - args.window):end]
        print(f"  t = {times_s[end - 1]:6.3f} s: {statistics.median(window):6.2f} ms  [{max(window):6.2f}]")
    rest = frame_ms[1:]
    print(f"all frames after the first: median {statistics.median(rest):.2f} ms, "
          f"mean {statistics.fmean(rest):.2f} ms, 99th percentile {np.percentile(rest, 99):.2f} ms")

    history = list(env.unwrapped._history)
    ranges = env.unwrapped._renderer._requested
    renderer = TraceRenderer(env.unwrapped.reward_config.pressure_limit_bar)
    renderer.render(history, ranges)

    def redraw() -> None:
        renderer.render(history[:1], ranges)  # a new episode's first frame: cached background
        renderer.render(history, ranges)
    redraw_ms = _best_ms(redraw)
    print(f"full redraw of {len(history)} rows onto a cached background: {redraw_ms:8.2f} ms")
    rows = np.asarray(history)
    print(f"render_history({len(history)} rows), a new renderer per call: {_best_ms(lambda: render_history(rows, 25.0)):8.2f} ms")
    env.close()


if __name__ == "__main__":
    main()
