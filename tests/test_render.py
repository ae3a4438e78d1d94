"""Video rendering: files read back (frames, size, codec, pixel format), replay, errors."""

import math
import os
import re
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

import config
import flocking_sim as fs
import render

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FPS = 25
SPEED = 6.0               # simulated s per video s -> 24 steps (0.24 s) per frame at dt 0.01
MAX_TIME = 2.0            # s: frames at 0, 0.24, ..., 1.92 and the last state at 2.0
EXPECTED_FRAMES = 1 + math.ceil(MAX_TIME / 0.24)


def small_cfg(**overrides):
    return config.load_config(overrides={"robots": 5, "max_time": MAX_TIME, **overrides})


def probe(path):
    """(codec, pix_fmt, width, height, frames) of a video, read back with ffmpeg."""
    import imageio_ffmpeg

    exe = render.find_ffmpeg()
    info = subprocess.run([exe, "-hide_banner", "-i", str(path)], capture_output=True,
                          text=True).stderr
    m = re.search(r"Video: (\w+).*?, (\w+)(?:\(\w+\))?, (\d+)x(\d+)", info)
    assert m, info
    frames, _ = imageio_ffmpeg.count_frames_and_secs(str(path))
    return m.group(1), m.group(2), int(m.group(3)), int(m.group(4)), frames


def no_leftovers(directory):
    return [f for f in os.listdir(directory) if ".partial-" in f]


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """A short recorded run saved to .npz and loaded back."""
    result = fs.run(small_cfg(), record=True)
    path = tmp_path_factory.mktemp("traj") / "run.npz"
    fs.save_trajectory(str(path), result.trajectory)
    return fs.load_trajectory(str(path))


def test_live_mp4_frames_size_codec_pixel_format(tmp_path):
    out = tmp_path / "run.mp4"
    runner = fs.Runner(small_cfg(), record=False)
    n = render.render_run(runner, str(out), speed=SPEED, fps=FPS, quiet=True, snapshot=None,
                          snapshot_at=None)
    assert runner.done and runner.state.t == pytest.approx(MAX_TIME)
    assert n == EXPECTED_FRAMES
    codec, pix_fmt, w, h, frames = probe(out)
    assert (codec, pix_fmt, w, h, frames) == ("h264", "yuv420p", 800, 800, n)
    assert no_leftovers(tmp_path) == []


def test_live_gif_frames_and_timing(tmp_path):
    out = tmp_path / "run.gif"
    runner = fs.Runner(small_cfg(), record=False)
    n = render.render_run(runner, str(out), speed=SPEED, fps=FPS, quiet=True, snapshot=None,
                          snapshot_at=None)
    with Image.open(out) as gif:
        assert gif.size == (800, 800)
        assert gif.n_frames == n == EXPECTED_FRAMES
        durations = []
        for i in range(gif.n_frames):
            gif.seek(i)
            durations.append(gif.info["duration"])
        gif.seek(n - 1)
        last = np.asarray(gif.convert("RGB"))
    assert sum(durations) == pytest.approx(1000 * n / FPS, abs=10)
    red = (last[..., 0] > 200) & (last[..., 1] < 60) & (last[..., 2] < 60)
    assert red.sum() > 5 * 50          # five robots of ~13 px diameter are visible


def test_replay_of_saved_trajectory_matches_live_look(tmp_path, recorded):
    out = tmp_path / "replay.mp4"
    n = render.render_replay(recorded, str(out), speed=SPEED, fps=FPS, quiet=True,
                             snapshot=str(tmp_path / "replay_last.png"), snapshot_at=None)
    assert n == EXPECTED_FRAMES
    assert probe(out) == ("h264", "yuv420p", 800, 800, n)
    # The same run filmed live ends on the same picture.
    runner = fs.Runner(small_cfg(), record=False)
    render.render_run(runner, None, speed=SPEED, fps=FPS, quiet=True,
                      snapshot=str(tmp_path / "live_last.png"), snapshot_at=None)
    replay = np.asarray(Image.open(tmp_path / "replay_last.png"))
    live = np.asarray(Image.open(tmp_path / "live_last.png"))
    assert replay.shape == (800, 800, 3)
    assert np.array_equal(replay, live)


