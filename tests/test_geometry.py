"""Geometry: distances to segments and polygons, containment, obstacle validation."""

import numpy as np
import pytest

import obstacles as ob
from obstacles import ObstacleError, ObstacleSet

SQUARE = [(4, 4), (6, 4), (6, 6), (4, 6)]
# An L-shaped (non-convex) polygon.
ELL = [(1, 1), (4, 1), (4, 2), (2, 2), (2, 4), (1, 4)]
ARENA = (0.0, 10.0, 0.0, 10.0)


def test_point_segment_distance_interior_and_ends():
    a = np.array([[0.0, 0.0]])
    b = np.array([[2.0, 0.0]])
    pts = np.array([[1.0, 1.0], [-1.0, 0.0], [3.0, 4.0]])
    dist, closest = ob.point_segment_distance(pts, a, b)
    np.testing.assert_allclose(dist[:, 0], [1.0, 1.0, np.hypot(1, 4)])
    np.testing.assert_allclose(closest[:, 0], [[1, 0], [0, 0], [2, 0]])


def test_containment_of_a_non_convex_polygon():
    pts = np.array([[1.5, 3.5], [3.0, 3.0], [3.5, 1.5], [0.5, 0.5]])
    assert ob.points_in_polygon(pts, np.array(ELL, float)).tolist() == [True, False, True, False]


def test_nearest_and_signed_clearance():
    obs = ObstacleSet.from_vertices([SQUARE, ELL])
    pts = np.array([[5.0, 7.0], [5.0, 5.0], [3.0, 3.0]])
    dist, closest = obs.nearest(pts)
    np.testing.assert_allclose(dist, [1.0, 1.0, 1.0])
    np.testing.assert_allclose(closest[0], [5.0, 6.0])
    np.testing.assert_allclose(obs.clearance(pts), [1.0, -1.0, 1.0])
    assert obs.contains(pts).tolist() == [False, True, False]


def test_wall_clearance():
    pts = np.array([[0.5, 5.0], [9.0, 9.8], [-1.0, 5.0]])
    np.testing.assert_allclose(ob.wall_clearance(pts, ARENA), [0.5, 0.2, -1.0])


def test_vertex_arrays_round_trip():
    obs = ObstacleSet.from_vertices([SQUARE, ELL])
    vertices, sizes = obs.vertex_arrays()
    assert sizes.tolist() == [4, 6]
    back = ob.split_vertices(vertices, sizes)
    np.testing.assert_array_equal(back[1], np.array(ELL, float))


def test_valid_obstacles_pass():
    ob.validate_obstacles([SQUARE, ELL], ARENA, (7, 9, 7, 9), (8, 2), 0.105)


@pytest.mark.parametrize("obstacles, message", [
    ([SQUARE, [(1, 1), (3, 3), (1, 3), (3, 1)]], r"obstacles\[1\]: polygon is self-intersecting"),
    ([[(1, 1), (2, 2)]], r"obstacles\[0\]: a polygon needs at least 3 vertices"),
    ([[(1, 1), (2, 2), (3, 3)]], r"obstacles\[0\]: polygon is degenerate"),
    ([SQUARE, [(9, 9), (11, 9), (11, 10), (9, 10)]], r"obstacles\[1\]: .*outside the arena"),
    ([SQUARE, [(5, 5), (7, 5), (7, 7), (5, 7)]], r"obstacles\[1\]: overlaps .*obstacles\[0\]"),
    ([SQUARE, [(3, 3), (7, 3), (7, 7), (3, 7)]], r"obstacles\[1\]: overlaps"),   # contains it
])
def test_invalid_obstacles_are_named(obstacles, message):
    with pytest.raises(ObstacleError, match=message):
        ob.validate_obstacles(obstacles, ARENA)


