"""Config: paper defaults, frozen, overrides from scenario files and --set, clear errors."""

import dataclasses
import os

import pytest

import config
from config import ConfigError

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_defaults_are_the_papers_parameters():
    cfg = config.default_config()
    assert cfg.robots == 30
    assert cfg.radius == 0.105
    assert cfg.sensing_range == 3.5
    assert cfg.avoidance_distance == 0.5
    assert cfg.max_speed == 0.22
    assert cfg.target_tolerance == 0.5
    assert cfg.dt == 0.01
    assert cfg.arena == (0.0, 10.0, 0.0, 10.0)
    assert len(cfg.obstacles) == 3
    # The paper's weighting: small homing, high avoidance, moderate aggregation.
    assert cfg.weight_homing < cfg.weight_dispersion
    assert cfg.weight_homing < cfg.weight_safe_wandering
    assert 0 < cfg.weight_aggregation < cfg.weight_dispersion


def test_default_scenario_layout_follows_the_paper_frame():
    cfg = config.default_config()
    assert cfg.start_region == cfg.arena        # the paper's "Random in E"
    quarter = config.load_config(os.path.join(ROOT, "experiments", "scenarios",
                                              "quarter_start.toml"))
    xmin, xmax, ymin, ymax = quarter.start_region
    assert xmax <= 5.0 and ymin >= 5.0          # the upper-left quarter
    assert cfg.target[0] >= 5.0 and cfg.target[1] <= 5.0   # lower-right quarter
    # Clockwise: the route goes right along the top, then down the right side.
    xs = [p[0] for p in cfg.route]
    ys = [p[1] for p in cfg.route]
    assert xs[1] > xs[0] and min(ys[:2]) > 5.0
    assert ys[-1] < ys[2] and min(xs[2:]) > 5.0


def test_config_is_frozen():
    cfg = config.default_config()
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.robots = 5


def test_overrides_make_a_new_config_and_leave_the_old_one():
    cfg = config.default_config()
    new = config.apply_overrides(cfg, {"ROBOTS": 12, "weight-homing": 2})
    assert new.robots == 12 and new.weight_homing == 2.0
    assert cfg.robots == 30
    assert config.default_config() == cfg


def test_robot_profile_sets_radius_and_speed_unless_given():
    cfg = config.apply_overrides(config.default_config(), {"robot_profile": "waffle_pi"})
    assert (cfg.radius, cfg.max_speed) == (0.17, 0.26)
    cfg = config.apply_overrides(config.default_config(),
                                 {"robot_profile": "waffle_pi", "max_speed": 0.2})
    assert (cfg.radius, cfg.max_speed) == (0.17, 0.2)
    with pytest.raises(ConfigError, match="robot_profile: unknown profile 'tank'"):
        config.apply_overrides(config.default_config(), {"robot_profile": "tank"})


def test_set_values_are_parsed_as_toml():
    assert config.parse_set("robots=7") == ("robots", 7)
    assert config.parse_set("target=[8.0, 2.5]") == ("target", [8.0, 2.5])
    assert config.parse_set("strategy=waypoints") == ("strategy", "waypoints")
    assert config.parse_set("strategy='waypoints'") == ("strategy", "waypoints")
    cfg = config.load_config(sets=["robots=7", "target=[8.0, 2.5]", "dt=0.005"])
    assert cfg.robots == 7 and cfg.target == (8.0, 2.5) and cfg.dt == 0.005
    # config.py's tuple notation, as the README's parameter table writes it.
    assert config.parse_set("target=(8, 2)") == ("target", [8, 2])
    assert config.parse_set("obstacles=((1, 1, 2, 2),)") == ("obstacles", [[1, 1, 2, 2]])
    assert config.parse_set("strategy=(waypoints)") == ("strategy", "(waypoints)")
    assert config.parse_set("robots=(5)") == ("robots", "(5)")          # not a tuple
    assert config.parse_set('description=("a (b)", 1)') == ("description", '("a (b)", 1)')
    cfg = config.load_config(sets=["target=(8, 2)", "obstacles=((1, 1, 2, 2),)"])
    assert cfg.target == (8.0, 2.0) and len(cfg.obstacles) == 1


