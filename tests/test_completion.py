"""Completion detail: how many robots are in the target region when a run ends (the
stragglers are the rest), on a constructed flock."""

import dataclasses
import math

import numpy as np

import config
import flocking_sim as fs
from behaviors import surroundings


def test_the_straggler_count_on_a_constructed_flock():
    """Six robots round the target (7.6, 2.5): four within the 1.5 m target region
    (three at 1 m, one at 1.49 m), two outside (1.6 m and 5 m). One 10 ms step moves a
    robot at most 2.2 mm, so the count at the end is 4."""
    cfg = config.load_config(overrides={"robots": 6, "max_time": 0.01, "obstacles": []})
    target = np.array(cfg.target)
    at = [(1.0, 0.0), (1.0, 2.0), (1.0, 4.0), (1.49, 1.0), (1.6, 3.0), (5.0, 2.5)]
    pos = np.array([target + d * np.array([math.cos(a), math.sin(a)]) for d, a in at])
    runner = fs.Runner(cfg, seed=0, record=False)
    world, layout = runner.world, runner.layout
    env = surroundings(pos, world.obstacles, world.arena)
    pairs = layout.measure(pos)
    runner.state = dataclasses.replace(
        runner.state, pos=pos, vel=np.zeros_like(pos), nav=world.strategy.init(pos),
        pair_dist=pairs, env=env, min_separation=layout.separation(pairs, pos),
        min_clearance=float(env.clearance(cfg.radius).min()))
    summary = runner.run()[0].summary
    assert summary["robots_in_target_region"] == 4
    assert not summary["success"]              # the centroid is not within 0.5 m