def test_obstacle_covering_target_or_start_region():
    with pytest.raises(ObstacleError, match=r"obstacles\[0\]: covers the target"):
        ob.validate_obstacles([SQUARE], ARENA, target=(5, 5), radius=0.105)
    with pytest.raises(ObstacleError, match=r"obstacles\[0\]: covers the target"):
        ob.validate_obstacles([SQUARE], ARENA, target=(6.05, 5), radius=0.105)  # too close
    with pytest.raises(ObstacleError, match="cover the whole start region"):
        ob.validate_obstacles([SQUARE], ARENA, start_region=(4.2, 5.8, 4.2, 5.8), radius=0.105)


def _adversarial_points(obs: ObstacleSet, rng, n: int) -> np.ndarray:
    """Uniform points plus vertices, edge midpoints, points a hair off them, and points
    on the bisectors between edges (where two edges are equally near)."""
    v = obs.seg_a
    mid = (obs.seg_a + obs.seg_b) / 2
    near = np.concatenate([v + 1e-12, v - 1e-9, mid + 1e-13, mid])
    pairs = rng.integers(0, len(v), size=(n // 4, 2))
    between = (mid[pairs[:, 0]] + mid[pairs[:, 1]]) / 2
    return np.concatenate([rng.uniform(0, 10, size=(n, 2)), v, near,
                           np.clip(between, 0, 10)])


@pytest.mark.parametrize("polygons", [
    [SQUARE, ELL],
    [[(4.9, 7.2), (5.9, 7.2), (5.9, 8.4), (4.9, 8.4)], [(2, 1.8), (5.6, 1.8), (5.6, 5.2), (2, 5.2)],
     [(7.6, 5.0), (8.8, 5.2), (8.6, 6.4), (7.5, 6.0)]],
    # Many edges: a 40-gon and a thin sliver next to it.
    [[(5 + 2 * np.cos(a), 5 + 2 * np.sin(a)) for a in np.linspace(0, 2 * np.pi, 40, endpoint=False)],
     [(1.0, 8.0), (9.0, 8.05), (9.0, 8.1)]],
])
def test_edge_grid_gives_the_full_querys_bits(polygons):
    """A static set queried with many points goes through its EdgeGrid: the distances
    and closest points are bitwise those of the query against every edge."""
    rng = np.random.default_rng(len(polygons))
    gridded = ObstacleSet.from_vertices(polygons, bounds=ARENA)
    plain = ObstacleSet.from_vertices(polygons)
    pts = _adversarial_points(plain, rng, 6000)
    assert len(pts) >= ob.EdgeGrid.MIN_POINTS
    got, want = gridded.nearest(pts), plain.nearest(pts)
    assert gridded._grid is not None and gridded._grid.pays and plain._grid is None
    assert np.array_equal(got[0], want[0]) and np.array_equal(got[1], want[1])
    # The same, with the candidate lists of every cell at full width.
    grid = gridded._grid
    saved = grid.narrow, grid.wide
    grid.narrow, grid.wide = grid.width, np.zeros_like(grid.wide)
    try:
        got = gridded.nearest(pts)
    finally:
        grid.narrow, grid.wide = saved
    assert np.array_equal(got[0], want[0]) and np.array_equal(got[1], want[1])
    # Some cell keeps fewer edges than the set has, else the grid saves nothing.
    assert grid.cells_kept.min() < len(plain.seg_a)


def test_edge_grid_falls_back_outside_its_bounds():
    gridded = ObstacleSet.from_vertices([SQUARE, ELL], bounds=ARENA)
    plain = ObstacleSet.from_vertices([SQUARE, ELL])
    pts = np.random.default_rng(1).uniform(0, 10, size=(3000, 2))
    pts[7] = (-3.0, 12.0)                       # outside the arena: every edge is asked
    pts[8] = (np.nan, 1.0)
    got, want = gridded.nearest(pts), plain.nearest(pts)
    assert gridded._grid.nearest(pts[:, 0].copy(), pts[:, 1].copy()) is None
    assert np.array_equal(got[0], want[0], equal_nan=True)
    assert np.array_equal(got[1], want[1], equal_nan=True)
    assert np.isnan(got[0][8]) and np.isfinite(got[0][7])
