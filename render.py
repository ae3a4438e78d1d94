"""Video of a run: ``matplotlib.animation.FuncAnimation`` to MP4 (ffmpeg) or GIF (Pillow).

Built the paper's way (Section III): ``init()`` draws the background once (arena
boundary black, obstacles blue, grid, route landmarks and target) and ``update()``
advances the simulation by a few steps and moves the robots, red discs at their
true radius, one collection updated in place. Drawing only reads states or a
recorded trajectory. Figures get Agg canvases of their own (no display, no pyplot
state; :func:`pyplot` is for the command lines that use pyplot), and frames stream
to the writer one at a time, so a long video never sits in memory.

    render.check_output("flocking.mp4")            # before simulating
    render.render_run(runner, "flocking.mp4")      # simulate and film
    render.render_replay(traj, "replay.gif")       # film a saved trajectory

MP4 is H.264, yuv420p, even pixel sizes (browsers play it), through the system's
ffmpeg if it has an H.264 encoder, else the ``imageio-ffmpeg`` package's.
"""

from __future__ import annotations

import functools
import logging
import math
import numbers
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass

import numpy as np


def _import_matplotlib():
    """Import matplotlib whatever ``MPLBACKEND`` says, and return it.

    matplotlib's import raises ValueError when ``MPLBACKEND`` names no backend; this
    module never uses that backend, so the variable is hidden during the import and
    applied afterwards if valid (an invalid one is :func:`check_backend`'s to report).
    """
    if "matplotlib" in sys.modules:
        return sys.modules["matplotlib"]
    name = os.environ.pop("MPLBACKEND", None)
    try:
        import matplotlib
    finally:
        if name is not None:
            os.environ["MPLBACKEND"] = name
    if name:
        try:
            matplotlib.rcParams["backend"] = name
        except ValueError:
            pass
    return matplotlib


mpl = _import_matplotlib()
from matplotlib import animation  # noqa: E402
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.collections import EllipseCollection, LineCollection  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Circle, Patch, Rectangle  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402

from outputs import atomic_write, check_writable  # noqa: E402
from parameters import ConfigError  # noqa: E402
from motion import motion_headings  # noqa: E402
from obstacles import counted, make_patches, split_vertices  # noqa: E402

VIDEO_FORMATS = (".mp4", ".gif")
SNAPSHOT_FORMATS = (".png",)
DEFAULT_SPEED = 6.0          # [simulated s per video s]: a default run (80-150 s) -> 13-25 s
DEFAULT_FPS = 25             # [frames per video s]
DEFAULT_SIZE = (800, 800)    # [px] width, height; made even for H.264
DPI = 100                    # [px per inch] only relates figure inches to pixels
GIF_MAX_FPS = 50             # GIF delays are in 1/100 s; browsers slow down faster GIFs

# The paper's colours: obstacles blue, robots red, boundaries black.
ROBOT_COLOUR = "red"
ROBOT_EDGE = "darkred"
HEADING_COLOUR = "white"     # the tick from a robot's centre to its edge
BOUNDARY_COLOUR = "black"
ROUTE_COLOUR = "0.45"
LANDMARK_COLOUR = "darkorange"
TARGET_COLOUR = "green"
ROUTE_STRATEGIES = ("reactive", "waypoints")  # strategies that follow cfg.route

# Drawing order, bottom to top: the target and the labels stay visible over a crowd.
Z_OBSTACLES, Z_ROUTE, Z_ROBOTS, Z_TARGET, Z_LABELS = 2, 3, 4, 5, 6

# Markers and thin lines (landmarks, target, route) keep their size in metres beyond a
# 10 m arena, as the true-size robots and obstacles do, so a big arena reads like the
# default one; never below MIN_MARKER_SCALE of their size, so they stay visible.
MARKER_ARENA = 10.0          # [m] arena side up to which markers have their nominal size
MIN_MARKER_SCALE = 0.3


class VideoError(ConfigError):
    """A video or snapshot cannot be written as asked; the message says why and what to do."""


# --------------------------------------------------------------------------------------
# The matplotlib backend, for every command line that draws
# --------------------------------------------------------------------------------------
def check_backend() -> None:
    """Raise :class:`ConfigError` naming ``MPLBACKEND`` unless matplotlib accepts the
    name (whether it can be loaded is :func:`pyplot`'s question)."""
    name = os.environ.get("MPLBACKEND")
    if not name:
        return
    from matplotlib import rcsetup

    try:
        rcsetup.validate_backend(name)
    except ValueError:
        raise ConfigError(f"MPLBACKEND: {name!r} is not a matplotlib backend; unset it, or "
                          f"set it to Agg (pictures only) or TkAgg, QtAgg (a window)"
                          ) from None


def pyplot(backend: str | None = None):
    """``matplotlib.pyplot`` with its backend loaded (``backend``, e.g. "Agg", instead
    of ``MPLBACKEND``'s or matplotlib's choice if given). A ConfigError when
    ``MPLBACKEND`` names no backend or the backend cannot be loaded (a ``module://``
    that does not import, a GUI toolkit that is not installed)."""
    check_backend()
    if backend is not None:
        mpl.use(backend)
    import matplotlib.backends
    import matplotlib.pyplot as plt

    name = plt.get_backend()
    if getattr(matplotlib.backends, "backend", None) == name:
        return plt   # loaded; switching again would close open figures (matplotlib < 3.8)
    try:
        plt.switch_backend(name)
    except ImportError as exc:
        where = "MPLBACKEND" if os.environ.get("MPLBACKEND") else "matplotlib backend"
        raise ConfigError(f"{where}: {name!r} cannot be loaded ({exc}); unset MPLBACKEND, "
                          f"or set it to Agg (pictures only) or TkAgg, QtAgg (a window)"
                          ) from None
    return plt


def interactive_backend(backend: str) -> bool:
    """Whether matplotlib's ``backend`` opens windows (``module://`` ones may)."""
    backend = backend.lower()
    try:
        from matplotlib.backends import BackendFilter, backend_registry

        names = backend_registry.list_builtin(BackendFilter.INTERACTIVE)
    except ImportError:  # matplotlib < 3.9
        from matplotlib import rcsetup

        names = rcsetup.interactive_bk
    return backend in {n.lower() for n in names} or backend.startswith("module://")