def test_replay_snapshot_only_at_a_time(tmp_path, recorded):
    first, last = tmp_path / "early.png", tmp_path / "last.png"
    render.render_replay(recorded, None, speed=SPEED, fps=FPS, quiet=True,
                         snapshot=str(first), snapshot_at=0.0)
    render.render_replay(recorded, None, speed=SPEED, fps=FPS, quiet=True,
                         snapshot=str(last), snapshot_at=None)
    a, b = np.asarray(Image.open(first)), np.asarray(Image.open(last))
    assert a.shape == b.shape == (800, 800, 3)
    assert not np.array_equal(a, b)
    assert no_leftovers(tmp_path) == []


def one_robot_trajectory(pos, radius, polygons_t=None):
    """A two-sample trajectory of one robot at ``pos`` in a 10 m x 10 m arena."""
    traj = {"t": np.array([0.0, 1.0]), "positions": np.array([[pos], [pos]], dtype=float),
            "velocities": np.zeros((2, 1, 2)), "radius": np.array(radius),
            "bounds": np.array([0.0, 10.0, 0.0, 10.0]),
            "obstacle_vertices": np.zeros((0, 2)), "obstacle_sizes": np.zeros(0, np.int64),
            "target": np.array([9.0, 1.0]), "route": np.zeros((0, 2)),
            "strategy": np.array("waypoints"), "target_tolerance": np.array(0.5),
            "seed": np.array(0), "success": np.array(False), "time_to_target": np.array(np.nan)}
    if polygons_t is not None:
        traj["obstacle_vertices"] = polygons_t[0]
        traj["obstacle_sizes"] = np.array([len(polygons_t[0])])
        traj["obstacle_vertices_t"] = polygons_t
    return traj


def red_mask(rgb):
    return (rgb[..., 0] > 150) & (rgb[..., 1] < 90) & (rgb[..., 2] < 90)


@pytest.mark.parametrize("obstacles", [True, False])
def test_the_legend_names_obstacles_only_when_there_are_some(obstacles):
    traj = one_robot_trajectory((5.0, 5.0), 0.2)
    if obstacles:
        traj["obstacle_vertices"] = np.array([[2.0, 2.0], [3.0, 2.0], [3.0, 3.0], [2.0, 3.0]])
        traj["obstacle_sizes"] = np.array([4])
    scene = render.Scene(render.make_figure().axes[0], render.Background.from_trajectory(traj))
    scene.init()
    labels = [h.get_label() for h in scene.legend_handles]
    assert ("obstacle" in labels) == obstacles
    assert labels[0].startswith("robot")


def test_robots_are_drawn_at_true_size():
    radius = 0.5
    traj = one_robot_trajectory((5.0, 5.0), radius)
    fig = render.make_figure()
    scene = render.Scene(fig.axes[0], render.Background.from_trajectory(traj), legend=False)
    renderer = render.FrameRenderer(fig)
    scene.init()
    renderer.reset(scene.moving_artists())
    scene.draw(0.0, traj["positions"][0])
    rgb = renderer.rgba()[..., :3]
    ys, xs = np.nonzero(red_mask(rgb))
    ax = fig.axes[0]
    px_per_m = (ax.transData.transform((1.0, 0.0)) - ax.transData.transform((0.0, 0.0)))[0]
    assert np.ptp(xs) + 1 == pytest.approx(2 * radius * px_per_m, abs=2)
    assert np.ptp(ys) + 1 == pytest.approx(2 * radius * px_per_m, abs=2)
    centre = ax.transData.transform((5.0, 5.0))
    assert xs.mean() == pytest.approx(centre[0], abs=1.5)
    assert (fig.bbox.height - ys.mean()) == pytest.approx(centre[1], abs=1.5)
    assert isinstance(scene.robots, render.EllipseCollection)   # one collection


def blue_at(png, background, points):
    """Whether the pixel of each (x, y) metres in a default-size snapshot is obstacle blue."""
    rgb = np.asarray(Image.open(png)).astype(int)
    fig = render.make_figure()
    render.Scene(fig.axes[0], background).init()
    px = fig.axes[0].transData.transform(np.asarray(points, dtype=float))
    rows = np.round(fig.bbox.height - px[:, 1]).astype(int)
    r, g, b = rgb[rows, np.round(px[:, 0]).astype(int)].T
    return list((b > 150) & (r < 100) & (g < 100))


