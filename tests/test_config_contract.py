"""The input contract of config and navigation: overrides checked on their final values,
the error naming where the bad value was set, one line and nothing else on stderr,
route points a robot can stand on, and a "did you mean" for unknown names."""

import os
import re
import stat
import subprocess
import sys
import warnings

import numpy as np
import pytest

import config
import scenario_io
import flocking_sim as fs
import navigation
from config import ConfigError

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
QUICK = ["--no-video", "--max-time", "0.05", "--robots", "3"]


def sim(*args, cwd=None):
    """Run the command line; (exit code, stdout, stderr lines)."""
    proc = subprocess.run([sys.executable, os.path.join(ROOT, "flocking_sim.py"), *args],
                          capture_output=True, text=True, timeout=120, cwd=cwd)
    return proc.returncode, proc.stdout, proc.stderr.splitlines()


def one_error(lines, *expected):
    """``lines`` is exactly one ``error:`` line holding every ``expected`` text."""
    assert len(lines) == 1 and lines[0].startswith("error: "), lines
    for text in expected:
        assert text in lines[0], (text, lines[0])
    return lines[0]


def scenario(tmp_path, text):
    path = tmp_path / "s.toml"
    path.write_text(text)
    return path


# --------------------------------------------------------------------------------------
# Overrides are validated on their final values, in any order
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("sets", [["sensing_range=0.4", "avoidance_distance=0.3"],
                                  ["avoidance_distance=0.3", "sensing_range=0.4"]])
def test_a_valid_pair_of_sets_is_accepted_in_either_order(sets):
    cfg = config.load_config(sets=sets)
    assert (cfg.sensing_range, cfg.avoidance_distance) == (0.4, 0.3)


def test_a_scenario_value_may_be_made_valid_by_a_later_set(tmp_path):
    path = scenario(tmp_path, "sensing_range = 0.4\n")
    cfg = config.load_config(path, ["avoidance_distance=0.3"])
    assert (cfg.sensing_range, cfg.avoidance_distance) == (0.4, 0.3)
    # ... and a value made bad by a later set names that set.
    with pytest.raises(ConfigError, match=r"^--set avoidance_distance: sensing_range: must be "
                                          r"at least the avoidance distance 0\.6"):
        config.load_config(None, ["sensing_range=0.5", "avoidance_distance=0.6"])


def test_the_error_names_the_last_source_of_the_values_at_fault(tmp_path):
    path = scenario(tmp_path, "avoidance_distance = 0.6\n")
    with pytest.raises(ConfigError, match=r"^--set sensing_range: sensing_range: must be"):
        config.load_config(path, ["sensing_range=0.5"])
    both = tmp_path / "both.toml"
    both.write_text("sensing_range = 0.5\navoidance_distance = 0.6\n")
    with pytest.raises(ConfigError, match=rf"^{both}: sensing_range: must be"):
        config.load_config(both, ["seed=3"], {"robots": 4})
    with pytest.raises(ConfigError, match=r"^command line: robots: must be > 0"):
        config.load_config(path, ["robots=5"], {"robots": 0})
    # A later value that makes an earlier bad one good: nothing to report.
    assert config.load_config(None, ["robots=0"], {"robots": 5}).robots == 5


def test_apply_overrides_and_replace_still_check_at_once():
    with pytest.raises(ConfigError, match=r"^x: sensing_range: must be at least"):
        config.apply_overrides(config.default_config(), {"sensing_range": 0.4}, where="x")
    with pytest.raises(ConfigError, match=r"^sensing_range: must be at least"):
        config.default_config().replace(sensing_range=0.4)


def test_the_pair_of_sets_runs_on_the_command_line():
    code, out, err = sim("--no-video", "--max-time", "0.05", "--set", "sensing_range=0.4",
                         "--set", "avoidance_distance=0.3", "--json")
    assert code == 0, err
    assert '"robots": 30' in out


# --------------------------------------------------------------------------------------
# --set values with a line break
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("assignment", ["robots=3\nseed=77", "robots=3\r\nseed=77",
                                        "dt\n=0.5", "route=[[1, 1],\n[2, 2]]"])
def test_a_set_with_a_line_break_is_refused(assignment):
    with pytest.raises(ConfigError, match=r"^--set .*line break") as info:
        config.parse_set(assignment)
    assert "\n" not in str(info.value) and "\r" not in str(info.value)


def test_a_set_with_a_line_break_is_one_error_line():
    code, _, err = sim(*QUICK, "--set", "robots=3\nseed=77")
    assert code == 2
    one_error(err, "--set robots=3\\nseed=77", "line break")