def window_pyplot(flag: str):
    """``pyplot`` on a backend that opens windows, or a VideoError naming ``flag``."""
    plt = pyplot()
    backend = plt.get_backend()
    if not interactive_backend(backend):
        asked = os.environ.get("MPLBACKEND")
        why = (f" (MPLBACKEND={asked!r} cannot open a window here)"
               if asked and asked.lower() != backend.lower() else "")
        raise VideoError(f"{flag} needs an interactive display, but matplotlib uses the "
                         f"{backend!r} backend{why}; run it on a desktop (or set "
                         f"MPLBACKEND=TkAgg or QtAgg)")
    return plt


# --------------------------------------------------------------------------------------
# Output checks and ffmpeg
# --------------------------------------------------------------------------------------
def _check_file(path: str, what: str, formats: tuple) -> str:
    """Check ``MPLBACKEND``, the extension of ``path`` and its directory; the extension."""
    check_backend()
    ext = os.path.splitext(str(path))[1].lower()
    if ext not in formats:
        shown = f"'{ext}'" if ext else "(no extension)"
        raise VideoError(f"{path}: unsupported {what} format {shown}; supported: "
                         f"{', '.join(formats)}")
    check_writable(str(path), what, VideoError)
    return ext


def check_output(path: str, ffmpeg: str | None = None) -> None:
    """Raise :class:`VideoError` unless a video can be written to ``path`` (``.mp4`` or
    ``.gif``): the extension, the directory, ``MPLBACKEND`` and, for MP4 without a
    given ``ffmpeg`` path, :func:`find_ffmpeg`. Cheap; call it before simulating."""
    if _check_file(path, "video", VIDEO_FORMATS) == ".mp4" and ffmpeg is None:
        find_ffmpeg()


def check_snapshot(path: str) -> None:
    """Raise :class:`VideoError` unless a snapshot image can be written to ``path``
    (and ``MPLBACKEND`` is valid)."""
    _check_file(path, "snapshot", SNAPSHOT_FORMATS)


def _has_h264_encoder(exe: str) -> bool:
    """Whether ``exe`` lists a software H.264 encoder (hardware ones often fail)."""
    try:
        out = subprocess.run([exe, "-hide_banner", "-encoders"], capture_output=True,
                             text=True, timeout=20).stdout
    except (OSError, subprocess.SubprocessError):
        return False
    return re.search(r"^\s*V\S*\s+(libx264|libopenh264)\s", out, re.MULTILINE) is not None


def _bundled_ffmpeg() -> str:
    import imageio_ffmpeg

    return imageio_ffmpeg.get_ffmpeg_exe()


@functools.lru_cache(maxsize=None)
def find_ffmpeg(which=shutil.which, bundled=_bundled_ffmpeg) -> str:
    """Path of an ffmpeg that can encode H.264: the system's (``which("ffmpeg")``),
    else imageio-ffmpeg's (``bundled()``, which raises ImportError without the
    package, RuntimeError without a binary); a :class:`VideoError` saying how to fix
    it when there is none."""
    system = which("ffmpeg")
    if system and _has_h264_encoder(system):
        return system
    try:
        return bundled()
    except ImportError:
        why = ("the system ffmpeg has no H.264 encoder" if system
               else "no ffmpeg on PATH")
        raise VideoError(f"cannot write MP4: {why} and the imageio-ffmpeg package is not "
                         f"installed; fix: pip install imageio-ffmpeg (or write a .gif)"
                         ) from None
    except RuntimeError as exc:
        raise VideoError(f"cannot write MP4: imageio-ffmpeg found no ffmpeg binary ({exc}); "
                         f"fix: pip install --force-reinstall imageio-ffmpeg (or write a "
                         f".gif)") from None


MAX_FRAMES = 1_000_000   # more frames than this is surely a mistaken --speed
MAX_STEPS_PER_FRAME = 10**15   # beyond any run's step count: one frame for the whole run
SIGNAL_GRACE = 0.5       # [s] after ffmpeg dies of a signal, for a Ctrl-C to reach Python


def steps_per_frame(speed: float, dt: float, fps: int) -> int:
    """Steps between two frames, ``speed / (fps * dt)`` for ``speed`` simulated seconds
    per video second, at least 1 and at most ``MAX_STEPS_PER_FRAME`` (no overflow)."""
    return max(1, int(round(min(speed / (fps * dt), MAX_STEPS_PER_FRAME))))


def check_rates(output, speed, fps) -> tuple[float, int]:
    """``(speed, fps)`` with their defaults, or a VideoError saying which is wrong."""
    speed = DEFAULT_SPEED if speed is None else float(speed)
    if not (math.isfinite(speed) and speed > 0):
        raise VideoError(f"--speed: must be a positive number of simulated seconds per "
                         f"video second, got {speed}")
    fps = DEFAULT_FPS if fps is None else fps
    if isinstance(fps, numbers.Real) and float(fps).is_integer():
        fps = int(fps)
    if not isinstance(fps, int) or fps < 1:
        raise VideoError(f"--fps: must be a positive integer, got {fps}")
    if output is not None and str(output).lower().endswith(".gif") and fps > GIF_MAX_FPS:
        raise VideoError(f"--fps {fps}: a GIF plays at most {GIF_MAX_FPS} fps (delays are in "
                         f"1/100 s); use --fps {GIF_MAX_FPS} or less, or write an .mp4")
    return speed, fps