def test_replay_draws_moving_obstacles_where_the_trajectory_has_them(tmp_path):
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    polygons_t = np.stack([square + (1.0, 1.0), square + (6.0, 1.0)])  # (T, V, 2)
    traj = one_robot_trajectory((5.0, 8.0), 0.105, polygons_t)
    out = tmp_path / "moved.png"
    render.render_replay(traj, None, speed=SPEED, fps=FPS, quiet=True, snapshot=str(out),
                         snapshot_at=None)
    assert blue_at(out, render.Background.from_trajectory(traj),
                   [(6.5, 1.5), (1.5, 1.5)]) == [True, False]


def test_live_video_draws_moving_obstacles_where_they_are(tmp_path):
    cfg = small_cfg(moving_obstacles=[{"index": 0, "rule": "bounce", "velocity": [0.5, 0.0]}])
    runner = fs.Runner(cfg, record=False)
    start = runner.world.obstacles.polygons[0].mean(axis=0)
    out = tmp_path / "moving.png"
    render.render_run(runner, None, speed=SPEED, fps=FPS, quiet=True, snapshot=str(out),
                      snapshot_at=None)
    end = runner.state.obstacles.polygons[0].mean(axis=0)
    assert end[0] - start[0] > 0.5                  # it moved more than half its width
    assert blue_at(out, render.Background.from_runner(runner), [end, start - (0.45, 0)]) \
        == [True, False]


def test_frame_indices_cover_the_run_and_end_on_the_last_sample():
    t = np.arange(0, 201) * 0.01                   # 2 s at dt
    idx = render.frame_indices(t, 0.24)
    assert list(t[idx[:-1]]) == pytest.approx(list(np.arange(9) * 0.24))
    assert idx[-1] == 200
    coarse = np.arange(0, 5) * 0.5                 # recorded every 0.5 s: samples repeat
    assert list(render.frame_indices(coarse, 0.24)) == [0, 0, 1, 1, 2, 2, 3, 3, 4]


def test_steps_per_frame_follows_speed():
    assert render.steps_per_frame(6.0, 0.01, 25) == 24
    assert render.steps_per_frame(0.01, 0.01, 25) == 1


def test_check_output_rejects_unknown_extension_and_missing_directory(tmp_path):
    with pytest.raises(render.VideoError, match=r"\.mp4, \.gif") as err:
        render.check_output(str(tmp_path / "video.avi"))
    assert isinstance(err.value, config.ConfigError)
    with pytest.raises(render.VideoError, match="does not exist"):
        render.check_output(str(tmp_path / "missing" / "video.mp4"))
    render.check_output(str(tmp_path / "video.GIF"))


def _no_package():
    raise ImportError("No module named 'imageio_ffmpeg'")


def _no_binary():
    raise RuntimeError("no ffmpeg exe could be found")


def _encoders_script(path, encoders):
    """An executable at ``path`` that lists ``encoders`` as ``ffmpeg -encoders`` does."""
    path.write_text(f"#!/bin/sh\necho 'Encoders:'\necho '{encoders}'\n")
    path.chmod(0o755)
    return str(path)


@pytest.mark.parametrize("system, bundled, expect", [
    (None, _no_package, ("no ffmpeg on PATH and the imageio-ffmpeg package is not installed",
                         "pip install imageio-ffmpeg")),
    ("mpeg4", _no_package, ("the system ffmpeg has no H.264 encoder and the imageio-ffmpeg",
                            "pip install imageio-ffmpeg")),
    (None, _no_binary, ("imageio-ffmpeg found no ffmpeg binary (no ffmpeg exe could be found)",
                        "pip install --force-reinstall imageio-ffmpeg")),
], ids=["none", "system-without-h264", "package-without-binary"])
def test_mp4_without_a_usable_ffmpeg_says_how_to_fix(tmp_path, system, bundled, expect):
    exe = (_encoders_script(tmp_path / "ffmpeg", " V....D mpeg4  MPEG-4 part 2")
           if system else None)
    with pytest.raises(render.VideoError) as err:
        render.find_ffmpeg(which=lambda name: exe, bundled=bundled)
    message = str(err.value)
    assert "\n" not in message and message.startswith("cannot write MP4: ")
    assert all(part in message for part in expect), message


