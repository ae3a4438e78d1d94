"""A calm flock on the paper's task: in transit robots turn no faster than a Burger can,
and the flock keeps its heading, at 5, 30 and 100 robots.

One run each of the default task (random start in E, reactive landmarks) from seed 0,
its metrics sampled as a sweep samples them (every ``METRICS_EVERY`` steps), over the
last 70 % of the run. Measured at config.py's following 6, aggregation 2.5, 0.5 m/s^2:

======  =====  ========================  ================  ===================
robots  time   share within 2.84 rad/s   order in transit  median turn (rad/s)
======  =====  ========================  ================  ===================
5       156 s  1.000                     0.832             0.44
30      49 s   1.000                     0.861             0.91
100     35 s   0.9996                    0.736             1.84
======  =====  ========================  ================  ===================

With following 1.5 and aggregation 0.5 the order is 0.57 at 30 robots and 0.46 at 100;
without inertia (no acceleration or turn limit) 41 % and 25 % of robot-steps turn
within the limit.

When issue 16 was filed (no inertia, following 1.5, aggregation 0.5) a robot's velocity
reversed within one step in 10 % of robot-steps at 30 robots and 34 % at 100, with
order 0.68 and 0.33. The thresholds below sit under the measured values and above
those. Order over many runs is the committed reproduction's (docs/reproduction/REPORT.md),
not a test's.
"""

import pytest

import config
import flocking_sim as fs
import metrics
from experiments import sweep_lib

TURN_SHARE = 0.99           # the issue's: 99 % of robot-steps within the turn limit


@pytest.mark.parametrize("robots, min_order", [(5, 0.7), (30, 0.7), (100, 0.7)])
def test_the_flock_in_transit_turns_within_the_burgers_limit_and_keeps_its_heading(
        robots, min_order):
    cfg = config.load_config(overrides={"robots": robots})
    recorder = metrics.MetricsRecorder(cfg, every=sweep_lib.METRICS_EVERY)
    result = fs.run(cfg, seed=0, record=False, on_step=recorder)
    flock = recorder.summary()
    assert result.summary["success"] and result.summary["violations"] == 0
    assert flock["transit_turning_within_limit"] >= TURN_SHARE, flock
    assert flock["transit_median_turn_rate_radps"] < cfg.max_turn_rate, flock
    assert flock["transit_order"] >= min_order, flock


# The paper's task at 5 robots, run 60 of the reproduction's sweep (master seed 0), at
# following 7: the four robots that reach the target first coast past it on each other's
# velocity and, having passed every landmark, find nothing to steer by
# (docs/measurements/flocking_weights.md, "Robots lost past the route").
COASTING_SEED = 2605821879575845318


def test_a_small_flock_carried_past_the_target_takes_the_route_up_again():
    cfg = config.load_config(overrides={"robots": 5, "max_time": 200.0, "weight_following": 7.0,
                                        "landmark_recovery": "any"})
    recovered = fs.run(cfg, seed=COASTING_SEED, record=False).summary
    assert recovered["success"] and recovered["robots_in_target_region"] >= 4, recovered
    lost = fs.run(cfg.replace(landmark_recovery="later"), seed=COASTING_SEED,
                  record=False).summary
    assert not lost["success"] and lost["robots_in_target_region"] <= 1, lost
