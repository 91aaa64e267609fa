"""``render_mode="human"``: the env's frames in a matplotlib window.

Gymnasium's own fallback for "human" (its HumanRendering wrapper) needs pygame, which the
package does not install; matplotlib already draws the frames (``svdp_gym.task.rendering``).
At 1 ms per control period a window redrawn every step would slow the simulation to the
screen's pace, so the env shows a frame every :data:`HUMAN_FRAME_PERIODS` periods (25 frames
per simulated second), at reset and at the end of the episode.
"""
from __future__ import annotations

import numpy as np

HUMAN_FRAME_PERIODS = 40
"""Control periods (1 ms) between two frames shown in the window."""
_NON_INTERACTIVE = ("agg", "cairo", "pdf", "pgf", "ps", "svg", "template")
"""Matplotlib backends without a window (headless machines, tests): the figure is drawn, not shown."""


class HumanWindow:
    """One pyplot figure showing the latest frame; reopened if the user closed it."""

    def __init__(self) -> None:
        self._figure = None
        self._image = None

    def show(self, frame: np.ndarray) -> None:
        """Draw ``frame`` (an H x W x 3 uint8 image) and let the GUI process its events."""
        import matplotlib.pyplot as plt
        if self._figure is None or not plt.fignum_exists(self._figure.number):
            height, width = frame.shape[:2]
            self._figure = plt.figure("SvDP", figsize=(width / 100.0, height / 100.0), dpi=100)
            axes = self._figure.add_axes((0.0, 0.0, 1.0, 1.0))
            axes.set_axis_off()
            self._image = axes.imshow(frame)
            if plt.get_backend().lower() not in _NON_INTERACTIVE:
                plt.show(block=False)
        else:
            self._image.set_data(frame)
        self._figure.canvas.draw_idle()
        self._figure.canvas.flush_events()

    def close(self) -> None:
        """Close the figure (nothing to do if none was opened)."""
        if self._figure is not None:
            import matplotlib.pyplot as plt
            plt.close(self._figure)
            self._figure = None
            self._image = None