def test_bad_rates_and_snapshot_names_are_errors(tmp_path):
    runner = fs.Runner(small_cfg(), record=False)
    with pytest.raises(render.VideoError, match="--speed"):
        render.render_run(runner, str(tmp_path / "a.mp4"), speed=0, fps=FPS, quiet=True,
                          snapshot=None, snapshot_at=None)
    with pytest.raises(render.VideoError, match="GIF"):
        render.render_run(runner, str(tmp_path / "a.gif"), speed=None, fps=100, quiet=True,
                          snapshot=None, snapshot_at=None)
    with pytest.raises(render.VideoError, match=r"\.png"):
        render.render_run(runner, str(tmp_path / "a.gif"), speed=None, fps=FPS, quiet=True,
                          snapshot=str(tmp_path / "a.bmp"), snapshot_at=None)
    assert runner.state.steps == 0          # nothing was simulated
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("ext", [".mp4", ".gif"])
def test_failure_mid_video_leaves_no_file(tmp_path, ext):
    runner = fs.Runner(small_cfg(), record=False)
    advance = runner.advance
    calls = []

    def failing_advance(k):
        calls.append(k)
        if len(calls) == 3:
            raise RuntimeError("boom")
        return advance(k)

    runner.advance = failing_advance
    with pytest.raises(RuntimeError, match="boom"):
        render.render_run(runner, str(tmp_path / f"half{ext}"), speed=SPEED, fps=FPS,
                          quiet=True, snapshot=None, snapshot_at=None)
    assert os.listdir(tmp_path) == []


def run_cli(*args, cwd):
    return subprocess.run([sys.executable, os.path.join(ROOT, "flocking_sim.py"), *args],
                          cwd=cwd, capture_output=True, text=True, timeout=120)


def test_cli_unknown_extension_is_one_error_line(tmp_path):
    proc = run_cli("--output", "x.avi", "--max-time", "1", cwd=tmp_path)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:")
    assert ".mp4" in lines[0] and ".gif" in lines[0]
    assert os.listdir(tmp_path) == []