# --------------------------------------------------------------------------------------
# The picture
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Background:
    """What the background shows and the labels need: everything static about a run.

    Attributes
    ----------
    arena : (xmin, xmax, ymin, ymax) float, metres
    polygons : list of (k_i, 2) float arrays, metres, obstacle outlines
    target : (2,) float, metres
    route : (m, 2) float, metres, route points / landmarks (may be empty)
    radius : float, metres, robot body radius
    target_tolerance : float, metres
    n_robots : int
    strategy : str ("none": no task, so no target is drawn)
    boundary : str, "walls" or "periodic" (a wrap-around arena: its edge dashed)
    """

    arena: tuple
    polygons: list
    target: np.ndarray
    route: np.ndarray
    radius: float
    target_tolerance: float
    n_robots: int
    strategy: str
    boundary: str = "walls"

    @classmethod
    def from_runner(cls, runner) -> "Background":
        cfg, world = runner.cfg, runner.world
        return cls(tuple(float(v) for v in world.arena),
                   [np.asarray(p, dtype=float) for p in world.obstacles.polygons],
                   np.asarray(world.target, dtype=float),
                   np.asarray(cfg.route, dtype=float).reshape(-1, 2),
                   float(cfg.radius), float(cfg.target_tolerance), int(cfg.robots),
                   str(cfg.strategy), str(cfg.boundary))

    @classmethod
    def from_trajectory(cls, traj: dict) -> "Background":
        route = traj.get("route", np.zeros((0, 2)))
        return cls(tuple(float(v) for v in traj["bounds"]),
                   split_vertices(np.asarray(traj["obstacle_vertices"], dtype=float),
                                  np.asarray(traj["obstacle_sizes"], dtype=np.int64)),
                   np.asarray(traj["target"], dtype=float),
                   np.asarray(route, dtype=float).reshape(-1, 2),
                   float(traj["radius"]),
                   float(traj.get("target_tolerance", math.nan)),
                   int(np.shape(traj["positions"])[1]),
                   str(traj.get("strategy", "unknown")), str(traj.get("boundary", "walls")))


def marker_scale(arena) -> float:
    """Factor on marker sizes and line widths for ``arena`` (xmin, xmax, ymin, ymax), m:
    ``MARKER_ARENA / side``, at most 1 and at least ``MIN_MARKER_SCALE``."""
    xmin, xmax, ymin, ymax = arena
    side = max(xmax - xmin, ymax - ymin)
    return float(np.clip(MARKER_ARENA / side, MIN_MARKER_SCALE, 1.0))