def test_scenario_file_with_lower_case_names(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('description = "two boxes"\nrobots = 9\nseed = 4\n'
                    'obstacles = [[1, 1, 1, 1], {polygon = [[6, 6], [8, 6], [7, 8]]}]\n'
                    'WEIGHT_HOMING = 1.5\n')
    cfg = config.load_config(scenario=path, sets=["seed=5"])
    assert cfg.robots == 9 and cfg.seed == 5 and cfg.weight_homing == 1.5
    assert cfg.obstacles[0] == ((1.0, 1.0), (2.0, 1.0), (2.0, 2.0), (1.0, 2.0))
    assert cfg.obstacles[1] == ((6.0, 6.0), (8.0, 6.0), (7.0, 8.0))


def test_scenario_table_may_have_a_description_above_it(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('description = "a table"\n[scenario]\nrobots = 4\nseed = 2\n')
    cfg = config.load_config(scenario=path)
    assert cfg.robots == 4 and cfg.seed == 2


def test_one_constant_named_twice_in_different_case_is_refused(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text("robots = 3\nROBOTS = 4\n")
    with pytest.raises(ConfigError, match="'robots' and 'ROBOTS' set the same constant"):
        config.load_config(scenario=path)


@pytest.mark.parametrize("overrides, message", [
    ({"robotz": 3}, "unknown config name 'robotz'"),
    ({"robots": "many"}, "robots: expected an integer, got 'many'"),
    ({"robots": 2.5}, "robots: expected an integer"),
    ({"dt": "fast"}, "dt: expected a number"),
    ({"dt": float("nan")}, "dt: expected a finite number"),
    ({"max_speed": float("inf")}, "max_speed: expected a finite number"),
    ({"robots": 0}, "robots: must be > 0"),
    ({"sensing_range": -1.0}, "sensing_range: must be > 0"),
    ({"weight_homing": -1}, "weight_homing: must be >= 0"),
    ({"speed_multiplier": 1.5}, "speed_multiplier: must be in"),
    ({"target": [1, 2, 3]}, r"target: expected \(x, y\)"),
    ({"arena": [0, 10, 10, 0]}, "arena: need xmin < xmax"),
    ({"dt": 0.4}, "dt: a step at max speed moves"),
    ({"dt": 1.0}, "dt: .* not less than the robot radius"),
    ({"completion": "most"}, "completion: unknown completion 'most'"),
    ({"obstacles": [[1, 1, -1, 1]]}, r"obstacles\[0\]: rectangle width and height must be > 0"),
    ({"obstacles": [{"circle": [1, 1]}]}, r"obstacles\[0\]: an obstacle table needs"),
])
def test_bad_overrides_name_the_key(overrides, message):
    with pytest.raises(ConfigError, match=message):
        config.apply_overrides(config.default_config(), overrides)


@pytest.mark.parametrize("content, message", [
    (b"", "scenario file is empty"),
    (b"robots = = 3", "not valid TOML"),
    (b"\xff\xfe robots = 3", "not UTF-8"),
    (b"robots = 'ten'", "robots: expected an integer"),
])
def test_bad_scenario_files(tmp_path, content, message):
    path = tmp_path / "bad.toml"
    path.write_bytes(content)
    with pytest.raises(ConfigError, match=message):
        config.load_config(scenario=path)


def test_missing_scenario_file(tmp_path):
    with pytest.raises(ConfigError, match="cannot read scenario file"):
        config.load_config(scenario=tmp_path / "nope.toml")


def test_to_dict_is_plain():
    d = config.default_config().to_dict()
    assert d["robots"] == 30 and isinstance(d["obstacles"], list)
    assert isinstance(d["obstacles"][0][0], list)
