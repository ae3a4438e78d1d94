"""Intensity landmarks (the reactive strategy): an inverse-square signal with a strength
per landmark, a detection threshold and optional noise; robots choose landmarks by the
intensities they sense, never by coordinates."""

import math
import warnings

import numpy as np
import pytest

import config
import flocking_sim as fs
import navigation as nv
from parameters import ConfigError


def _reactive(**overrides):
    cfg = config.load_config(overrides={"strategy": "reactive", **overrides})
    return cfg, nv.make_strategy(cfg)


def _around(point, distances, angle=0.3):
    """Positions at ``distances`` (k,) metres from ``point``, along one bearing."""
    direction = np.array([math.cos(angle), math.sin(angle)])
    return np.asarray(point) + np.asarray(distances, dtype=float)[:, None] * direction


def test_intensity_falls_with_the_square_of_the_distance():
    cfg, strategy = _reactive(landmark_strengths=[1, 2, 1, 1, 1, 1])
    d = np.array([0.5, 1.0, 2.0, 3.0])
    got = strategy.readings(_around(strategy.points[1], d), np.ones(len(d), dtype=np.int64))
    np.testing.assert_allclose(got, 2.0 / d ** 2, rtol=1e-12)
    assert got[1] / got[2] == pytest.approx(4.0)          # twice as far: a quarter


def test_a_landmark_is_never_sensed_past_its_threshold():
    """The default threshold senses a strength-1 landmark to 3.5 m, the paper's sensing
    range; a stronger one farther, as sqrt(strength / threshold)."""
    cfg, strategy = _reactive(landmark_strengths=[1, 4, 1, 1, 1, 1])
    assert math.sqrt(1.0 / cfg.landmark_threshold) == pytest.approx(3.5)
    for k, reach in ((0, 3.5), (1, 7.0)):
        d = np.array([0.9 * reach, 0.999 * reach, 1.001 * reach, 1.5 * reach])
        sensed = strategy.readings(_around(strategy.points[k], d, angle=2.0),
                                   np.full(len(d), k)) >= strategy.threshold
        assert sensed.tolist() == [True, True, False, False]


def test_a_robot_beyond_every_threshold_has_no_attractor():
    cfg, strategy = _reactive()
    lone = np.array([[0.5, 0.5]])          # more than 3.5 m from every landmark
    d = np.linalg.norm(strategy.points - lone, axis=1)
    assert d.min() > 3.5
    attractor, nav = strategy.attractors(lone, strategy.init(lone))
    assert np.isnan(attractor).all()
    # The waypoints strategy knows the coordinates: it always has one.
    wp = nv.make_strategy(cfg.replace(strategy="waypoints"))
    attractor, _ = wp.attractors(lone, wp.init(lone))
    np.testing.assert_array_equal(attractor[0], wp.points[0])


def test_a_brighter_next_landmark_is_taken_though_it_is_farther():
    """The choice is by intensity: a strong landmark farther off beats a weak near one,
    where with equal strengths (brighter = nearer) the near one is kept."""
    route = [[3.0, 5.0], [7.0, 5.0]]
    pos = np.array([[2.0, 5.0]])            # 1 m from the first, 5 m from the second
    place = dict(route=route, target=[8.5, 5.0], obstacles=[])
    cfg, weak_first = _reactive(**place, landmark_strengths=[0.5, 16.0, 1.0])
    _, nav = weak_first.attractors(pos, weak_first.init(pos))
    assert nav.tolist() == [1]              # 16 / 25 beats 0.5 / 1
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", nv.RouteWarning)      # the 4 m leg is too long
        _, equal = _reactive(**place)
    _, nav = equal.attractors(pos, equal.init(pos))
    assert nav.tolist() == [0]


def test_noise_is_reproducible_per_place_and_has_the_given_spread():
    cfg, strategy = _reactive(landmark_noise=0.2)
    k = np.zeros(4000, dtype=np.int64)
    pos = np.random.default_rng(0).uniform(-0.05, 0.05, (4000, 2)) + strategy.points[0] + [2.0, 0]
    clean = nv.make_strategy(cfg.replace(landmark_noise=0.0)).readings(pos, k)
    noisy = strategy.readings(pos, k)
    np.testing.assert_array_equal(strategy.readings(pos, k), noisy)     # same place, same
    ratio = noisy / clean - 1.0
    assert abs(ratio.mean()) < 0.02
    assert ratio.std() == pytest.approx(0.2, rel=0.1)
    assert ratio.min() >= -0.2 * 4 - 1e-12 and ratio.max() <= 0.2 * 4 + 1e-12
    # A different landmark at the same place draws differently.
    other = strategy.readings(pos, k + 1) / nv.make_strategy(
        cfg.replace(landmark_noise=0.0)).readings(pos, k + 1) - 1.0
    assert abs(np.corrcoef(ratio, other)[0, 1]) < 0.1


def test_noisy_runs_repeat_and_differ_from_perfect_sensing():
    cfg = config.load_config(overrides={"robots": 5, "max_time": 6.0, "landmark_noise": 0.3})
    a = fs.run(cfg, seed=4).trajectory["positions"]
    b = fs.run(cfg, seed=4).trajectory["positions"]
    c = fs.run(cfg.replace(landmark_noise=0.0), seed=4).trajectory["positions"]
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_reactive_and_waypoint_runs_differ_on_the_default_task():
    cfg = config.load_config(overrides={"robots": 10, "max_time": 20.0})
    reactive = fs.run(cfg, seed=1).trajectory["positions"]
    waypoints = fs.run(cfg.replace(strategy="waypoints"), seed=1).trajectory["positions"]
    assert reactive.shape == waypoints.shape
    assert np.abs(reactive - waypoints).max() > 1.0        # metres, not rounding


def test_a_lone_robot_far_from_every_landmark_finds_the_route():
    """One robot started in the lower-left corner, more than 3.5 m from every landmark,
    senses nothing: it wanders until it senses one, then follows the route home (seeds
    1-8 take 37-102 s; one of them here)."""
    cfg = config.load_config(overrides={"robots": 1, "start_region": [0.3, 1.5, 0.3, 1.5],
                                        "max_time": 200.0})
    strategy = nv.make_strategy(cfg)
    corner = np.array([[1.5, 1.5]])
    assert np.linalg.norm(strategy.points - corner, axis=1).min() > 3.5
    result = fs.run(cfg, seed=4, record=False)
    assert result.summary["success"], result.summary


def test_strengths_must_match_the_landmarks_and_be_positive():
    with pytest.raises(ConfigError, match=r"landmark_strengths: expected one strength per "
                                          r"landmark, the 5 route points then the target \(6\)"
                                          r", got 2"):
        config.load_config(overrides={"landmark_strengths": [1, 2]})
    with pytest.raises(ConfigError, match=r"landmark_strengths\[1\]: must be > 0, got -1"):
        config.load_config(overrides={"landmark_strengths": [1, -1, 1, 1, 1, 1]})
    with pytest.raises(ConfigError, match=r"landmark_threshold: must be > 0"):
        config.load_config(overrides={"landmark_threshold": 0.0})


def test_a_landmark_too_faint_at_the_one_before_it_warns():
    cfg = config.load_config(overrides={"landmark_strengths": [1, 0.2, 1, 1, 1, 1]})
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        nv.make_strategy(cfg)
    messages = [str(w.message) for w in caught if issubclass(w.category, nv.RouteWarning)]
    assert len(messages) == 1 and messages[0].startswith("route[0] -> route[1]")
    assert "below landmark_threshold" in messages[0]