class Scene:
    """One run drawn on one Axes: ``init()`` draws the background, ``draw()`` a moment.

    Parameters
    ----------
    ax : matplotlib Axes
    background : Background
    fontsize : float, points, of the information labels
    legend : bool, draw a legend of robots, obstacles, landmarks and target
    title : str, optional, prefix of the time label (a panel letter, say)
    moving_obstacles : bool, obstacles move (``draw`` gets their outlines each frame)
    """

    def __init__(self, ax, background: Background, *, fontsize: float = 11,
                 legend: bool = True, title: str | None = None,
                 moving_obstacles: bool = False):
        self.ax = ax
        self.moving_obstacles = moving_obstacles
        self.bg = background
        self.fontsize = fontsize
        self.legend = legend
        self.title = title
        self.robots = None
        self.obstacle_patches = []
        self.target_artists = []
        self.task = True
        self.legend_handles = []

    def init(self) -> list:
        """Draw the background and create the moving artists; returns the artists."""
        ax, bg = self.ax, self.bg
        ax.clear()
        xmin, xmax, ymin, ymax = bg.arena
        pad = 0.02 * max(xmax - xmin, ymax - ymin)
        ax.set_xlim(xmin - pad, xmax + pad)
        ax.set_ylim(ymin - pad, ymax + pad)
        ax.set_aspect("equal", adjustable="box")
        ax.xaxis.set_major_locator(MaxNLocator(nbins=10, steps=[1, 2, 2.5, 5, 10]))
        ax.yaxis.set_major_locator(MaxNLocator(nbins=10, steps=[1, 2, 2.5, 5, 10]))
        ax.set_axisbelow(True)
        ax.grid(True, color="0.85", linewidth=0.7)
        ax.tick_params(labelsize=self.fontsize - 2)
        ax.set_xlabel("x [m]", fontsize=self.fontsize - 1, labelpad=2)
        ax.set_ylabel("y [m]", fontsize=self.fontsize - 1, labelpad=2)
        wraps = bg.boundary == "periodic"
        ax.add_patch(Rectangle((xmin, ymin), xmax - xmin, ymax - ymin, fill=False,
                               edgecolor=BOUNDARY_COLOUR, linewidth=1.2 if wraps else 2.0,
                               linestyle=(0, (6, 4)) if wraps else "-", zorder=Z_ROUTE))
        self.obstacle_patches = make_patches(bg.polygons)
        for patch in self.obstacle_patches:
            patch.set_zorder(Z_OBSTACLES)
            ax.add_patch(patch)
        scale = marker_scale(bg.arena)
        handles = [Line2D([], [], linestyle="none", marker="o", markersize=7,
                          markerfacecolor=ROBOT_COLOUR, markeredgecolor=ROBOT_EDGE,
                          label=f"robot (r = {bg.radius:g} m, to scale)")]
        if len(bg.polygons):        # an arena without obstacles shows no such entry
            handles.append(Patch(facecolor="blue", alpha=0.85, label="obstacle"))
        if bg.strategy in ROUTE_STRATEGIES and len(bg.route):
            path = np.vstack([bg.route, bg.target])
            ax.plot(path[:, 0], path[:, 1], linestyle="--", linewidth=1.2 * scale,
                    color=ROUTE_COLOUR, zorder=Z_ROUTE)
            ax.plot(bg.route[:, 0], bg.route[:, 1], linestyle="none", marker="D",
                    markersize=7 * scale, markerfacecolor=LANDMARK_COLOUR,
                    markeredgecolor="black", markeredgewidth=0.6 * scale, zorder=Z_ROUTE)
            kind = "landmark" if bg.strategy == "reactive" else "waypoint"
            handles.append(Line2D([], [], linestyle="--", color=ROUTE_COLOUR, marker="D",
                                  markerfacecolor=LANDMARK_COLOUR, markeredgecolor="black",
                                  markeredgewidth=0.6, label=f"route, {kind}s"))
        if wraps:
            handles.append(Line2D([], [], color=BOUNDARY_COLOUR, linewidth=1.2,
                                  linestyle=(0, (6, 4)), label="edge (wraps around)"))
        self.target_artists = []
        self.task = bg.strategy != "none"
        if self.task:
            self._draw_target(ax, bg, scale, handles)
        self.legend_handles = handles
        if self.legend:
            ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.075),
                      ncol=len(handles), frameon=False, fontsize=self.fontsize - 2,
                      handletextpad=0.4, columnspacing=1.4, borderaxespad=0.0)
        # Robots: one collection of true-size discs (diameter 2 r in data units).
        diameter = 2.0 * bg.radius
        self.robots = EllipseCollection(
            widths=np.full(bg.n_robots, diameter), heights=np.full(bg.n_robots, diameter),
            angles=np.zeros(bg.n_robots), units="xy", offsets=np.zeros((bg.n_robots, 2)),
            offset_transform=ax.transData, facecolors=ROBOT_COLOUR, edgecolors=ROBOT_EDGE,
            linewidths=0.5, zorder=Z_ROBOTS)
        ax.add_collection(self.robots)
        # Each robot's heading: a tick from its centre to its edge.
        self.ticks = LineCollection(np.zeros((bg.n_robots, 2, 2)), colors=HEADING_COLOUR,
                                    linewidths=1.2, zorder=Z_ROBOTS)
        ax.add_collection(self.ticks)
        # Labels above the plot: time and task status on the left, who and how on
        # the right; two short lines each so nothing overlaps even in small panels.
        size = self.fontsize
        upper, lower = 1.062, 1.014
        label = {"transform": ax.transAxes, "va": "bottom", "zorder": Z_LABELS}
        ax.text(1.0, upper, counted(bg.n_robots, "robot", "robots"), ha="right",
                fontsize=size, **label)
        ax.text(1.0, lower, f"strategy: {bg.strategy}", ha="right", fontsize=size, **label)
        self.time_label = ax.text(0.0, upper, "", ha="left", fontsize=size + 1,
                                  fontweight="bold", **label)
        self.status_label = ax.text(0.0, lower, "", ha="left", fontsize=size, **label)
        return [self.robots, self.ticks, self.time_label, self.status_label,
                *self.obstacle_patches]

    def _draw_target(self, ax, bg, scale: float, handles: list) -> None:
        """The target over the robots; the circle is its true tolerance, over a star
        small enough to leave the circle visible."""
        ax.apply_aspect()
        (x0, _), (x1, _) = ax.transData.transform([(0.0, 0.0), (1.0, 0.0)])
        ring = bg.target_tolerance * (float(x1 - x0) * 72.0 / ax.figure.dpi)  # [pt]; NaN: none
        has_ring = math.isfinite(ring) and ring > 0
        star_size = min(14 * scale, 1.2 * ring) if has_ring else 14 * scale
        (star,) = ax.plot(*bg.target, linestyle="none", marker="*", markersize=star_size,
                          markerfacecolor=TARGET_COLOUR, markeredgecolor="black",
                          markeredgewidth=0.6 * scale, zorder=Z_TARGET)
        self.target_artists = [star]
        if has_ring:
            # A dotted ring a few points across would show only a few dots.
            self.target_artists.append(ax.add_patch(Circle(
                bg.target, bg.target_tolerance, fill=False, linestyle=":" if ring > 6 else "-",
                linewidth=1.4 * max(scale, 0.6), edgecolor=TARGET_COLOUR, zorder=Z_TARGET)))
        handles.append(Line2D([], [], linestyle="none", marker="*", markersize=12,
                              markerfacecolor=TARGET_COLOUR, markeredgecolor="black",
                              markeredgewidth=0.6, label="target"))

    def moving_artists(self) -> list:
        """Artists drawn every frame: those that change and the target above the robots;
        everything else is background."""
        moving = [self.robots, self.ticks, self.time_label, self.status_label,
                  *self.target_artists]
        if self.moving_obstacles:
            moving.extend(self.obstacle_patches)
        return moving

    def draw(self, t: float, pos: np.ndarray, arrival: float = math.nan,
             finished: bool = False, polygons=None, headings=None) -> list:
        """Show the swarm at time ``t`` [s] with positions ``pos`` (n, 2), metres.

        ``arrival`` is the task's completion time (NaN if not reached), ``finished``
        whether this is the run's last moment, ``polygons`` the obstacles now if
        they move, ``headings`` (n,) radians each robot's heading, drawn as a tick
        from its centre to its edge (None: no ticks). Returns the artists that changed.
        """
        pos = np.asarray(pos)
        self.robots.set_offsets(pos)
        if headings is None:
            self.ticks.set_segments([])
        else:
            tip = self.bg.radius * np.stack([np.cos(headings), np.sin(headings)], axis=-1)
            self.ticks.set_segments(np.stack([pos, pos + tip], axis=1))
        prefix = f"{self.title}  " if self.title else ""
        self.time_label.set_text(f"{prefix}t = {t:.1f} s")
        reached = math.isfinite(arrival) and t >= arrival - 1e-9
        self.status_label.set_text("free flocking (no task)" if not self.task else
                                   f"task: target reached at {arrival:.1f} s" if reached else
                                   f"task: target not reached in {t:.0f} s" if finished else
                                   "task: en route to the target")
        self.status_label.set_color(TARGET_COLOUR if reached else "black")
        changed = [self.robots, self.ticks, self.time_label, self.status_label]
        if polygons is not None:
            for patch, poly in zip(self.obstacle_patches, polygons):
                patch.set_xy(np.asarray(poly))
            changed.extend(self.obstacle_patches)
        return changed


class _FrameCanvas(FigureCanvasAgg):
    """Agg canvas whose ``draw_idle`` (a full redraw, which ``FuncAnimation.save`` asks
    after every ``update()``) does nothing: :class:`FrameRenderer` draws the frames."""

    def draw_idle(self, *args, **kwargs):
        pass


def make_figure(size=DEFAULT_SIZE) -> Figure:
    """A headless figure of ``size`` (width, height) pixels with one Axes for a Scene."""
    w, h = size
    fig = Figure(figsize=(w / DPI, h / DPI), dpi=DPI, facecolor="white")
    _FrameCanvas(fig)
    # Room above for two label lines, below for tick labels, x label and the legend.
    fig.add_axes([0.085, 0.105, 0.895, 0.815])
    return fig


