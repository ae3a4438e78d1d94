"""Pictures that read at any arena size, and the drawing command lines' error contract.

Marker sizes against a scaled arena, drawing order over a crowd, the progress bar's
total, singular counts, a bad ``MPLBACKEND`` and ``obstacles.py --draw`` without a
display (one ``error:`` line each).
"""

import os
import subprocess
import sys

import numpy as np
import pytest

import config
import flocking_sim as fs
import render
from obstacles import ObstacleEditor

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SIM = os.path.join(ROOT, "flocking_sim.py")
OBSTACLES_PY = os.path.join(ROOT, "obstacles.py")
QUICK = ["--max-time", "0.05", "--robots", "3", "--quiet"]


def background(cfg, n_robots=None) -> render.Background:
    """The Background of ``cfg`` without simulating anything."""
    return render.Background(tuple(cfg.arena), [np.asarray(p, float) for p in cfg.obstacles],
                             np.asarray(cfg.target, float),
                             np.asarray(cfg.route, float).reshape(-1, 2), cfg.radius,
                             cfg.target_tolerance, n_robots or cfg.robots, cfg.strategy)


def drawn_scene(bg, size=render.DEFAULT_SIZE):
    fig = render.make_figure(size)
    scene = render.Scene(fig.axes[0], bg)
    scene.init()
    return fig, scene


def landmarks_and_star(scene):
    """The landmark markers' Line2D and the target star's Line2D."""
    lines = {line.get_marker(): line for line in scene.ax.lines}
    return lines["D"], lines["*"]


def metres(points: float, ax) -> float:
    """A size in points as metres of data on ``ax``."""
    px_per_m = ax.transData.transform((1.0, 0.0))[0] - ax.transData.transform((0.0, 0.0))[0]
    return points * ax.figure.dpi / 72.0 / px_per_m


# --------------------------------------------------------------------------------------
# Marker sizes follow the arena
# --------------------------------------------------------------------------------------
def test_default_arena_keeps_its_marker_sizes():
    fig, scene = drawn_scene(background(config.load_config()))
    landmarks, star = landmarks_and_star(scene)
    circle = scene.target_artists[-1]
    assert (landmarks.get_markersize(), star.get_markersize()) == (7, 14)
    assert circle.get_linestyle() == ":" and circle.get_linewidth() == pytest.approx(1.4)


def test_scaled_arena_markers_do_not_dwarf_robots_or_hide_the_target_circle():
    cfg = config.load_config(overrides=config.scaled_overrides(1000))   # an 88 m arena
    fig, scene = drawn_scene(background(cfg))
    ax = scene.ax
    landmarks, star = landmarks_and_star(scene)
    robot = 2 * cfg.radius
    assert metres(landmarks.get_markersize(), ax) <= 2 * robot
    # The star fits well inside the tolerance circle, so the circle shows round it.
    assert metres(star.get_markersize(), ax) <= 0.6 * 2 * cfg.target_tolerance
    assert star.get_markersize() >= 2          # still there to see [pt]


def test_a_zero_tolerance_keeps_the_star():
    bg = background(config.load_config())
    fig, scene = drawn_scene(render.Background(**{**vars(bg), "target_tolerance": 0.0}))
    assert landmarks_and_star(scene)[1].get_markersize() == 14
    assert len(scene.target_artists) == 1                # no circle of radius 0


def test_marker_scale_is_one_up_to_ten_metres_then_falls_to_its_floor():
    assert render.marker_scale((0, 10, 0, 10)) == 1.0
    assert render.marker_scale((0, 5, 0, 2)) == 1.0
    assert render.marker_scale((0, 20, 0, 10)) == pytest.approx(0.5)
    assert render.marker_scale((0, 880, 0, 880)) == render.MIN_MARKER_SCALE


# --------------------------------------------------------------------------------------
# Drawing order: the target and the labels over the robots
# --------------------------------------------------------------------------------------
def test_target_and_labels_are_above_the_robots_and_landmarks_below():
    fig, scene = drawn_scene(background(config.load_config()))
    robots = scene.robots.get_zorder()
    landmarks, star = landmarks_and_star(scene)
    assert len(scene.target_artists) == 2           # star and tolerance circle
    assert all(a.get_zorder() > robots for a in scene.target_artists)
    assert all(t.get_zorder() > robots for t in scene.ax.texts)
    assert landmarks.get_zorder() < robots
    # Frames are blitted: what lies above the robots is drawn with them every frame.
    assert all(a in scene.moving_artists() for a in scene.target_artists)


