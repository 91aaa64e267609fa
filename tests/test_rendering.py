"""rgb_array frames: fixed shape, traces where the axes say, limit line, caching, video."""
from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
from matplotlib import colors as mcolors

import svdp_gym
from svdp_gym.task.reward import RewardConfig
from svdp_gym.task.rendering import FRAME_SHAPE, HISTORY_COLUMNS, PlotRanges, TraceRenderer, plot_ranges, render_history

POSITIVE, NEGATIVE, FULL = list(svdp_gym.ENV_IDS)
PISTON_RGB = np.array([round(255 * c) for c in mcolors.to_rgb("C0")])
P_PISTON_RGB = np.array([round(255 * c) for c in mcolors.to_rgb("C3")])
RANGES = PlotRanges(time_s=(0.0, 1.0), position_mm=(0.0, 900.0), velocity_mm_s=(-200.0, 200.0),
                    pressure_bar=(0.0, 100.0), servo_rpm=(-3300.0, 3300.0))


def _rows_of(frame: np.ndarray, rgb: np.ndarray, col: int, row_range: tuple[float, float]) -> np.ndarray:
    """Rows of ``col`` within ``row_range`` whose pixel is exactly ``rgb``."""
    lo, hi = int(min(row_range)), int(max(row_range)) + 1
    return lo + np.flatnonzero(np.all(frame[lo:hi, col] == rgb, axis=1))


def _history(n: int, p_piston_bar: float = 10.0) -> np.ndarray:
    """n rows over 1 s: piston from 100 to 600 mm, constant chamber pressures."""
    t = np.linspace(0.0, 1.0, n)
    rows = np.zeros((n, len(HISTORY_COLUMNS)))
    rows[:, 0] = t
    rows[:, 1] = rows[:, 2] = 0.1 + 0.5 * t
    rows[:, 3] = rows[:, 4] = 0.5
    rows[:, 5] = p_piston_bar * 1e5
    rows[:, 6] = 5e5
    return rows


def test_frame_shape_is_fixed_over_an_episode_first_frame_included():
    env = gym.make(NEGATIVE, render_mode="rgb_array", action_repeat=20)
    frames = [env.unwrapped.render()]  # before reset: empty history
    env.reset(seed=0)
    frames.append(env.render())
    done = False
    while not done:
        _, _, terminated, truncated, _ = env.step(np.array([-0.5, -1.0], dtype=np.float32))
        frames.append(env.render())
        done = terminated or truncated
    assert len(frames) > 100
    assert {(f.shape, f.dtype) for f in frames} == {(FRAME_SHAPE, np.dtype(np.uint8))}
    assert not np.shares_memory(frames[-1], frames[-2])  # RecordVideo keeps every frame it gets


def test_piston_trace_ends_at_the_current_time_and_position():
    env = gym.make(POSITIVE, render_mode="rgb_array", action_repeat=10)
    env.reset(seed=0)
    drawn_rows = []
    for steps in (50, 100):  # the piston moves about 110 mm/s: 55 mm between the two frames
        while len(env.unwrapped._history) <= steps:
            _, _, _, _, info = env.step(np.array([0.5, -1.0], dtype=np.float32))
        frame = env.render()
        renderer = env.unwrapped._renderer
        t = env.unwrapped._history[-1][0]
        row, col = renderer.pixel("position", t, info["piston_position_m"] * 1e3)
        col = int(round(col))
        found = _rows_of(frame, PISTON_RGB, col, (row - 3, row + 3))
        assert found.size, f"no piston pixel near row {row:.1f} at column {col}"
        assert abs(found.mean() - row) <= 1.5
        assert not np.any(np.all(frame[:, col + 4:] == PISTON_RGB, axis=2)[int(row) - 3:int(row) + 4])  # nothing ahead
        drawn_rows.append(found.mean())
    top, bottom = env.unwrapped._renderer.pixel("position", 0.0, 900.0)[0], env.unwrapped._renderer.pixel("position", 0.0, 0.0)[0]
    assert drawn_rows[0] - drawn_rows[1] > 0.04 * (bottom - top)  # higher on screen as the piston extends


def _limit_line_row(frame: np.ndarray, renderer: TraceRenderer) -> int:
    """The row of the pressure panel that is mostly black: the dotted limit line."""
    top = int(renderer.pixel("pressure", 0.0, 100.0)[0]) + 2
    bottom = int(renderer.pixel("pressure", 0.0, 0.0)[0]) - 2
    _, left = renderer.pixel("pressure", 0.0, 0.0)
    _, right = renderer.pixel("pressure", 1.0, 0.0)
    panel = frame[top:bottom, int(left) + 2:int(right) - 2]
    dark = (panel.max(axis=2) < 128).mean(axis=1)  # black or dark grey; no trace colour is that dark
    assert dark.max() > 0.3  # the dotted line: measured 0.41 of its row, grid lines 0
    return top + int(np.argmax(dark))