# --------------------------------------------------------------------------------------
# Fast frames: the background once, then only what moves
# --------------------------------------------------------------------------------------
class FrameRenderer:
    """Renders frames of a figure whose background never changes (blitting): the first
    frame draws the figure without the ``moving`` artists and keeps that picture;
    every frame restores it and draws only those. Anything else must stay as drawn."""

    def __init__(self, fig, moving=()):
        self.fig = fig
        self.reset(moving)

    def reset(self, moving) -> None:
        """Forget the background; ``moving`` is the list of artists drawn every frame."""
        self.moving = sorted(moving, key=lambda a: a.get_zorder())
        self._background = None

    def rgba(self) -> np.ndarray:
        """The current frame, (height, width, 4) uint8, a view valid until the next call."""
        canvas = self.fig.canvas
        if self._background is None:
            # Hidden, not "animated": a canvas that is saving draws animated artists.
            for artist in self.moving:
                artist.set_visible(False)
            try:
                canvas.draw()
            finally:
                for artist in self.moving:
                    artist.set_visible(True)
            self._background = canvas.copy_from_bbox(self.fig.bbox)
        else:
            canvas.restore_region(self._background)
        renderer = canvas.get_renderer()
        for artist in self.moving:
            artist.draw(renderer)
        return np.asarray(canvas.buffer_rgba())


class _FedWriter:
    """A movie writer fed by ``frame_source()``, the frame as (height, width, 4) uint8
    RGBA, instead of a full ``savefig``: frames go to the file one at a time."""

    def __init__(self, frame_source, **kwargs):
        super().__init__(**kwargs)
        self.frame_source = frame_source

    def _frame(self) -> np.ndarray:
        rgba = self.frame_source()
        h, w = rgba.shape[:2]
        if (w, h) != tuple(self.frame_size):
            raise VideoError(f"frame is {w} x {h} px but the video is {self.frame_size[0]} x "
                             f"{self.frame_size[1]} px; the figure changed size while rendering")
        return np.ascontiguousarray(rgba)


class PipeFFMpegWriter(_FedWriter, animation.FFMpegWriter):
    """matplotlib's FFMpegWriter, frames piped to ffmpeg's stdin."""

    def grab_frame(self, **savefig_kwargs):
        self._proc.stdin.write(memoryview(self._frame()).cast("B"))


class StreamingGifWriter(_FedWriter, animation.AbstractMovieWriter):
    """GIF writer (Pillow) that encodes each frame as it arrives and keeps only one.

    matplotlib's ``PillowWriter`` (and Pillow's own ``save_all``) hold every frame
    until the end; this writer takes a global palette from the first frame, maps
    later frames onto it and writes only the rectangle that changed, so memory
    stays flat and files stay small.
    """

    def setup(self, fig, outfile, dpi=None):
        super().setup(fig, outfile, dpi=dpi)
        self._file = open(outfile, "wb")
        self._palette = None
        self._previous = None
        self._count = 0

    def grab_frame(self, **savefig_kwargs):
        from PIL import GifImagePlugin, Image

        rgb = Image.frombuffer("RGBA", self.frame_size, self._frame(), "raw", "RGBA", 0,
                               1).convert("RGB")
        # Delays are whole hundredths of a second, spread so the average rate is fps.
        i = self._count
        delay = 10 * (round(100 * (i + 1) / self.fps) - round(100 * i / self.fps))
        if self._palette is None:
            frame = rgb.quantize(256, method=Image.Quantize.FASTOCTREE,
                                 dither=Image.Dither.NONE)
            header, _ = GifImagePlugin.getheader(frame, info={"loop": 0, "duration": delay})
            self._file.write(b"".join(header))
            self._palette = frame
            box = (0, 0, *frame.size)
        else:
            frame = rgb.quantize(palette=self._palette, dither=Image.Dither.NONE)
            box = _changed_box(np.asarray(frame), self._previous)
        self._previous = np.asarray(frame)
        crop = frame if box == (0, 0, *frame.size) else frame.crop(box)
        self._file.write(b"".join(GifImagePlugin.getdata(crop, box[:2], duration=delay)))
        self._count += 1

    def finish(self):
        try:
            if self._count:
                self._file.write(b";")  # GIF trailer
        finally:
            self._file.close()


def _changed_box(now: np.ndarray, before: np.ndarray) -> tuple:
    """Bounding box (left, top, right, bottom) of pixels that differ; 1 px if none."""
    diff = now != before
    rows = np.flatnonzero(diff.any(axis=1))
    if not len(rows):  # unchanged: a 1-pixel frame keeps the frame count and timing
        return (0, 0, 1, 1)
    cols = np.flatnonzero(diff[rows[0]:rows[-1] + 1].any(axis=0))
    return (int(cols[0]), int(rows[0]), int(cols[-1]) + 1, int(rows[-1]) + 1)


# --------------------------------------------------------------------------------------
# Frames: what FuncAnimation's init() and update() do
# --------------------------------------------------------------------------------------
class _Progress:
    """A tqdm bar of frames on stderr (silent when quiet) showing simulated time.

    ``total`` is the frame count, or for a live run the most frames it can take (to
    the time cap ``cap``, s); a run that reaches its target sooner ends the bar full
    (:meth:`finish`).
    """

    def __init__(self, total: int | None, label: str, quiet: bool, on_frame=None,
                 cap: float | None = None):
        from tqdm import tqdm

        self.on_frame = on_frame
        self.count = 0
        self.cap = cap
        interactive = hasattr(sys.stderr, "isatty") and sys.stderr.isatty()
        self.bar = tqdm(total=total, desc=label, unit="frame", file=sys.stderr,
                        disable=quiet, dynamic_ncols=True, leave=True,
                        mininterval=0.1 if interactive else 5.0)

    def frame(self, t: float) -> None:
        self.count += 1
        if not self.bar.disable:
            cap = f" of at most {self.cap:.0f} s" if self.cap else ""
            self.bar.set_postfix_str(f"t={t:.1f} s{cap}", refresh=False)
            self.bar.update(1)
        if self.on_frame is not None:
            self.on_frame(t)

    def finish(self) -> None:
        """The last frame is done: the bar ends full, even short of its total."""
        self.bar.total = self.bar.n
        self.bar.refresh()

    def close(self) -> None:
        self.bar.close()


