"""Hostile trajectory files for ``--replay``: each is refused in one line naming the
file and the key, before anything is drawn, and sizes are checked before unpacking.

The files are made here: a real 3-robot trajectory with one key changed, saved with
``np.savez``; zip bombs are written member by member with ``zipfile`` (a crafted
``.npy`` header, then zeros streamed through deflate), so this test's own memory
stays small.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tracemalloc
import zipfile

import numpy as np
import pytest

import config
import flocking_sim as fs
from config import ConfigError

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MiB = 2**20


@pytest.fixture(scope="module")
def good() -> dict:
    """A real 3-robot, 5-step trajectory with one moving obstacle (arrays by key)."""
    cfg = config.load_config(overrides={
        "robots": 3, "max_time": 0.05,
        "moving_obstacles": [{"index": 0, "rule": "bounce", "velocity": [0.05, 0.0]}]})
    traj = fs.run(cfg, seed=0).trajectory
    assert "obstacle_vertices_t" in traj
    return traj


def save(tmp_path, arrays: dict, name: str = "r.npz") -> str:
    path = str(tmp_path / name)
    np.savez(path, **arrays)
    return path


def changed(good: dict, key: str, value) -> dict:
    arrays = dict(good)
    arrays[key] = value(good) if callable(value) else np.asarray(value)
    return arrays


def _reversed(a):
    return a["t"][::-1].copy()


# (id, key changed, new value or a function of the good arrays, the key the error names)
HOSTILE = [
    ("radius-huge", "radius", 1e300, "radius"),
    ("radius-text", "radius", "abc", "radius"),
    ("radius-negative", "radius", -0.1, "radius"),
    ("radius-array", "radius", [0.1, 0.1], "radius"),
    ("radius-bool", "radius", True, "radius"),
    ("route-flat", "route", [1.0, 2.0, 3.0], "route"),
    ("route-text", "route", [["a", "b"]], "route"),
    ("route-outside", "route", [[5.0, 5.0], [1e9, 5.0]], "route"),
    ("route-nan", "route", [[5.0, np.nan]], "route"),
    ("strategy-number", "strategy", 3, "strategy"),
    ("strategy-long", "strategy", "x" * 10_000, "strategy"),
    ("strategy-control", "strategy", "reactive\x1b[2J", "strategy"),
    ("format-other", "format", "something-else-9", "format"),
    ("t-reversed", "t", _reversed, "t"),
    ("t-repeated", "t", lambda a: np.zeros_like(a["t"]), "t"),
    ("t-negative", "t", lambda a: a["t"] - 5.0, "t"),
    ("t-huge", "t", lambda a: a["t"] * 1e300, "t"),
    ("t-text", "t", lambda a: np.array(["a"] * len(a["t"])), "t"),
    ("t-bool", "t", lambda a: np.ones(len(a["t"]), dtype=bool), "t"),
    ("t-2d", "t", lambda a: a["t"][:, None], "t"),
    ("t-empty", "t", np.zeros(0), "t"),
    ("positions-complex", "positions", lambda a: a["positions"] + 1j, "positions"),
    ("positions-outside", "positions", lambda a: a["positions"] + 1e6, "positions"),
    ("positions-inf", "positions", lambda a: a["positions"] * np.inf, "positions"),
    ("positions-no-robots", "positions", lambda a: a["positions"][:, :0], "positions"),
    ("positions-short", "positions", lambda a: a["positions"][:-1], "positions"),
    ("positions-structured", "positions",
     lambda a: np.zeros(a["positions"].shape[:2], dtype=[("x", float), ("y", float)]),
     "positions"),
    ("velocities-other-robots", "velocities", lambda a: a["velocities"][:, :1], "velocities"),
    ("velocities-nan", "velocities", lambda a: a["velocities"] * np.nan, "velocities"),
    ("bounds-huge", "bounds", [0.0, 1e308, 0.0, 1e308], "bounds"),
    ("bounds-span-overflow", "bounds", [-1e308, 1e308, -1e308, 1e308], "bounds"),
    ("bounds-inverted", "bounds", [10.0, 0.0, 0.0, 10.0], "bounds"),
    ("bounds-three", "bounds", [0.0, 10.0, 0.0], "bounds"),
    ("bounds-text", "bounds", ["0", "10", "0", "10"], "bounds"),
    ("target-outside", "target", [1e7, 2.0], "target"),
    ("target-three", "target", [1.0, 2.0, 3.0], "target"),
    ("obstacle-vertices-outside", "obstacle_vertices",
     lambda a: a["obstacle_vertices"] * 1e9, "obstacle_vertices"),
    ("obstacle-sizes-float", "obstacle_sizes",
     lambda a: a["obstacle_sizes"].astype(float), "obstacle_sizes"),
    ("obstacle-sizes-huge", "obstacle_sizes",
     lambda a: np.array([2**62, 2**62, -2**63 + len(a["obstacle_vertices"])]),
     "obstacle_sizes"),
    ("obstacle-vertices-t-short", "obstacle_vertices_t",
     lambda a: a["obstacle_vertices_t"][:-1], "obstacle_vertices_t"),
    ("obstacle-vertices-t-outside", "obstacle_vertices_t",
     lambda a: a["obstacle_vertices_t"] - 1e8, "obstacle_vertices_t"),
    ("target-tolerance-huge", "target_tolerance", 1e300, "target_tolerance"),
    ("target-tolerance-zero", "target_tolerance", 0.0, "target_tolerance"),
    ("sensing-range-negative", "sensing_range", -1.0, "sensing_range"),
    ("time-to-target-inf", "time_to_target", np.inf, "time_to_target"),
    ("time-to-target-negative", "time_to_target", -3.0, "time_to_target"),
    ("time-to-target-text", "time_to_target", "soon", "time_to_target"),
    ("seed-float", "seed", 1.5, "seed"),
    ("seed-negative", "seed", -1, "seed"),
    ("success-text", "success", "yes", "success"),
]


@pytest.mark.parametrize("case", HOSTILE, ids=[c[0] for c in HOSTILE])
def test_hostile_value_is_refused_naming_file_and_key(case, good, tmp_path):
    _, key, value, named = case
    path = save(tmp_path, changed(good, key, value))
    with pytest.raises(ConfigError) as info:
        fs.load_trajectory(path)
    message = str(info.value)
    assert message.startswith(f"{path}: {named}: "), message
    assert "\n" not in message


def test_the_simulators_own_files_load(good, tmp_path):
    path = str(tmp_path / "r.npz")
    fs.save_trajectory(path, good)
    traj = fs.load_trajectory(path)
    assert set(traj) == set(good)
    for key in good:
        np.testing.assert_array_equal(traj[key], good[key])


def test_optional_keys_may_be_absent(good, tmp_path):
    arrays = {k: v for k, v in good.items() if k in fs.TRAJECTORY_KEYS}
    assert set(fs.load_trajectory(save(tmp_path, arrays))) == set(fs.TRAJECTORY_KEYS)


def test_unknown_members_are_never_read(good, tmp_path):
    path = save(tmp_path, {**good, "extra": np.array([1, "x", None], dtype=object)})
    assert "extra" not in fs.load_trajectory(path)


def test_a_key_twice_is_refused(good, tmp_path):
    path = save(tmp_path, good)
    with pytest.warns(UserWarning), zipfile.ZipFile(path, "a") as zf:
        zf.writestr("t.npy", zf.read("t.npy"))
    with pytest.raises(ConfigError, match="t: the archive holds it twice"):
        fs.load_trajectory(path)


# --------------------------------------------------------------------------------------
# Sizes checked before unpacking
# --------------------------------------------------------------------------------------
def _header(shape, dtype=np.float64) -> dict:
    return {"descr": np.lib.format.dtype_to_descr(np.dtype(dtype)), "fortran_order": False,
            "shape": tuple(shape)}


def write_bomb(path: str, good: dict, key: str, shape, zero_bytes: int,
               declared: int | None = None) -> None:
    """``good`` with ``key`` replaced by a float64 .npy header of ``shape`` and
    ``zero_bytes`` zeros streamed through deflate (1 MiB at a time). ``declared``:
    the size the zip directory then claims for that member, when it lies."""
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED, compresslevel=1) as zf:
        for k, v in good.items():
            if k != key:
                with zf.open(f"{k}.npy", "w") as fh:
                    np.lib.format.write_array(fh, np.asanyarray(v), allow_pickle=False)
        with zf.open(f"{key}.npy", "w", force_zip64=True) as fh:
            np.lib.format.write_array_header_1_0(fh, _header(shape))
            chunk = bytes(MiB)
            left = zero_bytes
            while left > 0:
                fh.write(chunk[:min(left, MiB)])
                left -= MiB
        if declared is not None:
            zf.getinfo(f"{key}.npy").file_size = declared


def test_zip_bomb_is_refused_before_unpacking(good, tmp_path):
    # 96 MiB of zeros that compress to a fraction of a MiB, with a header that agrees.
    T = len(good["t"])
    shape = (T, 2**20, 2)
    path = str(tmp_path / "bomb.npz")
    write_bomb(path, good, "positions", shape, T * 2**20 * 2 * 8)
    assert os.path.getsize(path) < 2 * MiB
    tracemalloc.start()
    try:
        with pytest.raises(ConfigError) as info:
            fs.load_trajectory(path, available=128 * MiB)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    message = str(info.value)
    assert message.startswith(f"{path}: needs about "), message
    assert "positions 0.1 GiB" in message and "128" not in message.split(";")[0][-3:]
    assert peak < 8 * MiB, f"unpacked {peak / MiB:.0f} MiB before refusing"


def test_header_that_lies_about_its_shape_is_refused_unread(good, tmp_path):
    # The header claims 6 x 10^9 x 2 doubles (89 GiB); the member holds 16 bytes.
    path = str(tmp_path / "liar.npz")
    write_bomb(path, good, "positions", (len(good["t"]), 10**9, 2), 16)
    tracemalloc.start()
    try:
        with pytest.raises(ConfigError) as info:
            fs.load_trajectory(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert str(info.value).startswith(f"{path}: positions: damaged: its header says shape")
    assert peak < 8 * MiB


def test_layout_is_checked_from_headers_before_unpacking(good, tmp_path):
    # A consistent 96 MiB member whose shape disagrees with t: refused from its header.
    T = len(good["t"])
    path = str(tmp_path / "shape.npz")
    write_bomb(path, good, "velocities", (T, 2**20, 2), T * 2**20 * 2 * 8)
    tracemalloc.start()
    try:
        with pytest.raises(ConfigError) as info:
            fs.load_trajectory(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert str(info.value).startswith(f"{path}: velocities: expected shape (T={T}, n=3, 2)")
    assert peak < 8 * MiB


# --------------------------------------------------------------------------------------
# The command line: one error line, nothing drawn or left behind
# --------------------------------------------------------------------------------------
def run_replay(path: str, cwd: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, MPLBACKEND="Agg",
               PYTHONPATH=os.pathsep.join(p for p in (os.environ.get("PYTHONPATH"), ROOT) if p))
    return subprocess.run([sys.executable, "-m", "flocking_sim", "--replay", path, "--no-video",
                           "--snapshot", "x.png"], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=60)


def assert_one_error(proc, *expect) -> None:
    lines = proc.stderr.splitlines()
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    for want in expect:
        assert want in lines[0], lines[0]


@pytest.mark.parametrize("key,value", [("radius", 1e300), ("bounds", [0, 1e308, 0, 1e308]),
                                       ("positions", lambda a: a["positions"] + 0j)])
def test_command_line_refuses_hostile_file_quickly(key, value, good, tmp_path):
    save(tmp_path, changed(good, key, value))
    proc = run_replay("r.npz", str(tmp_path))
    assert_one_error(proc, "r.npz", key)
    assert sorted(os.listdir(tmp_path)) == ["r.npz"]


def test_command_line_refuses_a_zip_directory_claiming_a_terabyte(good, tmp_path):
    T = len(good["t"])
    n = 2**40 // (T * 16)
    write_bomb(str(tmp_path / "r.npz"), good, "positions", (T, n, 2), 16,
               declared=T * n * 16 + 128)
    assert os.path.getsize(tmp_path / "r.npz") < MiB
    proc = run_replay("r.npz", str(tmp_path))
    assert_one_error(proc, "r.npz", "memory", "positions 1024.0 GiB")
    assert sorted(os.listdir(tmp_path)) == ["r.npz"]
