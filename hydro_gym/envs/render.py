"""Rendering of a HydroSpeed-v0 episode so far: speed against reference, swashplate, pressure, voltage.

One :class:`EpisodeRenderer` per env holds the episode's history and one matplotlib figure for
the env's lifetime. The axes, ticks, labels, grid and legend are drawn once into a cached
background; each frame restores that background and draws only the five moving lines
(matplotlib's blitting), so a 640 x 480 ``rgb_array`` frame costs a few milliseconds
(``perf/bench_render.py``) instead of the 150-240 ms of building a figure per frame. The axis
limits are fixed (time: the episode; speed +-120 rad/s and pressure +-10 MPa, doubled whenever a
signal leaves them, which redraws the background once; swashplate +-16 deg around its 15 deg stop;
voltage +-max_voltage), so the picture does not jump from frame to frame.

``rgb_array`` draws on a bare Agg canvas (no pyplot state, headless and worker-safe); ``human``
draws the same picture into a pyplot window, paced to real time (a step returns no earlier than
its plant time after the reset, like Gymnasium's ``clock.tick(render_fps)``) and redrawn at most
:data:`HUMAN_FPS` times a second. With a non-interactive backend (Agg, in tests) ``human`` paints
the figure but neither shows nor paces.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
import numpy.typing as npt

__all__ = ["EpisodeHistory", "EpisodeRenderer", "to_rgb_array", "FIGSIZE", "DPI", "HUMAN_FPS"]

#: Figure size in inches and dots per inch of the rendered image (640 x 480 pixels).
FIGSIZE = (6.4, 4.8)
DPI = 100
#: Largest redraw rate of the ``human`` window [1/s]; steps in between are only recorded.
HUMAN_FPS = 30.0

# Initial half-ranges of the speed [rad/s] and pressure [MPa] axes: the observation scales
# (hydro_gym.envs.spec), which hold every controlled episode; a wilder signal doubles its axis.
_SPEED_LIM = 120.0
_PRESSURE_LIM = 10.0
_SWASH_LIM = 16.0  # deg, just beyond the 15 deg stop
_NON_INTERACTIVE = {"agg", "pdf", "ps", "svg", "pgf", "cairo", "template"}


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


class _Painter:
    """One figure with four panels, its static parts cached, its five lines blitted per frame."""

    def __init__(self, fig: Any, episode_seconds: float, max_voltage: float) -> None:
        from matplotlib.lines import Line2D

        self.fig = fig
        self.canvas = fig.canvas
        axes = fig.subplots(4, 1, sharex=True)
        self.axes = axes
        kw: dict[str, Any] = {"animated": True}  # drawn per frame, not into the background
        self.ref_line = axes[0].plot([], [], "k--", lw=1.0, **kw)[0]
        self.speed_line = axes[0].plot([], [], "C0", lw=1.2, **kw)[0]
        self.swash_line = axes[1].plot([], [], "C1", lw=1.0, **kw)[0]
        self.pressure_line = axes[2].plot([], [], "C2", lw=1.0, **kw)[0]
        self.voltage_line = axes[3].plot([], [], "C3", lw=1.0, drawstyle="steps-post", **kw)[0]
        # the legend gets its own (static) handles: it would copy the lines' animated flag
        axes[0].legend(
            handles=[
                Line2D([], [], color="k", ls="--", lw=1.0, label="reference"),
                Line2D([], [], color="C0", lw=1.2, label="motor speed"),
            ],
            loc="lower right",
            fontsize=7,
        )
        axes[0].set_ylabel("speed\n[rad/s]")
        axes[1].set_ylabel("swash\n[deg]")
        axes[2].set_ylabel("pressure\n[MPa]")
        axes[3].set_ylabel("voltage\n[V]")
        axes[3].set_xlabel("time [s]")
        axes[1].set_ylim(-_SWASH_LIM, _SWASH_LIM)
        axes[3].set_ylim(-1.05 * max_voltage, 1.05 * max_voltage)
        axes[3].set_xlim(0.0, episode_seconds)
        for ax in axes:
            ax.grid(True, lw=0.3)
            ax.tick_params(labelsize=7)
        self.limits = (_SPEED_LIM, _PRESSURE_LIM)
        self._apply_limits()
        fig.align_ylabels(axes)
        # lay out once with the widest tick labels the doubled axes can get, so that a limit
        # change never moves the panels
        axes[0].set_ylim(-8 * _SPEED_LIM, 8 * _SPEED_LIM)
        axes[2].set_ylim(-8 * _PRESSURE_LIM, 8 * _PRESSURE_LIM)
        fig.tight_layout(pad=0.4)
        self._apply_limits()
        self._backgrounds: dict[tuple[float, float], Any] = {}
        self._bg: Any = None
        self._size: tuple[int, int] | None = None
        self._cid = self.canvas.mpl_connect("draw_event", self._on_draw)

    def _apply_limits(self) -> None:
        s, p = self.limits
        self.axes[0].set_ylim(-s, s)
        self.axes[2].set_ylim(-p, p)

    def _on_draw(self, event: Any) -> None:
        # a full redraw (first frame, a limit change, a resized window): cache the static picture
        size = self.canvas.get_width_height()
        if size != self._size:  # a resized window invalidates every cached background
            self._backgrounds.clear()
            self._size = size
        self._bg = self.canvas.copy_from_bbox(self.fig.bbox)
        self._backgrounds[self.limits] = self._bg

    def paint(self, d: dict[str, npt.NDArray[np.float64]]) -> None:
        """Draw the history ``d`` (time [s], speeds [rad/s], angle [deg], pressure [MPa], voltage [V])."""
        s = _fit(_SPEED_LIM, _peak(d["motor_speed"], d["reference"]))
        p = _fit(_PRESSURE_LIM, _peak(d["pressure"]))
        if (s, p) != self.limits:
            self.limits = (s, p)
            self._apply_limits()
            self._bg = self._backgrounds.get(self.limits)
        if self._bg is None:
            self.canvas.draw()  # fires _on_draw
        self.canvas.restore_region(self._bg)
        t = d["time"]
        self.ref_line.set_data(t, d["reference"])
        self.speed_line.set_data(t, d["motor_speed"])
        self.swash_line.set_data(t, d["swash_angle"])
        self.pressure_line.set_data(t, d["pressure"])
        self.voltage_line.set_data(t, d["voltage"])
        for ax, lines in zip(
            self.axes,
            ((self.ref_line, self.speed_line), (self.swash_line,), (self.pressure_line,), (self.voltage_line,)),
            strict=True,
        ):
            for line in lines:
                ax.draw_artist(line)


def _peak(*signals: npt.NDArray[np.float64]) -> float:
    return max((float(np.abs(x).max()) for x in signals if x.shape[0]), default=0.0)


def _fit(default: float, peak: float) -> float:
    """``default * 2**k`` with the least ``k >= 0`` that holds ``peak`` (at most 2**20; NaN: default)."""
    k = 0
    while peak > default * 2.0**k and k < 20:
        k += 1
    return default * 2.0**k


def _as_arrays(history: EpisodeHistory) -> dict[str, npt.NDArray[np.float64]]:
    d = {k: np.asarray(v, dtype=np.float64) for k, v in history.data.items()}
    d["swash_angle"] = np.degrees(d["swash_angle"])
    d["pressure"] = d["pressure"] * 1e-6
    return d


class EpisodeRenderer:
    """The rendering of one env: the episode's history and one figure reused for every frame.

    Args:
        render_mode: ``"rgb_array"`` or ``"human"``.
        episode_seconds: length of the time axis [s].
        max_voltage: half-range of the voltage axis [V].
    """

    def __init__(self, render_mode: str, episode_seconds: float, max_voltage: float) -> None:
        if render_mode not in ("rgb_array", "human"):
            raise ValueError(f"render_mode must be 'rgb_array' or 'human', got {render_mode!r}")
        self.render_mode = render_mode
        self.episode_seconds = float(episode_seconds)
        self.max_voltage = float(max_voltage)
        self.history = EpisodeHistory()
        self._painter: _Painter | None = None
        self._interactive = False
        self._wall_start = 0.0
        self._last_draw = -math.inf

    # ---- recording ----
    def reset(self, info: dict[str, Any]) -> None:
        """Start a new episode at its reset ``info``."""
        self.history.clear()
        self.history.append(info)
        if self.render_mode == "human":
            self.render()
            self._wall_start = time.perf_counter()  # the clock starts once the first picture is up

    def step(self, info: dict[str, Any], ended: bool) -> None:
        """Record one step; ``human``: keep to real time and redraw at most ``HUMAN_FPS`` times a second."""
        self.history.append(info)
        if self.render_mode != "human":
            return
        now = time.perf_counter()
        if self._interactive:
            lag = self._wall_start + float(info["time"]) - now
            if lag > 0.0:
                time.sleep(lag)
                now += lag
        if ended or now - self._last_draw >= 1.0 / HUMAN_FPS:
            self.render()

    # ---- drawing ----
    def _ensure_painter(self) -> _Painter:
        if self._painter is not None and self.render_mode == "human":
            import matplotlib.pyplot as plt

            if not plt.fignum_exists(self._painter.fig.number):  # the user closed the window: open a new one
                self._painter = None
        if self._painter is None:
            if self.render_mode == "rgb_array":
                from matplotlib.backends.backend_agg import FigureCanvasAgg
                from matplotlib.figure import Figure

                fig = Figure(figsize=FIGSIZE, dpi=DPI)
                FigureCanvasAgg(fig)
            else:
                import matplotlib
                import matplotlib.pyplot as plt

                self._interactive = matplotlib.get_backend().lower() not in _NON_INTERACTIVE
                fig = plt.figure("HydroSpeed-v0", figsize=FIGSIZE, dpi=DPI)
                if self._interactive:
                    plt.show(block=False)
            self._painter = _Painter(fig, self.episode_seconds, self.max_voltage)
        return self._painter

    def render(self) -> npt.NDArray[np.uint8] | None:
        """``rgb_array``: the episode so far as a ``(480, 640, 3)`` uint8 image; ``human``: update the window."""
        painter = self._ensure_painter()
        painter.paint(_as_arrays(self.history))
        canvas = painter.canvas
        if self.render_mode == "rgb_array":
            rgba = np.asarray(canvas.buffer_rgba())
            frame = np.empty(rgba.shape[:2] + (3,), dtype=np.uint8)
            for c in range(3):  # one plane at a time: 4x faster than copying the strided rgba[..., :3]
                frame[..., c] = rgba[..., c]
            return frame
        if canvas.supports_blit:
            canvas.blit(painter.fig.bbox)
        else:
            canvas.draw_idle()
        canvas.flush_events()
        self._last_draw = time.perf_counter()
        return None

    def close(self) -> None:
        """Close the window (``human``) and drop the figure; a later render builds a new one."""
        if self._painter is not None and self.render_mode == "human":
            import matplotlib.pyplot as plt

            plt.close(self._painter.fig)
        self._painter = None

    def __getstate__(self) -> dict[str, Any]:
        # figures, canvases and cached pixel regions do not pickle: rebuilt at the next render
        state = self.__dict__.copy()
        state["_painter"] = None
        return state


def to_rgb_array(history: EpisodeHistory, episode_seconds: float, max_voltage: float) -> npt.NDArray[np.uint8]:
    """The episode ``history`` as an ``(480, 640, 3)`` uint8 image, on a figure built for this one call."""
    renderer = EpisodeRenderer("rgb_array", episode_seconds, max_voltage)
    renderer.history = history
    frame = renderer.render()
    assert frame is not None
    return frame
