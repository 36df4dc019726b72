"""Matplotlib 3D rendering of a pursuit scene, and episodes written to GIF / MP4.

:class:`SceneRenderer` is what the envs use for ``render_mode="rgb_array"`` and ``"human"``: after
every reset/step the env calls :meth:`SceneRenderer.record` with its
:class:`~uav_pursuit_env.world.PursuitWorld`, and :meth:`SceneRenderer.draw` turns the recorded
episode 0 into an RGB frame. The scene shows

* the target (red star) and its trail;
* every chaser (one colour each, labelled ``chaser_i``) with its trail, and its formation slot
  (hollow circle at target + offset, in the chaser's colour);
* the communication links in force, directed: a thin line from the heard agent j to the listener
  i for every ``A[i, j] > 0`` (with bounded neighbour slots, only those in i's slots: the chasers it
  hears), drawn in the listener's colour with a thick "head" near the listener;
* the pinning: dashed red lines from the target to the pinned chasers (``b[i] > 0``), which with
  an onboard seeker are the seekers' lines of sight; with a ground seeker the line of sight from
  the seeker site to the target is drawn dash-dotted (cut at the edge of the view box);
* a title with the scenario name, the time and, for switching topologies, the graph in force.

The view box is centred on the team (target, chasers, slots) with a margin and has one scale on
all three axes (x and y span the same length, z 0.6 of it). Trail points outside the box are hidden.

matplotlib and imageio (the ``viz`` extra) are imported only when rendering is used. Frames are
drawn with the object-oriented API on an Agg canvas, so ``rgb_array`` needs no GUI backend.
"""

from __future__ import annotations

import importlib.util
import math
import os
from collections import deque
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from ..checks import atomic_path, output_file, positive_int
from ..sim import topology as topo
from ..sim.agents import agent_names
from ..scenarios.config import Scenario
from ..sim.sensors import SeekerMode

TARGET_COLOR = "#d62728"
LOS_COLOR = "#555555"
# tab10 without its red, which marks the target
CHASER_COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
                 "#bcbd22", "#17becf")
DPI = 100
MIN_HALF_SPAN = 30.0  # m: smallest half-width of the view box
MARGIN = 0.2  # view box margin, a fraction of the team's extent
Z_RATIO = 0.6  # height of the view box relative to its width (same scale on every axis)
HEAD = (0.62, 0.85)  # where along a link j -> i its thick head (pointing at the listener i) sits
LEGEND_CORNER = 4  # px from the frame's top-left corner to the legend


def _interactive_backend() -> bool:
    """Whether matplotlib's current backend can show windows (false for Agg, pdf, svg, ...)."""
    import matplotlib

    backend = matplotlib.get_backend().lower()
    try:
        from matplotlib.backends import BackendFilter, backend_registry
    except ImportError:  # matplotlib < 3.9
        from matplotlib.rcsetup import non_interactive_bk as non_interactive
    else:
        non_interactive = backend_registry.list_builtin(BackendFilter.NON_INTERACTIVE)
    return backend not in {name.lower() for name in non_interactive}