# --------------------------------------------------------------------------------------
# Huge values: one error line, no overflow warning, anywhere
# --------------------------------------------------------------------------------------
HUGE = ["1e308", "1e299", "1e200", "1e160", "1e10", "-1e299"]
HUGE_SETS = ([f"target=[{v}, 5]" for v in HUGE] + [f"target=[5, {v}]" for v in HUGE]
             + [f"arena=[0, {v}, 0, 10]" for v in HUGE] + [f"arena=[{v}, 10, 0, 10]" for v in HUGE]
             + [f"start_region=[0.4, {v}, 6.4, 9.6]" for v in HUGE]
             + [f"route=[[{v}, 5]]" for v in HUGE]
             + [f"obstacles=[[{v}, 5, 1, 1]]" for v in HUGE]
             + [f"obstacles=[[1, 5, {v}, 1]]" for v in HUGE]
             + [f"obstacles=[[[1, 1], [{v}, 1], [1, 3]]]" for v in HUGE]
             + [f"{name}={v}" for v in HUGE for name in
                ("radius", "max_speed", "sensing_range", "avoidance_distance", "dt", "max_time",
                 "weight_homing", "weight_following", "weight_aggregation", "grid_resolution",
                 "pf_influence", "waypoint_reach", "target_tolerance")]
             + [f'moving_obstacles=[{{index = 0, rule = "jump", period = {v}}}]' for v in HUGE]
             + [f'moving_obstacles=[{{index = 0, rule = "bounce", velocity = [{v}, 0]}}]'
                for v in HUGE])


@pytest.mark.parametrize("assignment", HUGE_SETS)
def test_huge_values_are_refused_while_loading_without_a_warning(assignment):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with np.errstate(all="raise"), pytest.raises(ConfigError, match="magnitude at most"):
            config.load_config(sets=[assignment])


# Values at the largest accepted magnitude (or the smallest positive one), with what
# stops them later: still an error, never an overflow on the way.
EDGE = [("target=[1e9, 5]", "target"), ("target=[5, -1e9]", "target"),
        ("start_region=[0.4, 1e9, 6.4, 9.6]", "start_region"),
        ("route=[[1e9, 5]]", "route[0]"), ("obstacles=[[1e9, 5, 1, 1]]", "obstacles[0]"),
        ("obstacles=[[1, 5, 1e9, 1]]", "obstacles[0]"), ("radius=1e9", "avoidance_distance"),
        ("max_speed=1e9", "dt"), ("avoidance_distance=1e9", "sensing_range"),
        ("dt=5e-324", "max_time"), ("max_time=1e9", "max_time")]


@pytest.mark.parametrize("assignment, where", EDGE)
def test_extreme_accepted_values_meet_their_error_without_a_warning(assignment, where):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ConfigError, match=rf"^--set \w+: {re.escape(where)}"):
            cfg = config.load_config(sets=[assignment])
            with config.naming_sources(cfg):
                fs.make_world(cfg)


def test_a_tiny_grid_resolution_is_an_error_not_an_overflow():
    cfg = config.load_config(sets=["grid_resolution=5e-324", "strategy=astar"])
    with pytest.raises(navigation.NavigationError, match="grid_resolution: 4.94066e-324 m makes a inf x inf "):
        navigation.plan_route(cfg)


def test_a_jump_period_of_more_steps_than_a_run_may_take_is_refused():
    with pytest.raises(ConfigError, match=r"moving_obstacles\[0\]: period: .* more than"):
        config.load_config(sets=['moving_obstacles=[{index = 0, rule = "jump", period = 1e9}]',
                                 "dt=1e-4"])


@pytest.mark.parametrize("assignment", ["target=[1e299, 5]", "start_region=[0.4, 1e200, 6.4, 9.6]",
                                        "weight_homing=1e300", "radius=1e308"])
def test_huge_values_give_one_error_line_and_nothing_else(assignment):
    code, _, err = sim(*QUICK, "--set", assignment)
    assert code == 2
    one_error(err, f"--set {assignment.split('=')[0]}", "magnitude at most 1e+09")


# --------------------------------------------------------------------------------------
# Scenario paths that are not small regular files
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("path", ["/dev/zero", "/dev/urandom", "/dev/null"])
def test_a_device_is_refused_before_it_is_read(path):
    with pytest.raises(ConfigError, match=rf"^{path}: cannot read scenario file: not a regular "
                                          rf"file"):
        scenario_io.read_scenario(path)


def test_a_fifo_is_refused_without_opening_it(tmp_path):
    fifo = tmp_path / "s.toml"
    os.mkfifo(fifo)                # opening it would wait for a writer for ever
    with pytest.raises(ConfigError, match="not a regular file"):
        scenario_io.read_scenario(fifo)