class _Frames:
    """FuncAnimation's callbacks: ``init()`` draws ``background`` once on a figure of
    ``size`` px, ``update(frame)`` shows one frame (:meth:`show`). Each frame shown is
    counted by ``progress``; the one nearest ``snapshot_at`` s (else the last) is saved
    as the PNG ``snapshot``."""

    def __init__(self, background: Background, size, moving_obstacles: bool, snapshot,
                 snapshot_at, frame_dt: float, progress: _Progress):
        self.update = None          # set by render_run and render_replay
        self.fig = make_figure(size)
        self.scene = Scene(self.fig.axes[0], background, moving_obstacles=moving_obstacles)
        self.renderer = FrameRenderer(self.fig)
        self.snapshot, self.snapshot_at, self.frame_dt = snapshot, snapshot_at, frame_dt
        self.progress = progress

    def init(self) -> list:
        artists = self.scene.init()
        self.renderer.reset(self.scene.moving_artists())
        return artists

    def show(self, t: float, pos, headings, arrival: float, finished: bool, polygons,
             last: bool) -> list:
        """Draw the moment ``t`` s (:meth:`Scene.draw`); ``last``: the video's last frame."""
        artists = self.scene.draw(t, pos, arrival, finished, polygons, headings)
        at = self.snapshot_at
        if self.snapshot is not None and (
                last or (at is not None and t >= at - 0.5 * self.frame_dt)):
            from PIL import Image

            image = Image.fromarray(np.array(self.renderer.rgba()[..., :3]))
            _atomic_write(self.snapshot, functools.partial(image.save, format="PNG"))
            self.snapshot = None            # saved
        self.progress.frame(t)
        return artists

    def film(self, update, frame_source, output, fps: int, ffmpeg) -> int:
        """Show every frame with ``update(frame)``, streamed to ``output`` through a
        temporary file if given; returns the frame count. ``frame_source`` is
        FuncAnimation's ``frames``: a frame count or a generator function; ``ffmpeg``
        the binary for an MP4 (default :func:`find_ffmpeg`)."""
        self.update = update
        try:
            if output is None:
                self.init()
                for frame in (frame_source() if callable(frame_source)
                              else range(frame_source)):
                    self.update(frame)
            else:
                self._write(frame_source, output, fps, ffmpeg)
            self.progress.finish()
        finally:
            self.progress.close()
        return self.progress.count

    def _write(self, frame_source, output, fps: int, ffmpeg) -> None:
        fig = self.fig
        anim = animation.FuncAnimation(fig, self.update, frames=frame_source,
                                       init_func=self.init, cache_frame_data=False,
                                       repeat=False, interval=1000.0 / fps)
        if output.lower().endswith(".mp4"):
            # yuv420p: browsers reject yuv444p; +faststart: the index first, so a
            # browser starts playing at once.
            writer = PipeFFMpegWriter(self.renderer.rgba, fps=fps, codec="h264",
                                      extra_args=["-pix_fmt", "yuv420p",
                                                  "-movflags", "+faststart"])
            rc = {"animation.ffmpeg_path": ffmpeg or find_ffmpeg()}
        else:
            writer, rc = StreamingGifWriter(self.renderer.rgba, fps=fps), {}

        def write(tmp):
            # matplotlib logs ffmpeg's whole stderr when it fails; the one-line error
            # below (or "interrupted") says it, with ffmpeg's last line.
            log = logging.getLogger("matplotlib.animation")
            log.addFilter(_drop_writer_output)
            try:
                with mpl.rc_context(rc):
                    anim.save(tmp, writer=writer, dpi=fig.dpi)
            except (subprocess.CalledProcessError, BrokenPipeError) as exc:
                if _interrupted(exc):   # Ctrl-C reached ffmpeg too: not an error
                    raise KeyboardInterrupt from None
                if _signalled(exc):
                    # A Ctrl-C that reached ffmpeg first reaches Python meanwhile and
                    # raises KeyboardInterrupt here; a signal sent to ffmpeg alone does not.
                    time.sleep(SIGNAL_GRACE)
                    raise VideoError(f"{output}: ffmpeg was stopped by a signal") from None
                if isinstance(exc, BrokenPipeError):
                    raise VideoError(f"{output}: ffmpeg stopped before the end of the video"
                                     ) from None
                lines = [ln.strip() for ln in str(exc.stderr or "").splitlines() if ln.strip()]
                reason = lines[-1] if lines else f"exit status {exc.returncode}"
                raise VideoError(f"{output}: ffmpeg failed: {reason}") from None
            finally:
                log.removeFilter(_drop_writer_output)

        _atomic_write(output, write)