def test_a_robot_on_the_target_does_not_hide_the_star():
    cfg = config.load_config()
    fig, scene = drawn_scene(background(cfg, n_robots=1), size=(300, 300))
    renderer = render.FrameRenderer(fig)
    renderer.reset(scene.moving_artists())
    scene.draw(0.0, np.asarray([cfg.target], float))
    rgb = renderer.rgba()[..., :3].astype(int)
    x, y = fig.axes[0].transData.transform(cfg.target)
    r, g, b = rgb[int(round(fig.bbox.height - y)), int(round(x))]
    assert g > 100 and r < 60                       # star green, not robot red


# --------------------------------------------------------------------------------------
# The progress bar of a simulated video has a total and ends full
# --------------------------------------------------------------------------------------
def test_live_progress_bar_has_the_frame_cap_as_total(tmp_path, capsys):
    cfg = config.load_config(overrides={"robots": 2, "max_time": 0.5})
    runner = fs.Runner(cfg, record=False)
    frames = render.render_run(runner, str(tmp_path / "v.gif"), speed=1.0, fps=10,
                               size=(64, 64))
    k = render.steps_per_frame(1.0, cfg.dt, 10)      # 10 steps per frame
    cap = render.live_frame_cap(runner.max_steps, k)
    assert (k, cap, frames) == (10, 6, 6)
    err = capsys.readouterr().err
    assert "100%" in err and f"{cap}/{cap}" in err


def test_live_frame_cap_counts_the_initial_frame_and_a_short_last_one():
    assert render.live_frame_cap(100, 10) == 11
    assert render.live_frame_cap(101, 10) == 12
    assert render.live_frame_cap(5, 10) == 2


def test_a_run_that_ends_early_ends_its_bar_full(capsys):
    progress = render._Progress(50, "v.gif", quiet=False)
    for t in range(7):
        progress.frame(float(t))
    progress.finish()
    progress.close()
    err = capsys.readouterr().err
    assert "100%" in err and "7/7" in err


# --------------------------------------------------------------------------------------
# Extreme --speed values: an error or a short video, never an overflow
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("frame_dt", [4e-322, 0.0])   # speed 1e-320 or 5e-324 over 25 fps
def test_a_tiny_frame_time_is_refused_not_overflowed(frame_dt):
    with pytest.raises(render.VideoError, match="--speed: .* more than 1,000,000 frames"):
        render.frame_indices(np.array([0.0, 0.05]), frame_dt)


def test_a_huge_speed_films_the_initial_and_the_last_state(tmp_path):
    assert render.steps_per_frame(1e308, 0.01, 25) == render.MAX_STEPS_PER_FRAME
    runner = fs.Runner(config.load_config(overrides={"robots": 2, "max_time": 0.05}),
                       record=False)
    assert render.render_run(runner, str(tmp_path / "v.gif"), speed=1e308, quiet=True,
                             size=(64, 64)) == 2
    assert runner.done


# --------------------------------------------------------------------------------------
# Counts in the right number
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("n, label", [(1, "1 robot"), (3, "3 robots")])
def test_robot_count_label(n, label):
    fig, scene = drawn_scene(background(config.load_config(), n_robots=n))
    assert label in [t.get_text() for t in scene.ax.texts]


def test_editor_counts_in_the_right_number(tmp_path):
    plt = render.pyplot()
    fig, ax = plt.subplots()
    editor = ObstacleEditor(ax, (0, 10, 0, 10), [[1, 1, 1, 1]], str(tmp_path / "s.toml"),
                            echo=None)
    assert editor.message == "1 obstacle; polygon mode"
    editor.add_vertex(5.0, 5.0)
    assert editor.message == "1 vertex"
    editor.add_vertex(6.0, 5.0)
    assert editor.message == "2 vertices"