def test_a_folder_is_refused(tmp_path):
    with pytest.raises(ConfigError, match="cannot read scenario file: it is a directory"):
        scenario_io.read_scenario(tmp_path)


def test_a_scenario_larger_than_the_cap_is_refused(tmp_path):
    path = tmp_path / "big.toml"
    with open(path, "wb") as fh:                       # sparse: costs no disk
        fh.truncate(scenario_io.MAX_SCENARIO_BYTES + 1)
    assert stat.S_ISREG(os.stat(path).st_mode)
    with pytest.raises(ConfigError, match=r"big.toml: scenario file is 16777217 bytes, more "
                                          r"than the 16777216"):
        scenario_io.read_scenario(path)


def test_a_device_scenario_is_one_error_line():
    code, _, err = sim(*QUICK, "--scenario", "/dev/zero")
    assert code == 2
    one_error(err, "/dev/zero", "not a regular file")


# --------------------------------------------------------------------------------------
# Errors found after loading name the file or option that set the value
# --------------------------------------------------------------------------------------
def test_world_errors_name_the_scenario_file(tmp_path):
    path = scenario(tmp_path, "obstacles = [[1, 1, 2, 2], [2, 2, 2, 2]]\n")
    cfg = config.load_config(path)
    with pytest.raises(ConfigError, match=rf"^{path}: obstacles\[1\]: overlaps"):
        with config.naming_sources(cfg):
            fs.make_world(cfg)


def test_a_name_left_at_its_default_gets_no_source(tmp_path):
    cfg = config.load_config(scenario(tmp_path, "robots = 4\n"))
    with pytest.raises(ConfigError, match=r"^target: boom"):
        with config.naming_sources(cfg):
            raise ConfigError("target: boom")


def test_nested_blocks_name_the_source_once(tmp_path):
    path = scenario(tmp_path, "target = [1, 1]\n")
    cfg = config.load_config(path)
    with pytest.raises(ConfigError) as info:
        with config.naming_sources(cfg), config.naming_sources(cfg):
            raise ConfigError("target: boom")
    assert str(info.value) == f"{path}: target: boom"


def test_strategy_errors_name_their_source_on_the_command_line(tmp_path):
    scenario(tmp_path, "route = [[3, 3]]\n")
    code, _, err = sim(*QUICK, "--scenario", "s.toml", cwd=tmp_path)
    assert code == 2
    one_error(err, "s.toml: route[0]: (3, 3) lies inside obstacles[1]")
    # Clear of O2 by more than the radius, not by radius + planner margin.
    code, _, err = sim(*QUICK, "--strategy", "astar", "--set", "target=[3, 5.35]")
    assert code == 2
    one_error(err, "--set target: target: (3, 5.35) lies inside obstacles[1] inflated")


# --------------------------------------------------------------------------------------
# Route points a robot cannot stand on; reactive legs longer than the sensing range
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("strategy", ["reactive", "waypoints"])
@pytest.mark.parametrize("point, message", [
    ((8.2, 5.6), r"route\[3\]: \(8.2, 5.6\) lies inside obstacles\[2\]"),
    ((3.0, 5.25), r"route\[3\]: \(3, 5.25\) is 0.05 m from obstacles\[1\], closer than the "
                  r"robot radius 0.105 m"),
    ((9.95, 5.0), r"route\[3\]: \(9.95, 5\) is 0.05 m from the arena wall"),
])
def test_a_route_point_a_robot_cannot_stand_on_is_an_error(strategy, point, message):
    route = list(config.ROUTE)
    route[3] = point
    cfg = config.default_config().replace(route=route, strategy=strategy)
    with pytest.raises(navigation.NavigationError, match=message):
        fs.make_world(cfg)


def test_a_route_point_just_clear_of_an_obstacle_is_accepted():
    route = list(config.ROUTE)
    route[3] = (8.6, 6.4 + 0.106)          # 0.106 m above O3's vertex (8.6, 6.4)
    fs.make_world(config.default_config().replace(route=route))


def test_strategies_that_ignore_the_route_ignore_a_bad_route_point():
    route = list(config.ROUTE)
    route[3] = (8.2, 5.6)
    fs.make_world(config.default_config().replace(route=route, strategy="potential_field"))


def test_a_bad_route_point_is_one_error_line_naming_point_and_obstacle():
    code, _, err = sim(*QUICK, "--set", "route=[[2.6, 8.2], [8.2, 5.6]]")
    assert code == 2
    one_error(err, "--set route: route[1]: (8.2, 5.6) lies inside obstacles[2]")