@pytest.mark.parametrize("limit_bar", [25.0, 40.0, 10.0])
def test_limit_line_follows_the_configured_limit(limit_bar):
    renderer = TraceRenderer(limit_bar)
    frame = renderer.render([], RANGES)
    expected_row = renderer.pixel("pressure", 0.0, limit_bar)[0]
    assert abs(_limit_line_row(frame, renderer) - expected_row) <= 1.0


def test_env_draws_the_limit_of_its_reward_config():
    rows = {}
    for limit in (25.0, 40.0):
        env = gym.make(NEGATIVE, render_mode="rgb_array", reward=RewardConfig(pressure_limit_bar=limit))
        env.reset(seed=0)
        frame = env.render()
        renderer = env.unwrapped._renderer
        rows[limit] = _limit_line_row(frame, renderer)
        assert abs(rows[limit] - renderer.pixel("pressure", 0.0, limit)[0]) <= 1.0
    top, bottom = renderer.pixel("pressure", 0.0, 100.0)[0], renderer.pixel("pressure", 0.0, 0.0)[0]
    assert rows[25.0] - rows[40.0] == pytest.approx(0.15 * (bottom - top), abs=1.5)  # both on 0..100 bar


def test_empty_history_gives_a_full_size_frame():
    empty = render_history(np.zeros((0, len(HISTORY_COLUMNS))), 25.0)
    assert empty.shape == FRAME_SHAPE and empty.dtype == np.uint8
    renderer = TraceRenderer(25.0)
    first = renderer.render([], RANGES)
    assert first.shape == FRAME_SHAPE and first.std() > 10  # axes, labels: not blank
    one_row = renderer.render(_history(1), RANGES)
    assert one_row.shape == FRAME_SHAPE
    assert np.array_equal(renderer.render([], RANGES), first)  # back to empty: nothing left over


def test_incremental_frames_match_a_redraw_and_a_new_episode_starts_clean():
    rows = [tuple(r) for r in _history(400).tolist()]
    incremental = TraceRenderer(25.0)
    for n in range(1, len(rows) + 1):
        frame = incremental.render(rows[:n], RANGES)
    fresh = TraceRenderer(25.0).render(rows, RANGES)
    differing = np.any(frame != fresh, axis=2).mean()
    assert differing < 1e-3  # measured 0 here, 2e-4 on a full episode: crossing traces drawn in another order
    restarted = incremental.render(rows[:1], RANGES)  # a shorter history is a new episode
    assert np.array_equal(restarted, TraceRenderer(25.0).render(rows[:1], RANGES))


def test_rewritten_history_is_redrawn():
    rows = _history(200)
    renderer = TraceRenderer(25.0)
    renderer.render(rows[:100], RANGES)
    changed = rows.copy()
    changed[:, 1] = 0.8  # same length and times, other positions
    assert np.array_equal(renderer.render(changed[:150], RANGES), TraceRenderer(25.0).render(changed[:150], RANGES))


def test_pressure_axis_grows_instead_of_clipping():
    renderer = TraceRenderer(25.0)
    low = renderer.render(_history(50, p_piston_bar=10.0), RANGES)
    row_low = _limit_line_row(low, renderer)
    high = renderer.render(_history(50, p_piston_bar=150.0), RANGES)  # beyond the 100 bar of RANGES
    row, col = renderer.pixel("pressure", 0.5, 150.0)
    found = _rows_of(high, P_PISTON_RGB, int(round(col)), (row - 3, row + 3))
    assert found.size and abs(found.mean() - row) <= 1.5
    bottom = renderer.pixel("pressure", 0.0, 0.0)[0]
    row_high = _limit_line_row(high, renderer)
    assert abs((bottom - row_high) - (bottom - row_low) / 2.0) <= 1.5  # 0..100 bar became 0..200 bar


