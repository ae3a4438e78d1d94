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