def _clip_to_box(start: np.ndarray, end: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The end point of segment ``start -> end`` cut where it leaves the box [lo, hi] (``start`` inside)."""
    d = end - start
    s = 1.0
    for k in range(3):
        if d[k] > 0:
            s = min(s, (hi[k] - start[k]) / d[k])
        elif d[k] < 0:
            s = min(s, (lo[k] - start[k]) / d[k])
    return start + max(s, 0.0) * d


def _legend_image(ground: bool, max_height: int, max_width: int) -> np.ndarray:
    """The (static) legend, rendered once as straight RGBA floats in [0, 1], cropped to its box.

    A matplotlib legend is slow to draw and never changes, so :meth:`SceneRenderer.draw` pastes
    this image instead.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    handles = [
        Line2D([], [], marker="*", ms=10, color=TARGET_COLOR, mec="k", mew=0.5, ls="", label="target"),
        Line2D([], [], marker="o", ms=6, color="0.75", mec="k", mew=0.5, ls="", label="chaser (own colour)"),
        Line2D([], [], marker="o", ms=7, mfc="none", mec="k", ls="", label="formation slot"),
        Line2D([], [], color="0.3", lw=0.8, label="link j \u2192 i (i hears j)"),
        Line2D([], [], color=TARGET_COLOR, lw=1.2, ls="--", label="pinned (hears target)"),
    ]
    if ground:
        handles.append(Line2D([], [], color=LOS_COLOR, marker="^", ls="-.", label="ground seeker LOS"))
    fig = Figure(figsize=(2.0, 0.2 * len(handles) + 0.2), dpi=DPI)
    canvas = FigureCanvasAgg(fig)
    fig.patch.set_alpha(0.0)
    fig.legend(handles=handles, loc="center", fontsize=7, framealpha=0.85)
    canvas.draw()
    rgba = np.asarray(canvas.buffer_rgba(), dtype=float) / 255.0
    rows, cols = np.nonzero(rgba[..., 3] > 0)
    rgba = rgba[rows.min(): rows.max() + 1, cols.min(): cols.max() + 1]
    return rgba[: max(max_height, 0), : max(max_width, 0)]


class SceneRenderer:
    """Draws episode 0 of a :class:`~uav_pursuit_env.world.PursuitWorld` as a 3D scene.

    Parameters
    ----------
    scenario:
        The scenario of the worlds that will be recorded (team size, offsets, seeker, topology).
    width, height:
        Frame size in pixels.
    trail_length:
        Number of recorded positions kept in every trail.
    """

    def __init__(self, scenario: Scenario, width: int = 640, height: int = 480, trail_length: int = 200) -> None:
        if not isinstance(scenario, Scenario):
            raise TypeError(f"scenario must be a Scenario, got {type(scenario).__name__}")
        self.scenario = scenario
        self.width = positive_int("width", width)
        self.height = positive_int("height", height)
        self.trail_length = positive_int("trail_length", trail_length)
        if importlib.util.find_spec("matplotlib") is None:
            raise ImportError("rendering needs matplotlib: pip install 'uav-pursuit-env[viz]'")
        self.n = scenario.n_chasers
        self._offsets = np.asarray(scenario.offsets, dtype=float)
        self._ground = scenario.seeker is SeekerMode.GROUND
        self._site = np.asarray(scenario.seeker_site, dtype=float)
        self._target_trail: deque[np.ndarray] = deque(maxlen=self.trail_length)
        self._chaser_trail: deque[np.ndarray] = deque(maxlen=self.trail_length)
        self._latest: tuple[float, np.ndarray, np.ndarray] | None = None  # time, adjacency, pinning
        self._window = None  # pyplot figure of human mode
        self._image = None
        self._fig = None  # the scene's figure, built at the first draw()

    def _build_scene(self) -> None:
        """The figure, its artists and the legend image, which :meth:`draw` updates. Built at the
        first draw, not with the renderer: an env with a render mode records every step but may
        never draw, and importing matplotlib takes about half a second."""
        n = self.n
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        from matplotlib.ticker import MaxNLocator
        from mpl_toolkits.mplot3d.art3d import Line3DCollection

        # +0.5 px: Agg truncates the figure size to whole pixels, and w / DPI * DPI can fall short
        self._fig = Figure(figsize=((self.width + 0.5) / DPI, (self.height + 0.5) / DPI), dpi=DPI)
        self._canvas = FigureCanvasAgg(self._fig)
        self._fig.subplots_adjust(left=0.0, right=1.0, bottom=0.0, top=0.95)
        ax = self._ax = self._fig.add_subplot(projection="3d")
        ax.set_box_aspect((1.0, 1.0, Z_RATIO), zoom=1.1)
        ax.set_xlabel("x [m]", fontsize=8, labelpad=-2)
        ax.set_ylabel("y [m]", fontsize=8, labelpad=-2)
        ax.set_zlabel("z [m]", fontsize=8, labelpad=-4)
        ax.tick_params(labelsize=7, pad=-2)
        for axis in (ax.xaxis, ax.yaxis, ax.zaxis):  # few ticks: tick labels are slow to draw
            axis.set_major_locator(MaxNLocator(nbins=4))
        self._title = self._fig.text(0.5, 0.975, "", ha="center", va="top", fontsize=10)

        colors = [CHASER_COLORS[i % len(CHASER_COLORS)] for i in range(n)]
        self._colors = colors
        empty = ([], [], [])
        # a placeholder segment: add_collection3d autoscales on the segments and rejects none
        # (draw() sets the real segments and the limits)
        placeholder = [np.zeros((2, 3))]
        self._links = Line3DCollection(placeholder, linewidths=0.8, alpha=0.8)
        self._heads = Line3DCollection(placeholder, linewidths=3.0, alpha=0.9)
        self._pins = Line3DCollection(placeholder, colors=TARGET_COLOR, linewidths=1.2, linestyles="--")
        for collection in (self._links, self._heads, self._pins):
            ax.add_collection3d(collection)
        (self._target_path,) = ax.plot(*empty, color=TARGET_COLOR, lw=1.0, alpha=0.7)
        (self._target_dot,) = ax.plot(*empty, marker="*", ms=13, color=TARGET_COLOR, mec="k", mew=0.5, ls="")
        self._chaser_paths = [ax.plot(*empty, color=c, lw=1.0, alpha=0.7)[0] for c in colors]
        self._slot_dots = [ax.plot(*empty, marker="o", ms=8, mfc="none", mec=c, mew=1.3, ls="")[0]
                           for c in colors]
        self._chaser_dots = [ax.plot(*empty, marker="o", ms=6, color=c, mec="k", mew=0.5, ls="")[0]
                             for c in colors]
        label_box = dict(fc="white", ec="none", alpha=0.6, pad=0.5)
        self._labels = [ax.text(0.0, 0.0, 0.0, name, color=c, fontsize=8, bbox=label_box)
                        for name, c in zip(agent_names(n), colors)]
        if self._ground:
            (self._los,) = ax.plot(*empty, color=LOS_COLOR, lw=1.0, ls="-.")
            (self._site_dot,) = ax.plot(*empty, marker="^", ms=8, color=LOS_COLOR, ls="")

        self._legend = _legend_image(self._ground, self.height - LEGEND_CORNER, self.width - LEGEND_CORNER)

    # -- recording -------------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget the recorded episode (trails and latest state)."""
        self._target_trail.clear()
        self._chaser_trail.clear()
        self._latest = None

    def record(self, world: Any) -> None:
        """Copy episode 0 of ``world``: target and chaser positions, and the topology in force."""
        chasers = np.asarray(world.chasers)
        if chasers.ndim != 3 or chasers.shape[1:] != (self.n, 6):
            raise ValueError(
                f"world.chasers must have shape (B, {self.n}, 6) for this scenario, got {chasers.shape}"
            )
        time = np.asarray(world.time, dtype=float)
        adjacency, pinning = world.topology_at(time)
        adjacency = np.array(adjacency[0], dtype=float)
        if getattr(getattr(world, "scenario", None), "neighbor_slots", None) is not None:  # the links heard
            slots = world.neighbour_slots()[0]
            listener, slot = np.nonzero(slots >= 0)
            heard = np.zeros_like(adjacency)
            heard[listener, slots[listener, slot]] = 1.0
            adjacency *= heard
        self._target_trail.append(np.array(world.target[0, :3], dtype=float))
        self._chaser_trail.append(np.array(chasers[0, :, :3], dtype=float))
        self._latest = (float(time[0]), adjacency, np.array(pinning[0], dtype=float))

    @property
    def trails(self) -> tuple[np.ndarray, np.ndarray]:
        """Recorded positions, oldest first: target ``(K, 3)`` and chasers ``(K, N, 3)``."""
        if not self._target_trail:
            return np.zeros((0, 3)), np.zeros((0, self.n, 3))
        return np.stack(self._target_trail), np.stack(self._chaser_trail)

    @property
    def topology(self) -> tuple[np.ndarray, np.ndarray]:
        """Adjacency ``(N, N)`` and pinning ``(N,)`` in force at the last :meth:`record`."""
        if self._latest is None:
            raise RuntimeError("nothing recorded: call record(world) first")
        return self._latest[1].copy(), self._latest[2].copy()

    # -- drawing ---------------------------------------------------------------------------------
    def _view_box(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Box centred on ``points`` with a margin, one scale on every axis (z is Z_RATIO as tall)."""
        lo, hi = points.min(axis=0), points.max(axis=0)
        centre = 0.5 * (lo + hi)
        half_extent = 0.5 * (hi - lo) * (1.0 + MARGIN)
        half = max(MIN_HALF_SPAN, half_extent[0], half_extent[1], half_extent[2] / Z_RATIO)
        half_span = np.array([half, half, Z_RATIO * half])
        return centre - half_span, centre + half_span

    def _title_text(self, t: float) -> str:
        text = f"{self.scenario.name}    t = {t:6.2f} s"
        top = self.scenario.topology
        if isinstance(top, topo.SwitchingTopology):
            text += f"    graph {top.index(t) + 1}/{len(top.topologies)}"
        return text

    def draw(self) -> np.ndarray:
        """The current scene as a ``uint8`` array ``(height, width, 3)``."""
        if self._latest is None:
            raise RuntimeError("nothing recorded: call record(world) after reset/step before draw()")
        if self._fig is None:
            self._build_scene()
        t, adjacency, pinning = self._latest
        target_trail, chaser_trail = self.trails
        target, chasers = target_trail[-1], chaser_trail[-1]
        slots = target + self._offsets
        lo, hi = self._view_box(np.vstack([target[None], chasers, slots]))
        ax = self._ax
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_zlim(lo[2], hi[2])

        def visible(path: np.ndarray) -> np.ndarray:
            path = path.copy()
            path[np.any((path < lo) | (path > hi), axis=-1)] = np.nan
            return path

        self._target_path.set_data_3d(*visible(target_trail).T)
        self._target_dot.set_data_3d(*target[:, None])
        lift = np.array([0.0, 0.0, 0.04 * (hi[2] - lo[2])])
        for i in range(self.n):
            self._chaser_paths[i].set_data_3d(*visible(chaser_trail[:, i]).T)
            self._chaser_dots[i].set_data_3d(*chasers[i][:, None])
            self._slot_dots[i].set_data_3d(*slots[i][:, None])
            self._labels[i].set_position_3d(chasers[i] + lift)

        listeners, heard = np.nonzero(adjacency > 0)
        start, end = chasers[heard], chasers[listeners]
        colors = [self._colors[i] for i in listeners]
        span = (end - start)[:, None, :]
        self._links.set_segments(start[:, None, :] + np.array([0.0, 1.0])[:, None] * span)
        self._links.set_color(colors)
        self._heads.set_segments(start[:, None, :] + np.array(HEAD)[:, None] * span)
        self._heads.set_color(colors)
        pinned = np.flatnonzero(pinning > 0)
        self._pins.set_segments([np.stack([target, chasers[i]]) for i in pinned])
        if self._ground:
            inside = bool(np.all((self._site >= lo) & (self._site <= hi)))
            los_end = _clip_to_box(target, self._site, lo, hi)
            self._los.set_data_3d(*np.stack([target, los_end]).T)
            self._site_dot.set_data_3d(*(self._site[:, None] if inside else np.empty((3, 0))))
        self._title.set_text(self._title_text(t))

        self._canvas.draw()
        frame = np.array(np.asarray(self._canvas.buffer_rgba())[: self.height, : self.width, :3])
        h, w = self._legend.shape[:2]
        alpha = self._legend[..., 3:]
        corner = frame[LEGEND_CORNER: LEGEND_CORNER + h, LEGEND_CORNER: LEGEND_CORNER + w]
        corner[...] = (alpha * 255.0 * self._legend[..., :3] + (1.0 - alpha) * corner + 0.5).astype(np.uint8)
        return frame

    # -- human mode ------------------------------------------------------------------------------
    def show(self, frame: np.ndarray) -> None:
        """Show ``frame`` in a pyplot window (no-op on a non-interactive backend such as Agg).

        Pauses ``scenario.dt`` so that stepping and rendering every step plays roughly in real time.
        """
        if not _interactive_backend():
            return
        import matplotlib.pyplot as plt

        if self._window is None or not plt.fignum_exists(self._window.number):
            self._window = plt.figure(num="uav_pursuit_env", figsize=(self.width / DPI, self.height / DPI), dpi=DPI)
            axes = self._window.add_axes((0.0, 0.0, 1.0, 1.0))
            axes.set_axis_off()
            self._image = axes.imshow(frame)
            plt.show(block=False)
        else:
            self._image.set_data(frame)
        plt.pause(self.scenario.dt)

    def close(self) -> None:
        """Close the human-mode window, if any, and forget the recorded episode."""
        if self._window is not None:
            import matplotlib.pyplot as plt

            plt.close(self._window)
            self._window = self._image = None
        self.reset()


def _frame_stack(frames: Sequence[np.ndarray]) -> np.ndarray:
    """``frames`` as one uint8 array ``(T, H, W, 3)``, or a ValueError naming the bad frame."""
    frames = list(frames)
    if not frames:
        raise ValueError("frames must contain at least one frame, got an empty sequence")
    first = np.asarray(frames[0])
    for k, frame in enumerate(frames):
        arr = np.asarray(frame)
        if arr.dtype != np.uint8 or arr.ndim != 3 or arr.shape[2] != 3 or arr.shape != first.shape:
            raise ValueError(
                f"frames must be uint8 arrays of one shape (H, W, 3); frame {k} has dtype {arr.dtype}, "
                f"shape {arr.shape} (frame 0: {first.shape})"
            )
    return np.stack(frames)


VIDEO_SUFFIXES = (".gif", ".mp4")


def video_path(path: str | os.PathLike, name: str = "path") -> Path:
    """``path`` as a video file that can be written, checked before any frame is drawn: a
    ``.gif`` or ``.mp4`` suffix (MP4 needs the ``imageio-ffmpeg`` package) in an existing,
    writable directory (created by nobody: a missing directory is an error). ``name`` is the
    argument the messages name."""
    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"{name} must be a str or os.PathLike, got {type(path).__name__}")
    path = Path(path)
    if path.suffix.lower() not in VIDEO_SUFFIXES:
        raise ValueError(f"{name} must end with .gif or .mp4, got {str(path)!r}")
    if path.suffix.lower() == ".mp4" and importlib.util.find_spec("imageio_ffmpeg") is None:
        raise RuntimeError(
            f"writing {str(path)!r} as MP4 needs the imageio-ffmpeg package (pip install imageio-ffmpeg); "
            "or save the episode as .gif instead"
        )
    return output_file(name, path)


def save_episode(frames: Sequence[np.ndarray], path: str | os.PathLike, fps: float = 20) -> Path:
    """Write ``frames`` (uint8 ``(H, W, 3)`` each) as an animated GIF or an MP4, by ``path``'s suffix.

    GIF goes through imageio's Pillow plugin (which merges consecutive identical frames into one
    longer frame); MP4 needs the ``imageio-ffmpeg`` package. ``path`` is checked first
    (:func:`video_path`). The video is written to a temporary file beside ``path`` and renamed
    over it (:func:`~uav_pursuit_env.checks.atomic_path`): a failed write leaves an earlier video
    at ``path`` whole. Returns the path written.
    """
    path = video_path(path)
    if isinstance(fps, bool) or not isinstance(fps, (int, float, np.number)) or not (math.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a finite positive number, got {fps!r}")
    stack = _frame_stack(frames)
    with atomic_path(path) as temp:
        if path.suffix.lower() == ".gif":
            import imageio.v3 as iio

            iio.imwrite(temp, stack, extension=".gif", plugin="pillow", duration=1000.0 / fps, loop=0)
        else:
            import imageio.v2 as imageio

            imageio.mimwrite(temp, list(stack), format="FFMPEG", fps=fps)
    return path


def record_episode(
    env: Any,
    policy: Any,
    path: str | os.PathLike,
    seed: int | None = 0,
    max_steps: int | None = None,
) -> Path:
    """Run one episode of a PettingZoo parallel ``env`` and write its frames with :func:`save_episode`.

    ``env`` must have been made with ``render_mode="rgb_array"``. ``policy`` is an object with
    ``act(observations) -> actions`` or a callable ``observations -> actions`` (dicts keyed by
    agent); it is used as given (reset a stateful policy before calling). The episode runs until
    it ends or for ``max_steps`` steps. Frames play at ``env.metadata["render_fps"]`` (default 20).
    ``path`` is checked (:func:`video_path`) before the episode runs. Returns the path written.
    """
    video_path(path)
    if getattr(env, "render_mode", None) != "rgb_array":
        raise ValueError(
            f"env must be created with render_mode='rgb_array', got {getattr(env, 'render_mode', None)!r}"
        )
    act: Callable[[dict], dict]
    if callable(getattr(policy, "act", None)):
        act = policy.act
    elif callable(policy):
        act = policy
    else:
        raise TypeError(f"policy must have an act(observations) method or be callable, got {type(policy).__name__}")
    limit = None if max_steps is None else positive_int("max_steps", max_steps)
    observations, _ = env.reset(seed=seed)
    frames = [env.render()]
    steps = 0
    while env.agents and (limit is None or steps < limit):
        observations, *_ = env.step(act(observations))
        frames.append(env.render())
        steps += 1
    return save_episode(frames, path, fps=env.metadata.get("render_fps", 20))