# --------------------------------------------------------------------------------------
# A bad MPLBACKEND: one error line, from every command that draws
# --------------------------------------------------------------------------------------
def run(argv, cwd, backend="Agg", display=False, extra_env=None):
    """Run ``python argv`` in ``cwd`` with MPLBACKEND=backend (None: unset)."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("MPLBACKEND", "PYTHONPATH", "DISPLAY", "WAYLAND_DISPLAY")}
    if backend is not None:
        env["MPLBACKEND"] = backend
    env.update(extra_env or {})
    return subprocess.run([sys.executable, *argv], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=120)


def one_error(proc, *expect, code=2):
    """The command failed with ``code`` and exactly one ``error:`` line holding ``expect``."""
    lines = proc.stderr.splitlines()
    assert proc.returncode == code, proc.stderr
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    assert "Traceback" not in proc.stderr + proc.stdout
    for part in expect:
        assert part in lines[0], lines[0]
    return lines[0]


def test_render_imports_and_pictures_refuse_an_unknown_backend(tmp_path):
    code = ("import render, config\n"
            "try:\n"
            "    render.pyplot()\n"
            "except config.ConfigError as exc:\n"
            "    print(exc)\n")
    proc = run(["-c", code], ROOT, backend="nosuch")
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    assert proc.stdout.startswith("MPLBACKEND: 'nosuch' is not a matplotlib backend")


@pytest.mark.parametrize("output", [["--no-video", "--snapshot", "x.png"],
                                    ["--output", "v.gif"]])
def test_flocking_sim_refuses_an_unknown_backend_before_simulating(tmp_path, output):
    proc = run([SIM, *output, *QUICK], tmp_path, backend="nosuch")
    one_error(proc, "MPLBACKEND", "'nosuch'")
    assert os.listdir(tmp_path) == []


def test_pyplot_names_a_backend_that_cannot_be_loaded(tmp_path):
    code = ("import render, config\n"
            "try:\n"
            "    render.pyplot()\n"
            "except config.ConfigError as exc:\n"
            "    print(exc)\n"
            "print(render.pyplot('Agg').get_backend())\n")
    proc = run(["-c", code], ROOT, backend="module://no_such_backend")
    assert proc.returncode == 0, proc.stderr
    first, second = proc.stdout.splitlines()
    assert first.startswith("MPLBACKEND: 'module://no_such_backend' cannot be loaded")
    assert second == "Agg"                 # an explicit backend still works


# --------------------------------------------------------------------------------------
# obstacles.py --draw: one error line without a display, notes only when it opens
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("backend", [None, "Agg"])
@pytest.mark.parametrize("content", [None, "robots = 5\n"])
def test_draw_without_a_display_is_one_error_line(tmp_path, backend, content):
    if content is not None:
        (tmp_path / "s.toml").write_text(content)
    before = sorted(os.listdir(tmp_path))
    proc = run([OBSTACLES_PY, "--draw", "s.toml"], tmp_path, backend=backend)
    one_error(proc, "--draw", "interactive display")
    assert sorted(os.listdir(tmp_path)) == before


def test_draw_names_the_backend_that_asked_for_a_window(tmp_path):
    proc = run([OBSTACLES_PY, "--draw", "s.toml"], tmp_path, backend="tkagg")
    one_error(proc, "--draw", "MPLBACKEND='tkagg'")


@pytest.mark.parametrize("backend, expect", [("nosuch", ("MPLBACKEND", "'nosuch'")),
                                             ("module://no_such_backend",
                                              ("MPLBACKEND", "cannot be loaded"))])
def test_draw_with_a_bad_backend_is_one_error_line(tmp_path, backend, expect):
    one_error(run([OBSTACLES_PY, "--draw", "s.toml"], tmp_path, backend=backend), *expect)


@pytest.mark.parametrize("path, expect", [("", ("--draw", "empty")),
                                          ("no/such/dir/s.toml",
                                           ("no/such/dir/s.toml", "does not exist"))])
def test_draw_checks_the_path_before_opening(tmp_path, path, expect):
    one_error(run([OBSTACLES_PY, "--draw", path], tmp_path), *expect)
    assert os.listdir(tmp_path) == []


# A stand-in GUI backend: its window "opens" (show) and closes at once, or the user
# presses Ctrl-C in the terminal while it is open.
FAKE_GUI = '''
import os
from matplotlib.backend_bases import FigureManagerBase
from matplotlib.backends.backend_agg import FigureCanvasAgg


class FigureManager(FigureManagerBase):
    @classmethod
    def pyplot_show(cls, *, block=None):
        print("window shown", flush=True)
        if os.environ.get("FAKE_GUI") == "interrupt":
            raise KeyboardInterrupt


class FigureCanvas(FigureCanvasAgg):
    manager_class = FigureManager
'''


def fake_gui_env(tmp_path, action="close"):
    (tmp_path / "fake_gui.py").write_text(FAKE_GUI)
    return {"PYTHONPATH": str(tmp_path), "FAKE_GUI": action}


def test_draw_prints_its_note_when_the_window_opens(tmp_path):
    work = tmp_path / "work"
    work.mkdir()
    proc = run([OBSTACLES_PY, "--draw", "new.toml"], work, backend="module://fake_gui",
               extra_env=fake_gui_env(tmp_path))
    assert proc.returncode == 0, proc.stderr
    assert "window shown" in proc.stdout
    assert "new.toml does not exist yet: 'w' creates it" in proc.stderr


def test_ctrl_c_in_the_editor_is_one_line(tmp_path):
    work = tmp_path / "work"
    work.mkdir()
    proc = run([OBSTACLES_PY, "--draw", "new.toml"], work, backend="module://fake_gui",
               extra_env=fake_gui_env(tmp_path, "interrupt"))
    assert "window shown" in proc.stdout
    assert proc.returncode == 130
    assert proc.stderr.splitlines()[-1] == "error: interrupted"
    assert "Traceback" not in proc.stderr
    assert os.listdir(work) == []