def test_cli_writes_a_gif(tmp_path):
    (tmp_path / "tmp").mkdir()
    proc = run_cli("--robots", "5", "--max-time", "2", "--output", "tmp/x.gif", "--quiet",
                   cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    with Image.open(tmp_path / "tmp" / "x.gif") as gif:
        assert gif.format == "GIF" and gif.n_frames == EXPECTED_FRAMES
    assert os.listdir(tmp_path / "tmp") == ["x.gif"]


@pytest.mark.parametrize("film", ["run", "replay"])
def test_ffmpeg_failure_is_one_error_and_leaves_no_file(tmp_path, film):
    fake = tmp_path / "bin" / "ffmpeg"
    fake.parent.mkdir()
    fake.write_text("#!/bin/sh\necho 'fake encoder failure' >&2\nexit 1\n")
    fake.chmod(0o755)
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    with pytest.raises(render.VideoError, match="ffmpeg failed: fake encoder failure"):
        if film == "run":
            render.render_run(fs.Runner(small_cfg(), record=False), str(out_dir / "x.mp4"),
                              speed=SPEED, fps=FPS, quiet=True, ffmpeg=str(fake))
        else:
            render.render_replay(fs.run(small_cfg(), seed=0).trajectory,
                                 str(out_dir / "x.mp4"), speed=SPEED, fps=FPS, quiet=True,
                                 ffmpeg=str(fake))
    assert os.listdir(out_dir) == []


@pytest.mark.parametrize("script, expected, message", [
    # Ctrl-C reaching the whole group, ffmpeg first: it exits 255 in silence (at
    # matplotlib's log level), and Python's own SIGINT follows: an interrupt.
    ("kill -INT $PPID\nexit 255", KeyboardInterrupt, None),
    ("echo 'Exiting normally, received signal 2.' >&2\nkill -INT $PPID\nexit 255",
     KeyboardInterrupt, None),
    # A signal sent to ffmpeg alone: an ffmpeg error that says so.
    ("exit 255", render.VideoError, "ffmpeg was stopped by a signal"),
    # A real error that exits 255: ffmpeg's own message.
    ("echo 'fake failure: Operation not permitted' >&2\nexit 255", render.VideoError,
     "ffmpeg failed: fake failure: Operation not permitted")])
def test_ffmpeg_stopped_by_a_signal(tmp_path, script, expected, message):
    """ffmpeg reads some frames and stops as a signal would stop it. Whether that is an
    interrupt depends on whether Python got the Ctrl-C too; no file is left either way."""
    fake = tmp_path / "bin" / "ffmpeg"
    fake.parent.mkdir()
    fake.write_text(f"#!/bin/sh\nhead -c 200000 > /dev/null\n{script}\n")
    fake.chmod(0o755)
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    with pytest.raises(expected, match=message):
        render.render_run(fs.Runner(small_cfg(), record=False), str(out_dir / "x.mp4"),
                          speed=SPEED, fps=FPS, quiet=True, ffmpeg=str(fake))
    assert os.listdir(out_dir) == []


@pytest.mark.parametrize("encoders, chosen", [
    (" V....D libx264              libx264 H.264 / AVC (codec h264)", "system"),
    (" V....D libopenh264          OpenH264 H.264 / AVC (codec h264)", "system"),
    (" V....D mpeg4                MPEG-4 part 2", "imageio"),
], ids=["libx264", "libopenh264", "mpeg4-only"])
def test_system_ffmpeg_is_used_only_if_it_encodes_h264(tmp_path, encoders, chosen):
    import imageio_ffmpeg

    fake = _encoders_script(tmp_path / "ffmpeg", encoders)
    asked = []

    def which(name):
        asked.append(name)
        return fake

    exe = render.find_ffmpeg(which=which)
    assert asked == ["ffmpeg"]
    assert exe == (fake if chosen == "system" else imageio_ffmpeg.get_ffmpeg_exe())


def test_the_system_ffmpeg_is_found_on_path(tmp_path, monkeypatch):
    """By default ``find_ffmpeg`` looks on PATH (the variable a user sets)."""
    fake = _encoders_script(tmp_path / "ffmpeg", " V....D libx264  libx264 H.264")
    monkeypatch.setenv("PATH", f"{tmp_path}{os.pathsep}{os.environ.get('PATH', '')}")
    render.find_ffmpeg.cache_clear()        # a cached answer predates this PATH
    try:
        assert render.find_ffmpeg() == fake
    finally:
        render.find_ffmpeg.cache_clear()


@pytest.mark.parametrize("how", ["ctrl-c", "kill"])
def test_interrupting_a_video_run_leaves_no_file_and_says_interrupted(tmp_path, how):
    """Ctrl-C (SIGINT to the whole process group, ffmpeg included) or `kill PID`
    (SIGTERM to Python alone) while an MP4 is being written: exit 130, one line
    `error: interrupted` (not an ffmpeg error), and no video or partial file left."""
    import signal
    import subprocess
    import time

    script = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                          "flocking_sim.py")
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    proc = subprocess.Popen([sys.executable, script, "--robots", "5", "--quiet",
                             "--output", "v.mp4"], cwd=tmp_path, env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True)
    deadline = time.monotonic() + 60
    # Wait until frames are being streamed to ffmpeg (the partial file exists).
    while not any(p.name.startswith(".v.partial") for p in tmp_path.iterdir()):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "no partial video appeared"
        time.sleep(0.05)
    time.sleep(0.5)
    if how == "ctrl-c":
        os.killpg(proc.pid, signal.SIGINT)
    else:
        proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert err.strip().splitlines() == ["error: interrupted"], err
    assert list(tmp_path.iterdir()) == []


def test_the_command_line_names_every_file_it_wrote(tmp_path, capsys):
    import flocking_sim

    snap, traj = tmp_path / "end.png", tmp_path / "run.npz"
    argv = ["--robots", "3", "--max-time", "0.5", "--no-video", "--snapshot", str(snap),
            "--save-trajectory", str(traj)]
    assert flocking_sim.main(argv) == 0
    assert capsys.readouterr().err.splitlines()[-1] == f"wrote {snap}, {traj}"
    replayed = tmp_path / "replayed.png"
    assert flocking_sim.main(["--replay", str(traj), "--no-video", "--snapshot",
                              str(replayed)]) == 0
    assert capsys.readouterr().err.splitlines()[-1] == f"wrote {replayed}"
    assert flocking_sim.main(argv + ["--quiet"]) == 0
    assert "wrote" not in capsys.readouterr().err