def live_frame_cap(max_steps: int, k: int) -> int:
    """Most frames a live run takes: the initial state, then one per ``k`` steps (the
    last possibly shorter) up to ``max_steps``."""
    return 1 + -(-max_steps // k)


def frame_indices(t: np.ndarray, frame_dt: float) -> np.ndarray:
    """Indices into recorded times ``t`` (T,) nearest to t0, t0 + dt, ... and the last.

    One index per frame; a trajectory recorded more coarsely than ``frame_dt``
    repeats samples, so the video still plays at the requested speed.
    """
    t = np.asarray(t, dtype=float)
    span = float(t[-1] - t[0])
    if span >= MAX_FRAMES * frame_dt:   # by multiplying: a tiny frame_dt overflows a quotient
        raise VideoError(f"--speed: {span:g} simulated seconds at {frame_dt:g} s per frame "
                         f"is more than {MAX_FRAMES:,} frames; raise --speed")
    count = math.floor(span / frame_dt + 1e-9) + 1
    times = t[0] + frame_dt * np.arange(count)
    if len(t) == 1:
        return np.zeros(1, dtype=np.int64)
    j = np.clip(np.searchsorted(t, times), 1, len(t) - 1)
    j = np.where(np.abs(t[j - 1] - times) <= np.abs(t[j] - times), j - 1, j)
    if j[-1] != len(t) - 1:
        j = np.append(j, len(t) - 1)
    return j


# --------------------------------------------------------------------------------------
# Writing files
# --------------------------------------------------------------------------------------
def _atomic_write(path: str, write) -> None:
    """``write(tmp)`` to a temporary name beside ``path``, then rename; no half files."""
    ext = os.path.splitext(str(path))[1].lower()
    what = "snapshot" if ext in SNAPSHOT_FORMATS else "video"
    atomic_write(path, write, what, VideoError)


def _drop_writer_output(record: logging.LogRecord) -> bool:
    return not str(record.msg).startswith("MovieWriter std")


def _interrupted(exc: BaseException) -> bool:
    """Whether ``exc`` was raised while a KeyboardInterrupt was being handled (the
    writer's cleanup finding ffmpeg dead of the same Ctrl-C)."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__context__
    return False


def _signalled(exc: BaseException) -> bool:
    """Whether ffmpeg stopped because a signal reached it. Ctrl-C reaches the whole
    process group, and on a busy machine ffmpeg can act on it before Python does.
    ffmpeg then exits 255 and, at the log level matplotlib gives it ('error'), says
    nothing ('Exiting normally, received signal N' at louder levels); a 255 with an
    error message is a real failure."""
    if not isinstance(exc, subprocess.CalledProcessError):
        return False
    if exc.returncode not in (255, -signal.SIGINT, -signal.SIGTERM):
        return False
    text = str(exc.stderr or "")
    return not text.strip() or "received signal" in text


def _prepare(output, speed, fps, snapshot, size, ffmpeg):
    if output is not None:
        output = str(output)
        check_output(output, ffmpeg)
    if snapshot is not None:
        snapshot = str(snapshot)
        check_snapshot(snapshot)
    speed, fps = check_rates(output, speed, fps)
    w, h = (int(v) for v in size)
    if w < 16 or h < 16:
        raise VideoError(f"size: {size} is too small, need at least 16 x 16 px")
    return output, speed, fps, snapshot, (w + w % 2, h + h % 2)


def live_headings(state, before: np.ndarray) -> np.ndarray:
    """Each robot's heading to draw, radians (n,): a unicycle's own, else the direction
    of its last move, ``before`` kept for a robot at rest."""
    if state.drive is not None:
        return state.drive.heading
    return motion_headings(np.stack([np.stack([np.cos(before), np.sin(before)], -1),
                                     state.vel]))[1]


def render_run(runner, output, *, speed=None, fps=DEFAULT_FPS, quiet=False, snapshot=None,
               snapshot_at=None, size=DEFAULT_SIZE, on_frame=None, ffmpeg=None) -> int:
    """Simulate ``runner`` to the end while filming it; returns the number of frames.

    Parameters
    ----------
    runner : flocking_sim.Runner, advanced until ``runner.done``; ask
        ``runner.result()`` afterwards
    output : str, ``.mp4`` or ``.gif`` path, or None to write only the snapshot
    speed : float, simulated seconds per video second (default ``DEFAULT_SPEED``);
        a frame every ``steps_per_frame(speed, dt, fps)`` steps
    fps : int, video frames per second
    quiet : bool, no progress bar
    snapshot : str, optional, ``.png`` path of the frame nearest ``snapshot_at``
        seconds (default, or if the run ends sooner: the last frame)
    size : (width, height), pixels, rounded up to even numbers
    on_frame : callable(t), optional, called after each frame with its time [s]
    ffmpeg : str, optional, the ffmpeg binary for an MP4 (default :func:`find_ffmpeg`)
    """
    output, speed, fps, snapshot, size = _prepare(output, speed, fps, snapshot, size, ffmpeg)
    dt = runner.cfg.dt
    k = steps_per_frame(speed, dt, fps)
    moving = bool(getattr(runner.cfg, "moving_obstacles", ()))
    frames = _Frames(Background.from_runner(runner), size, moving, snapshot, snapshot_at,
                     k * dt, _Progress(live_frame_cap(runner.max_steps, k),
                                       os.path.basename(output) if output else "simulating",
                                       quiet, on_frame, cap=runner.max_steps * dt))

    headings = np.zeros(runner.cfg.robots)

    def update(frame: int) -> list:     # k steps further; frame 0 is the initial state
        nonlocal headings
        if frame:
            runner.advance(k)
        s = runner.state
        headings = live_headings(s, headings)
        return frames.show(s.t, s.pos, headings, runner.arrivals[runner.cfg.completion],
                           runner.done, s.obstacles.polygons if moving else None, runner.done)

    def frame_numbers():                # until the run is done: the count is not known
        frame = 0
        yield frame
        while not runner.done:
            frame += 1
            yield frame

    return frames.film(update, frame_numbers, output, fps, ffmpeg)


def render_replay(traj: dict, output, *, speed=None, fps=DEFAULT_FPS, quiet=False,
                  snapshot=None, snapshot_at=None, size=DEFAULT_SIZE, on_frame=None,
                  ffmpeg=None) -> int:
    """Film a recorded trajectory with the look of :func:`render_run`; returns the frames.

    ``traj`` is a trajectory dict (``flocking_sim.load_trajectory`` or
    ``RunResult.trajectory``); frames show the samples nearest to every
    ``speed / fps`` simulated seconds, and the last sample. ``output`` may be None
    to write only the ``snapshot``: the recorded sample nearest ``snapshot_at``. A
    trajectory with ``obstacle_vertices_t`` (T, V, 2) shows its obstacles moving.
    Other parameters as :func:`render_run`.
    """
    output, speed, fps, snapshot, size = _prepare(output, speed, fps, snapshot, size, ffmpeg)
    if output is None and snapshot is None:
        raise VideoError("replay: nothing to write (no video output and no snapshot)")
    t = np.asarray(traj["t"], dtype=float)
    if len(t) == 0:
        raise VideoError("replay: the trajectory has no recorded states")
    frame_dt = speed / fps
    if output is None:  # one picture: the sample nearest snapshot_at, else the last
        pick = len(t) - 1 if snapshot_at is None else int(np.argmin(np.abs(t - snapshot_at)))
        index, snapshot_at, quiet = np.array([pick]), None, True
    else:
        index = frame_indices(t, frame_dt)
    frames, update = _replay_frames(traj, index, frame_dt, size, snapshot, snapshot_at,
                                    _Progress(len(index), os.path.basename(output) if output
                                              else "snapshot", quiet, on_frame))
    return frames.film(update, len(index), output, fps, ffmpeg)


def _replay_frames(traj: dict, index: np.ndarray, frame_dt: float, size, snapshot,
                   snapshot_at, progress: "_Progress"):
    """The :class:`_Frames` of a recorded trajectory and its ``update(frame)``, which
    shows sample ``index[frame]``: what :func:`render_replay` films and :func:`animate`
    returns."""
    t = np.asarray(traj["t"], dtype=float)
    moving = traj.get("obstacle_vertices_t")
    sizes = np.asarray(traj["obstacle_sizes"], dtype=np.int64)
    arrival = float(traj.get("time_to_target", math.nan))
    headings = traj.get("headings")
    if headings is None:                # written before headings were recorded
        headings = motion_headings(np.asarray(traj["velocities"], dtype=float))
    frames = _Frames(Background.from_trajectory(traj), size, moving is not None, snapshot,
                     snapshot_at, frame_dt, progress)

    def update(frame: int) -> list:     # frame i shows sample index[i]
        j = int(index[frame])
        polygons = None if moving is None else split_vertices(np.asarray(moving[j]), sizes)
        return frames.show(float(t[j]), traj["positions"][j], headings[j], arrival,
                           j == len(t) - 1, polygons, frame == len(index) - 1)

    return frames, update


def animate(traj: dict, *, speed=None, fps=DEFAULT_FPS, size=DEFAULT_SIZE):
    """A ``matplotlib.animation.FuncAnimation`` of a recorded trajectory (a
    ``RunResult.trajectory`` or ``flocking_sim.load_trajectory``), with the look of the
    videos: in a notebook, ``HTML(animate(traj).to_jshtml())`` plays it inline.

    ``speed`` simulated seconds per second of animation at ``fps`` frames per second
    (defaults as the videos), ``size`` (width, height) pixels; the frames are the
    samples nearest every ``speed / fps`` simulated seconds, and the last.
    """
    _, speed, fps, _, size = _prepare(None, speed, fps, None, size, None)
    t = np.asarray(traj["t"], dtype=float)
    if len(t) == 0:
        raise VideoError("animate: the trajectory has no recorded states")
    index = frame_indices(t, speed / fps)
    frames, update = _replay_frames(traj, index, speed / fps, size, None, None,
                                    _Progress(len(index), "animate", True))
    frames.update = update
    return animation.FuncAnimation(frames.fig, update, frames=len(index),
                                   init_func=frames.init, interval=1000.0 / fps,
                                   repeat=False, cache_frame_data=False)


# --------------------------------------------------------------------------------------
# A live window
# --------------------------------------------------------------------------------------
LIVE_KEYS = "space: pause or go on; right arrow: one frame (paused); +/-: faster/slower; s: snapshot"


class LiveView:
    """A run shown as it is simulated, in the window of ``fig`` (``--show``).

    Every ``1 / fps`` s of wall time the timer advances the run by ``k`` steps (``speed``
    simulated seconds per second) and redraws the scene of the videos. Keys: space
    pauses and goes on, the right arrow shows one more frame while paused, ``+`` and
    ``-`` double and halve the speed, ``s`` saves the window as
    ``snapshot_<t>s.png`` in the working directory. The timer stops when the run ends.
    ``timer=False`` (tests) leaves the ticking to the caller.
    """

    def __init__(self, runner, fig, *, speed=None, fps=DEFAULT_FPS, timer: bool = True):
        speed, fps = check_rates(None, speed, fps)
        self.runner, self.fig, self.fps = runner, fig, fps
        self.k = steps_per_frame(speed, runner.cfg.dt, fps)
        self.paused = False
        self.saved: list[str] = []
        moving = bool(runner.cfg.moving_obstacles)
        self.moving = moving
        self.scene = Scene(fig.axes[0], Background.from_runner(runner),
                           moving_obstacles=moving, title="")
        self.scene.init()
        self.headings = np.zeros(runner.cfg.robots)
        self._show()
        fig.canvas.mpl_connect("key_press_event", self.on_key)
        self.timer = None
        if timer:
            self.timer = fig.canvas.new_timer(interval=1000.0 / fps)
            self.timer.add_callback(self.tick)
            self.timer.start()

    @property
    def speed(self) -> float:
        """Simulated seconds per second of wall time."""
        return self.k * self.runner.cfg.dt * self.fps

    def _show(self) -> None:
        s, runner = self.runner.state, self.runner
        self.headings = live_headings(s, self.headings)
        self.scene.draw(s.t, s.pos, runner.arrivals[runner.cfg.completion], runner.done,
                        s.obstacles.polygons if self.moving else None, self.headings)
        self.fig.canvas.draw_idle()

    def step(self) -> None:
        """One frame: ``k`` steps further, then the picture."""
        if not self.runner.done:
            self.runner.advance(self.k)
        self._show()
        if self.runner.done and self.timer is not None:
            self.timer.stop()

    def tick(self) -> None:
        """What the timer calls: a frame unless paused."""
        if not self.paused:
            self.step()

    def on_key(self, event) -> None:
        if event.key == " ":
            self.paused = not self.paused
        elif event.key == "right" and self.paused:
            self.step()
        elif event.key == "+":
            self.k *= 2
        elif event.key == "-":
            self.k = max(1, self.k // 2)
        elif event.key == "s":
            path = f"snapshot_{self.runner.state.t:.1f}s.png"
            _atomic_write(path, functools.partial(self.fig.savefig, format="png"))
            self.saved.append(path)
            print(f"wrote {path}", file=sys.stderr)


def show_live(runner, *, speed=None, fps=DEFAULT_FPS) -> "LiveView":
    """Open a window that shows ``runner`` as it simulates (:class:`LiveView`) until
    it is closed; a VideoError without a display."""
    plt = window_pyplot("--show")
    fig, ax = plt.subplots(figsize=(7.5, 8))
    manager = getattr(fig.canvas, "manager", None)
    if manager is not None and getattr(manager, "key_press_handler_id", None) is not None:
        # matplotlib's own keys ('s' saves through a dialog) would clash.
        fig.canvas.mpl_disconnect(manager.key_press_handler_id)
    view = LiveView(runner, fig, speed=speed, fps=fps)     # the canvas holds it weakly
    print(LIVE_KEYS, file=sys.stderr)
    plt.show()
    return view