def test_a_reactive_leg_longer_than_the_landmark_range_warns_once():
    """5.81 m on: the next landmark's intensity there, 1 / 5.81^2 = 0.0296, is below the
    threshold 1 / 3.5^2 = 0.0816."""
    cfg = config.default_config().replace(route=[(2.6, 8.2), (8.4, 8.6)])
    with pytest.warns(navigation.RouteWarning, match=r"route\[0\] -> route\[1\]: 5.81 m, the "
                                                    r"next landmark's intensity there 0.0296 is "
                                                    r"below landmark_threshold 0.0816") as caught:
        fs.make_world(cfg)
    assert len(caught) == 1
    with pytest.warns(navigation.RouteWarning, match=r"route\[2\] -> the target: 5.91 m"):
        fs.make_world(cfg.replace(route=[(2.6, 8.2), (5.4, 9.2), (7.9, 8.4)]))


def test_waypoints_and_the_default_route_give_no_warning():
    cfg = config.default_config()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fs.make_world(cfg)
        fs.make_world(cfg.replace(strategy="waypoints", route=[(2.6, 8.2), (8.4, 8.6)]))


def test_a_long_reactive_leg_is_one_warning_line_and_the_run_goes_on():
    code, out, err = sim(*QUICK, "--set", "route=[[2.6, 8.2], [8.4, 8.6]]", "--json")
    assert code == 0 and '"robots": 3' in out
    assert len(err) == 1 and err[0].startswith("warning: route[0] -> route[1]: 5.81 m"), err


# --------------------------------------------------------------------------------------
# Did you mean
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("value, choices, hint", [
    ("robot", config._FIELD_NAMES, "robots"),
    ("astr", navigation.strategy_names(), "astar"),
    ("potential-field", navigation.strategy_names(), "potential_field"),
    ("Reactive", navigation.strategy_names(), "reactive"),
    ("centroids", config.COMPLETIONS, "centroid"),
    ("xyz", config.COMPLETIONS, None),
])
def test_suggest(value, choices, hint):
    expected = f" (did you mean {hint!r}?)" if hint else ""
    assert config.suggest(value, choices) == expected


@pytest.mark.parametrize("sets, message", [
    (["robot=3"], r"--set robot: unknown config name 'robot' \(did you mean 'robots'\?\)"),
    (["weight-homeing=2"], r"unknown config name 'weight-homeing' \(did you mean "
                           r"'weight_homing'\?\)"),
    (["completion=centroids"], r"completion: unknown completion 'centroids' \(did you mean "
                               r"'centroid'\?\); choose one of centroid, first"),
    (["speed_mode=randon"], r"speed_mode: unknown speed mode 'randon' \(did you mean 'random'\?\)"),
    (["neighbourhood=spars"], r"neighbourhood: unknown neighbourhood 'spars' \(did you mean 'sparse'\?\)"),
    (["robot_profile=waffle"], r"robot_profile: unknown profile 'waffle' \(did you mean "
                               r"'waffle_pi'\?\)"),
    (['moving_obstacles=[{index = 0, rule = "bounc", velocity = [1, 0]}]'],
     r"rule: expected one of bounce, jump, got 'bounc' \(did you mean 'bounce'\?\)"),
    (['moving_obstacles=[{index = 0, rule = "bounce", velocty = [1, 0]}]'],
     r"unknown key\(s\) 'velocty' \(did you mean 'velocity'\?\)"),
    (["obstacles=[{rectangle = [1, 1, 1, 1]}]"], r"got \['rectangle'\] \(did you mean 'rect'\?\)"),
])
def test_unknown_names_get_a_suggestion(sets, message):
    with pytest.raises(ConfigError, match=message):
        config.load_config(sets=sets)


def test_an_unknown_key_in_a_scenario_file_gets_a_suggestion(tmp_path):
    path = scenario(tmp_path, "robot = 3\n")
    with pytest.raises(ConfigError, match=rf"^{path}: unknown config name 'robot' \(did you "
                                          rf"mean 'robots'\?\)"):
        config.load_config(path)


@pytest.mark.parametrize("name, hint", [("astr", "astar"), ("potential-field", "potential_field")])
def test_unknown_strategies_get_a_suggestion(name, hint):
    cfg = config.load_config(overrides={"strategy": name})
    with pytest.raises(navigation.NavigationError,
                       match=rf"^command line: strategy: unknown strategy '{name}' \(did you "
                             rf"mean '{hint}'\?\); choose one of reactive"):
        navigation.make_strategy(cfg)
    code, _, err = sim(*QUICK, "--strategy", name)
    assert code == 2
    one_error(err, f"unknown strategy '{name}' (did you mean '{hint}'?)")