def test_two_envs_render_independently():
    def frames(env, steps):
        out = []
        for _ in range(steps):
            env.step(np.array([0.3, -1.0], dtype=np.float32))
            out.append(env.render())
        return out

    alone = gym.make(POSITIVE, render_mode="rgb_array", action_repeat=10)
    alone.reset(seed=0)
    expected = frames(alone, 30)
    a = gym.make(POSITIVE, render_mode="rgb_array", action_repeat=10)
    b = gym.make(NEGATIVE, render_mode="rgb_array", action_repeat=10)
    a.reset(seed=0)
    b.reset(seed=0)
    interleaved = []
    for _ in range(30):
        interleaved += frames(a, 1)
        frames(b, 1)
    assert all(np.array_equal(x, y) for x, y in zip(expected, interleaved))


def test_plot_ranges_hold_the_episode():
    env = gym.make(FULL).unwrapped
    ranges = plot_ranges(env._episode_periods * 1e-3, env.trajectory.velocity_m_s, 25.0)
    assert ranges.time_s == (0.0, env._episode_periods * 1e-3)
    v_mm_s = env.trajectory.velocity_m_s * 1e3
    assert ranges.velocity_mm_s[0] < v_mm_s.min() and ranges.velocity_mm_s[1] > v_mm_s.max()
    assert ranges.pressure_bar == (0.0, 100.0)


def test_bad_arguments_raise():
    with pytest.raises(ValueError, match="pressure_limit_bar"):
        TraceRenderer(0.0)
    with pytest.raises(TypeError, match="pressure_limit_bar"):
        TraceRenderer("25")
    with pytest.raises(ValueError, match="pressure_bar"):
        dataclasses.replace(RANGES, pressure_bar=(50.0, 50.0))
    with pytest.raises(TypeError, match="ranges"):
        TraceRenderer(25.0).render([], None)
    with pytest.raises(ValueError, match="history"):
        TraceRenderer(25.0).render(np.zeros((3, 4)), RANGES)
    with pytest.raises(ValueError, match="panel"):
        renderer = TraceRenderer(25.0)
        renderer.render([], RANGES)
        renderer.pixel("torque", 0.0, 0.0)


@pytest.mark.parametrize("action_repeat", [1, 40])
def test_render_fps_is_real_time_per_instance(action_repeat):
    env = gym.make(NEGATIVE, render_mode="rgb_array", action_repeat=action_repeat)
    assert env.metadata["render_fps"] == pytest.approx(1000.0 / action_repeat)
    assert type(env.unwrapped).metadata["render_fps"] == pytest.approx(1000.0)  # the class is not changed


def test_record_video_writes_a_real_time_video(tmp_path):
    pytest.importorskip("moviepy")
    from moviepy import VideoFileClip

    env = gym.make(NEGATIVE, render_mode="rgb_array", action_repeat=50)
    env = gym.wrappers.RecordVideo(env, str(tmp_path / "videos"), episode_trigger=lambda episode: True, disable_logger=True)
    env.reset(seed=0)
    done = False
    while not done:
        _, _, terminated, truncated, _ = env.step(np.array([-0.4, -0.2], dtype=np.float32))
        done = terminated or truncated
    plant_time_s = env.unwrapped._history[-1][0]
    env.close()
    videos = list((tmp_path / "videos").glob("*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 10_000
    with VideoFileClip(str(videos[0])) as clip:
        assert clip.fps == pytest.approx(20.0)
        assert tuple(clip.size) == (FRAME_SHAPE[1], FRAME_SHAPE[0])
        # One frame per 50 ms step played at 20 fps: measured 5.75 s of video for 5.734 s of plant time.
        assert clip.duration == pytest.approx(plant_time_s, abs=0.1)


def test_human_mode_shows_frames_in_a_matplotlib_window_without_pygame():
    import matplotlib
    import matplotlib.pyplot as plt
    from svdp_gym.task.window import HUMAN_FRAME_PERIODS
    matplotlib.use("Agg")  # headless: the window is drawn, not shown
    env = gym.make("svdp_gym/SvDP-Positive-v0", render_mode="human")
    assert not any(type(w).__name__ == "HumanRendering" for w in _wrappers(env))  # natively supported
    env.reset(seed=0)
    window = env.unwrapped._human_window
    figure = window._figure
    assert plt.fignum_exists(figure.number)
    shown = []
    original = window.show
    window.show = lambda frame: (shown.append(frame.shape), original(frame))
    for _ in range(2 * HUMAN_FRAME_PERIODS):
        env.step(np.zeros(2, dtype=np.float32))
    assert shown == [FRAME_SHAPE] * 2  # one frame every HUMAN_FRAME_PERIODS periods
    assert env.render() is None and len(shown) == 3  # render() shows the frame now
    env.close()
    assert not plt.fignum_exists(figure.number)


def _wrappers(env):
    while isinstance(env, gym.Wrapper):
        yield env
        env = env.env
