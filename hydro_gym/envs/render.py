"""Rendering of a HydroSpeed-v0 episode so far: speed against reference, swashplate, pressure, voltage.

Uses matplotlib's object API with an Agg canvas for ``rgb_array`` (no global pyplot state, so
it works headless and in worker processes) and a pyplot window for ``human``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt

__all__ = ["EpisodeHistory", "draw", "to_rgb_array", "HumanWindow"]

#: Figure size in inches and dots per inch of the rendered image (640 x 480 pixels).
FIGSIZE = (6.4, 4.8)
DPI = 100


class EpisodeHistory:
    """The signals of one episode, appended once per step (SI units)."""

    KEYS = ("time", "motor_speed", "reference", "swash_angle", "pressure", "voltage")

    def __init__(self) -> None:
        self.data: dict[str, list[float]] = {k: [] for k in self.KEYS}

    def clear(self) -> None:
        """Forget the episode."""
        for v in self.data.values():
            v.clear()

    def append(self, info: dict[str, Any]) -> None:
        """Record one step from the env's ``info`` dict."""
        for k in self.KEYS:
            self.data[k].append(float(info[k]))


def draw(fig: Any, history: EpisodeHistory, episode_seconds: float, max_voltage: float) -> None:
    """Draw the four panels of the episode so far on a matplotlib figure."""
    fig.clear()
    axes = fig.subplots(4, 1, sharex=True)
    d = {k: np.asarray(v) for k, v in history.data.items()}
    t = d["time"]
    axes[0].plot(t, d["reference"], "k--", lw=1.0, label="reference")
    axes[0].plot(t, d["motor_speed"], "C0", lw=1.2, label="motor speed")
    axes[0].set_ylabel("speed\n[rad/s]")
    axes[0].legend(loc="lower right", fontsize=7)
    axes[1].plot(t, np.degrees(d["swash_angle"]), "C1", lw=1.0)
    axes[1].set_ylabel("swash\n[deg]")
    axes[1].set_ylim(-16.0, 16.0)
    axes[2].plot(t, d["pressure"] * 1e-6, "C2", lw=1.0)
    axes[2].set_ylabel("pressure\n[MPa]")
    axes[3].plot(t, d["voltage"], "C3", lw=1.0, drawstyle="steps-post")
    axes[3].set_ylabel("voltage\n[V]")
    axes[3].set_ylim(-1.05 * max_voltage, 1.05 * max_voltage)
    axes[3].set_xlabel("time [s]")
    axes[3].set_xlim(
        0.0, episode_seconds if math.isfinite(episode_seconds) else max(1.0, float(t[-1]) if len(t) else 1.0)
    )
    for ax in axes:
        ax.grid(True, lw=0.3)
        ax.tick_params(labelsize=7)
    fig.align_ylabels(axes)
    fig.tight_layout(pad=0.4)


def to_rgb_array(history: EpisodeHistory, episode_seconds: float, max_voltage: float) -> npt.NDArray[np.uint8]:
    """The episode so far as an ``(480, 640, 3)`` uint8 image."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=FIGSIZE, dpi=DPI)
    canvas = FigureCanvasAgg(fig)
    draw(fig, history, episode_seconds, max_voltage)
    canvas.draw()
    rgba = np.asarray(canvas.buffer_rgba())
    return np.ascontiguousarray(rgba[..., :3])


class HumanWindow:
    """A pyplot window redrawn with the episode so far."""

    def __init__(self) -> None:
        self._fig: Any = None

    def show(self, history: EpisodeHistory, episode_seconds: float, max_voltage: float) -> None:
        """Redraw the window (created on first use) and let the GUI event loop run."""
        import matplotlib.pyplot as plt

        if self._fig is None or not plt.fignum_exists(self._fig.number):
            self._fig = plt.figure("HydroSpeed-v0", figsize=FIGSIZE, dpi=DPI)
            plt.ion()
            plt.show(block=False)
        draw(self._fig, history, episode_seconds, max_voltage)
        self._fig.canvas.draw_idle()
        plt.pause(1e-3)

    def close(self) -> None:
        """Close the window."""
        if self._fig is not None:
            import matplotlib.pyplot as plt

            plt.close(self._fig)
            self._fig = None

    def __getstate__(self) -> dict[str, Any]:
        return {"_fig": None}  # a GUI window does not survive pickling
