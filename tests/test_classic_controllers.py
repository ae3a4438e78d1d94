"""The classic flocking controllers: reynolds, olfati_saber, vicsek, vasarhelyi.

Each one: the same seed gives the same run, a run alone equals the same run in a
batch bit for bit, the safety invariant holds, bad parameters are one error line,
it works without an attractor and on every neighbourhood, and it completes the
default task with a few robots. Their building blocks (the sigma-norm, bump and
action functions, the braking curve) are checked at known points, and each rule's
direction on small constructed states.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import batch
import behaviors
import config
import controllers
import flocking_sim as fs
from controllers import CONTROLLERS, Sensed

CLASSIC = ["reynolds", "olfati_saber", "vicsek", "vasarhelyi"]


def free_config(**overrides):
    """The default config without obstacles (a 10 m x 10 m box), with ``overrides``."""
    return config.load_config(overrides={"obstacles": [], **overrides})


def sensed_of(cfg, pos, vel, attractor=None, sparse=False) -> Sensed:
    """What robots at ``pos`` (n, 2) moving at ``vel`` (n, 2) sense, in ``cfg``'s world."""
    pos = np.asarray(pos, dtype=float)
    vel = np.asarray(vel, dtype=float)
    world = fs.make_world(cfg)
    if sparse:
        nb = behaviors.sparse_neighbourhood(pos, cfg.sensing_range, cfg.avoidance_distance)
    else:
        nb = behaviors.neighbourhood(pos, cfg.sensing_range, cfg.avoidance_distance)
    env = behaviors.surroundings(pos, world.obstacles, world.arena)
    if attractor is None:
        attractor = np.full(pos.shape, np.nan)
    speeds = np.full(len(pos), cfg.max_speed)
    return Sensed(pos, vel, speeds, np.asarray(attractor, dtype=float), nb, env)


def output(name, sensed, cfg, seed=0):
    return CONTROLLERS.get(name)(sensed, cfg, np.random.default_rng(seed))


def angle(v) -> float:
    return math.atan2(v[1], v[0])


# --------------------------------------------------------------------------------------
# Every controller
# --------------------------------------------------------------------------------------
def test_controller_help_lists_every_controller_on_one_line(capsys):
    assert fs.main(["--controller", "help"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == list(CONTROLLERS.names())
    assert set(CLASSIC) <= set(CONTROLLERS.names())
    for line in lines:
        assert len(line.split(maxsplit=1)[1]) > 20         # a help text, not just a name


@pytest.mark.parametrize("name", CLASSIC)
def test_same_seed_same_run_another_seed_another(name):
    cfg = config.load_config(overrides={"robots": 8, "max_time": 3.0, "controller": name})
    a, b, c = fs.run(cfg, seed=5), fs.run(cfg, seed=5), fs.run(cfg, seed=6)
    assert np.array_equal(a.trajectory["positions"], b.trajectory["positions"])
    assert np.array_equal(a.trajectory["velocities"], b.trajectory["velocities"])
    assert not np.array_equal(a.trajectory["positions"], c.trajectory["positions"])


@pytest.mark.parametrize("name", CLASSIC)
def test_a_run_alone_equals_the_same_run_in_a_batch(name):
    cfg = config.load_config(overrides={"robots": 10, "max_time": 4.0, "controller": name,
                                        "speed_mode": "random"})
    seeds = [3, 4, 5]
    for seed, result in zip(seeds, batch.run_batch(cfg, seeds, record=True)):
        single = fs.run(cfg, seed=seed)
        for key in ("t", "positions", "velocities"):
            assert np.array_equal(result.trajectory[key], single.trajectory[key]), (seed, key)
        moved = result.trajectory["positions"][-1] - result.trajectory["positions"][0]
        assert np.abs(moved).max() > 0.3          # the robots did move


@pytest.mark.parametrize("name", CLASSIC)
def test_safety_invariant_holds_in_a_crowd(name):
    """30 robots started in a quarter of the arena: no overlap, no wall or obstacle
    contact, no robot above its speed at any step (the run counts each breach)."""
    cfg = config.load_config(overrides={"robots": 30, "max_time": 8.0, "controller": name,
                                        "start_region": (0.0, 5.0, 5.0, 10.0)})
    result = fs.run(cfg, seed=2)
    s = result.summary
    assert s["violations"] == 0
    assert s["min_separation_m"] >= 2 * cfg.radius and s["min_clearance_m"] >= 0
    speed = np.hypot(*np.moveaxis(result.trajectory["velocities"], -1, 0))
    assert speed.max() <= cfg.max_speed * (1 + 1e-9)


@pytest.mark.parametrize("name", CLASSIC)
def test_lidar_sensing_keeps_the_invariant(name):
    cfg = config.load_config(overrides={"robots": 6, "max_time": 2.0, "controller": name,
                                        "sensor": "lidar"})
    s = fs.run(cfg, seed=1, record=False).summary
    assert s["violations"] == 0


@pytest.mark.parametrize("name", CLASSIC)
def test_without_an_attractor_every_controller_still_steers(name):
    """STRATEGY "none" gives every robot a NaN attractor: no navigation term, finite
    output, and the robots still interact."""
    cfg = free_config(controller=name)
    rng = np.random.default_rng(7)
    pos = 4.0 + 2.0 * rng.random((6, 2))
    vel = 0.1 * (rng.random((6, 2)) - 0.5)
    out = output(name, sensed_of(cfg, pos, vel), cfg)
    assert out.shape == (6, 2) and np.isfinite(out).all()
    assert np.abs(out).max() > 0


@pytest.mark.parametrize("name", CLASSIC)
def test_dense_and_kd_tree_neighbourhoods_give_the_same_output(name):
    cfg = config.load_config(overrides={"controller": name})
    rng = np.random.default_rng(11)
    pos = np.column_stack([1.0 + 8.0 * rng.random(40), 5.5 + 4.0 * rng.random(40)])
    vel = 0.2 * (rng.random((40, 2)) - 0.5)
    attractor = np.where(rng.random((40, 1)) < 0.5, [[7.6, 2.5]], np.nan)
    dense = output(name, sensed_of(cfg, pos, vel, attractor), cfg)
    sparse = output(name, sensed_of(cfg, pos, vel, attractor, sparse=True), cfg)
    assert np.allclose(dense, sparse, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("name, sets, expected", [
    ("olfati_saber", "olfati_saber_a=6", "olfati_saber_a: must be at most olfati_saber_b"),
    ("olfati_saber", "olfati_saber_range_ratio=6", "beyond the sensing range 3.5 m"),
    ("olfati_saber", "olfati_saber_algorithm=3", "olfati_saber_algorithm: must be in [1, 2]"),
    ("reynolds", "reynolds_separation_radius=0.2", "must exceed the robot diameter 0.21 m"),
    ("vicsek", "vicsek_noise=7", "vicsek_noise: must be in [0, 6.28319]"),
    ("vasarhelyi", "vasarhelyi_p_shill=0", "vasarhelyi_p_shill: must be > 0"),
])
def test_a_bad_parameter_is_one_error_line(name, sets, expected, capsys):
    code = fs.main(["--no-video", "--max-time", "0.05", "--controller", name, "--set", sets])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("error: ") and expected in err, err


def test_olfati_saber_names_its_lattice_distance():
    name = CONTROLLERS.entry("olfati_saber").meta["lattice_distance"]
    assert getattr(config.default_config(), name) == config.OLFATI_SABER_DISTANCE


# --------------------------------------------------------------------------------------
# Each controller completes the default task with a few robots
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("name, overrides, seed", [
    ("reynolds", {}, 4),
    ("vasarhelyi", {}, 4),
    # A robot on Olfati-Saber's gradient whose attractor lies straight behind an
    # obstacle stops at the foot of the perpendicular (the gamma pull, normal to the
    # edge, balances the beta-agent): with the reactive landmarks most runs leave one
    # robot at obstacle O3, across the route's last leg. A planned route's points lie
    # in the open, so the controller completes the task on it.
    ("olfati_saber", {"strategy": "astar"}, 6),
    # Pure Vicsek (no homing) has no task to complete; with homing it still has no
    # obstacle avoidance, and heads into an obstacle between it and a landmark, so
    # it too follows a planned route.
    ("vicsek", {"strategy": "astar", "vicsek_homing": 1.0}, 0),
])
def test_completes_the_default_task_with_five_robots(name, overrides, seed):
    cfg = config.load_config(overrides={"robots": 5, "controller": name, **overrides})
    s = fs.run(cfg, seed=seed, record=False).summary
    assert s["success"] and s["violations"] == 0, s


# --------------------------------------------------------------------------------------
# reynolds
# --------------------------------------------------------------------------------------
ONLY = {"reynolds_separation": 0.0, "reynolds_alignment": 0.0, "reynolds_cohesion": 0.0,
        "reynolds_migration": 0.0, "reynolds_avoidance": 0.0, "reynolds_max_steering": 10.0}


def test_reynolds_separation_pushes_apart():
    cfg = free_config(**{**ONLY, "reynolds_separation": 1.0})
    pos = [[5.0, 5.0], [5.3, 5.1]]
    out = output("reynolds", sensed_of(cfg, pos, np.zeros((2, 2))), cfg)
    offset = np.subtract(pos[1], pos[0])
    assert out[0] @ offset < 0 and out[1] @ offset > 0
    assert np.allclose(out[0], -out[1])
    # Beyond the separation radius there is nothing to avoid.
    far = output("reynolds", sensed_of(cfg, [[5.0, 5.0], [6.0, 5.0]], np.zeros((2, 2))), cfg)
    assert np.array_equal(far, np.zeros((2, 2)))


def test_reynolds_cohesion_pulls_to_the_centroid():
    cfg = free_config(**{**ONLY, "reynolds_cohesion": 1.0})
    pos = np.array([[5.0, 5.0], [7.0, 5.0], [6.0, 7.0]])
    out = output("reynolds", sensed_of(cfg, pos, np.zeros((3, 2))), cfg)
    for i in range(3):
        centroid = np.delete(pos, i, axis=0).mean(axis=0)
        assert angle(out[i]) == pytest.approx(angle(centroid - pos[i]), abs=1e-12)


def test_reynolds_alignment_steers_to_the_mean_heading_and_the_sum_is_limited():
    cfg = free_config(**{**ONLY, "reynolds_alignment": 1.0, "reynolds_max_steering": 0.05})
    vel = [[0.2, 0.0], [0.0, 0.2]]
    out = output("reynolds", sensed_of(cfg, [[5.0, 5.0], [6.0, 5.0]], vel), cfg)
    # Robot 0 aims at robot 1's heading: desired (0, 0.22) - (0.2, 0).
    assert angle(out[0]) == pytest.approx(angle([-0.2, 0.22]), abs=1e-12)
    assert np.hypot(*out.T) == pytest.approx([0.05, 0.05])


# --------------------------------------------------------------------------------------
# olfati_saber
# --------------------------------------------------------------------------------------
def test_sigma_norm_and_bump_function_at_known_points():
    assert controllers.sigma_norm(np.array([0.0, math.sqrt(3.0)]), 1.0) == pytest.approx(
        [0.0, 1.0])
    assert controllers.sigma_norm(np.array(math.sqrt(30.0)), 0.1) == pytest.approx(10.0)
    z = np.array([-0.1, 0.0, 0.1, 0.2, 0.6, 1.0, 1.5])
    assert controllers.bump(z, 0.2) == pytest.approx([0.0, 1.0, 1.0, 1.0, 0.5, 0.0, 0.0])
    # (1 + cos(pi (0.3 - 0.2) / 0.8)) / 2
    assert controllers.bump(np.array(0.3), 0.2) == pytest.approx(
        0.5 * (1 + math.cos(math.pi / 8)))
    assert controllers.bump(np.array([0.5, 0.99, 1.0]), 1.0) == pytest.approx([1, 1, 0])


def test_action_function_is_zero_at_zero_between_minus_b_and_a():
    for a, b in ((5.0, 5.0), (1.0, 5.0)):
        assert controllers.action(np.array(0.0), a, b) == pytest.approx(0.0, abs=1e-15)
        assert controllers.action(np.array([-1e9, 1e9]), a, b) == pytest.approx([-b, a])


def test_phi_alpha_vanishes_at_the_lattice_distance_repels_closer_attracts_farther():
    cfg = config.default_config()
    eps, d = cfg.olfati_saber_epsilon, cfg.olfati_saber_distance
    r = cfg.olfati_saber_range_ratio * d
    unit = d / controllers.PAPER_LATTICE_DISTANCE        # the paper's length unit, metres
    d_alpha = float(controllers.sigma_norm(np.array(d / unit), eps))
    r_alpha = float(controllers.sigma_norm(np.array(r / unit), eps))

    def phi(q):
        z = controllers.sigma_norm(np.asarray(q, dtype=float) / unit, eps)
        return controllers.phi_alpha(z, d_alpha, r_alpha, cfg.olfati_saber_h_alpha,
                                     cfg.olfati_saber_a, cfg.olfati_saber_b)

    assert phi(d) == pytest.approx(0.0, abs=1e-12)
    assert (phi([0.21, 0.4, 0.6, 0.69]) < 0).all()
    assert (phi([0.71, 0.75, 0.8]) > 0).all()
    assert np.array_equal(phi([r, 1.0, 3.0]), np.zeros(3))


def test_olfati_saber_pairs_repel_inside_the_lattice_distance_and_attract_beyond():
    cfg = free_config(olfati_saber_algorithm=1)
    still = np.zeros((2, 2))
    for gap, sign in ((0.4, -1), (0.78, 1)):
        out = output("olfati_saber", sensed_of(cfg, [[5.0, 5.0], [5.0 + gap, 5.0]], still),
                     cfg)
        assert sign * out[0, 0] > 0 and out[0, 1] == 0
        assert np.array_equal(out[0], -out[1])
    at_d = output("olfati_saber", sensed_of(cfg, [[5.0, 5.0], [5.7, 5.0]], still), cfg)
    assert np.abs(at_d).max() < 1e-12


def test_olfati_saber_consensus_matches_velocities():
    cfg = free_config(olfati_saber_algorithm=1)
    out = output("olfati_saber", sensed_of(cfg, [[5.0, 5.0], [5.7, 5.0]],
                                           [[0.1, 0.0], [0.0, 0.1]]), cfg)
    # At the lattice distance only the consensus term acts: along v_j - v_i.
    assert angle(out[0]) == pytest.approx(angle([-0.1, 0.1]), abs=1e-9)


def test_olfati_saber_beta_agent_pushes_off_a_wall_and_damps_the_approach():
    cfg = free_config(olfati_saber_algorithm=1)
    toward = output("olfati_saber", sensed_of(cfg, [[0.25, 5.0]], [[-0.1, 0.0]]), cfg)
    resting = output("olfati_saber", sensed_of(cfg, [[0.25, 5.0]], [[0.0, 0.0]]), cfg)
    assert resting[0, 0] > 0 and resting[0, 1] == 0
    assert toward[0, 0] > resting[0, 0]              # the normal velocity is damped too
    # Farther than d' = 0.42 m from every boundary: no beta-agent.
    alone = output("olfati_saber", sensed_of(cfg, [[5.0, 5.0]], [[-0.1, 0.0]]), cfg)
    assert np.array_equal(alone, np.zeros((1, 2)))


def test_olfati_saber_gamma_term_only_with_algorithm_2_and_an_attractor():
    pos, vel = [[5.0, 5.0]], [[0.0, 0.0]]
    two = free_config(olfati_saber_algorithm=2)
    one = free_config(olfati_saber_algorithm=1)
    pulled = output("olfati_saber", sensed_of(two, pos, vel, [[8.0, 5.0]]), two)
    assert pulled[0, 0] > 0 and pulled[0, 1] == 0
    # Algorithm 2's linear feedback: 3 m away, c1_gamma x 3 m (the robot at rest).
    assert pulled[0, 0] == pytest.approx(two.olfati_saber_c1_gamma * 3)
    assert np.array_equal(output("olfati_saber", sensed_of(one, pos, vel, [[8.0, 5.0]]), one),
                          np.zeros((1, 2)))
    assert np.array_equal(output("olfati_saber", sensed_of(two, pos, vel), two),
                          np.zeros((1, 2)))


def test_olfati_saber_bounded_pull_is_sigma_1_of_the_offset_and_stays_below_c1():
    cfg = free_config(olfati_saber_gamma_pull="bounded", arena=[0.0, 200.0, 0.0, 200.0])
    c1, unit = cfg.olfati_saber_c1_gamma, cfg.olfati_saber_distance / 7
    pulls = []
    for gap in (0.05, 0.3, 3.0, 30.0, 150.0):
        pulled = output("olfati_saber", sensed_of(cfg, [[5.0, 5.0]], [[0.0, 0.0]],
                                                  [[5.0 + 0.6 * gap, 5.0 + 0.8 * gap]]), cfg)
        z = gap / unit                       # the offset in the paper's units
        assert np.hypot(*pulled[0]) == pytest.approx(c1 * unit * z / math.sqrt(1 + z * z))
        assert angle(pulled[0]) == pytest.approx(math.atan2(0.8, 0.6))
        pulls.append(np.hypot(*pulled[0]))
    # Near the attractor it is the linear pull; far away it saturates below c1 x unit.
    assert pulls[0] == pytest.approx(c1 * 0.05, rel=0.15)
    assert np.all(np.diff(pulls) > 0) and pulls[-1] < c1 * unit
    assert pulls[-1] == pytest.approx(c1 * unit, rel=1e-4)
    # Two robots far apart: each one's pull is sigma_1 of its own offset.
    pulled = output("olfati_saber", sensed_of(cfg, [[5.0, 5.0], [50.0, 50.0]], np.zeros((2, 2)),
                                              [[8.0, 5.0], [50.0, 49.7]]), cfg)
    for k, gap in enumerate((3.0, 0.3)):
        z = gap / unit
        assert np.hypot(*pulled[k]) == pytest.approx(c1 * unit * z / math.sqrt(1 + z * z))


def test_olfati_saber_algorithm_2_with_the_bounded_pull_settles_into_one_lattice():
    """The paper's headline on a small flock: from a random start (several groups on the
    proximity net of range r), a fixed gamma-agent gathers one connected net whose
    neighbours stand at the lattice distance d (deviation energy near 0), with no
    help from the safety backstop."""
    import metrics
    from scipy.spatial.distance import pdist, squareform

    cfg = config.load_config(overrides={
        "obstacles": [], "arena": [0.0, 20.0, 0.0, 20.0], "start_region": [7.5, 12.5, 7.5, 12.5],
        "target": [10.0, 10.0], "robots": 20, "max_time": 80.0, "controller": "olfati_saber",
        "strategy": "rendezvous", "olfati_saber_gamma_pull": "bounded"})
    recorder = metrics.MetricsRecorder(cfg, every=1000, graph_range=metrics.lattice_range(cfg))
    result = fs.run(cfg, seed=1, record=False, on_step=recorder)
    first, last = recorder.rows[0], recorder.rows[-1]
    assert first["fragments"] > 1 and last["fragments"] == 1 and last["connectivity"] == 1.0
    assert last["deviation_energy"] < 1e-4 < first["deviation_energy"] / 100
    gaps = squareform(pdist(result.final_state.pos))
    np.fill_diagonal(gaps, np.inf)
    assert np.abs(gaps.min(axis=1) / cfg.olfati_saber_distance - 1).max() < 0.02
    assert result.summary["interventions"] == 0


# --------------------------------------------------------------------------------------
# vicsek
# --------------------------------------------------------------------------------------
def test_vicsek_without_noise_aligns_two_neighbours_to_their_mean_heading():
    cfg = free_config(vicsek_noise=0.0)
    out = output("vicsek", sensed_of(cfg, [[5.0, 5.0], [6.0, 5.0]],
                                     [[0.2, 0.0], [0.0, 0.1]]), cfg)
    for v in out:
        assert angle(v) == pytest.approx(math.pi / 4, abs=1e-12)
        assert np.hypot(*v) == pytest.approx(cfg.max_speed)
    # Out of range, each keeps its own heading.
    apart = output("vicsek", sensed_of(cfg, [[1.0, 5.0], [9.0, 5.0]],
                                       [[0.2, 0.0], [0.0, 0.1]]), cfg)
    assert angle(apart[0]) == pytest.approx(0.0, abs=1e-12)
    assert angle(apart[1]) == pytest.approx(math.pi / 2, abs=1e-12)


def test_vicsek_noise_is_uniform_within_its_width():
    cfg = free_config(vicsek_noise=1.0)
    sensed = sensed_of(cfg, [[1.0, 5.0], [9.0, 5.0]], [[0.2, 0.0], [0.2, 0.0]])
    rng = np.random.default_rng(3)
    headings = np.array([[angle(v) for v in controllers.vicsek(sensed, cfg, rng)]
                         for _ in range(400)]).ravel()
    assert headings.min() >= -0.5 and headings.max() <= 0.5
    assert headings.min() < -0.45 and headings.max() > 0.45
    assert abs(headings.mean()) < 0.05


def test_vicsek_robot_at_rest_draws_a_heading_and_homing_biases_it():
    cfg = free_config(vicsek_noise=0.0)
    rest = sensed_of(cfg, [[5.0, 5.0]], [[0.0, 0.0]])
    a, b = output("vicsek", rest, cfg, seed=1), output("vicsek", rest, cfg, seed=2)
    assert np.hypot(*a[0]) == pytest.approx(cfg.max_speed) and not np.allclose(a, b)
    homing = free_config(vicsek_noise=0.0, vicsek_homing=1.0)
    moving = sensed_of(homing, [[5.0, 5.0]], [[0.2, 0.0]], attractor=[[5.0, 8.0]])
    # Its own heading (1, 0) plus the attractor's direction (0, 1): 45 degrees.
    assert angle(output("vicsek", moving, homing)[0]) == pytest.approx(math.pi / 4)


# --------------------------------------------------------------------------------------
# vasarhelyi
# --------------------------------------------------------------------------------------
def test_braking_curve_at_known_points():
    D = controllers.braking_curve
    r = np.array([-1.0, 0.0, 0.25, 0.5, 1.0, 2.0, 3.0])
    # a = p = 1: linear r p up to r = a / p^2 = 1, then sqrt(2 r - 1).
    assert D(r, 1.0, 1.0) == pytest.approx([0, 0, 0.25, 0.5, 1.0, math.sqrt(3), math.sqrt(5)])
    assert D(np.array(2.0), 2.0, 4.0) == pytest.approx(math.sqrt(8 - 0.25))
    assert D(np.array(0.1), 2.0, 4.0) == pytest.approx(0.4)     # a / p^2 = 0.125
    assert D(np.array(np.inf), 1.0, 1.0) == np.inf


def test_vasarhelyi_alignment_acts_only_above_the_braking_curve():
    cfg = free_config(vasarhelyi_p_rep=0.0)
    vel = [[0.1, 0.0], [-0.1, 0.0]]
    # 1 m apart, inside r0_frict: the slack is v_frict and the 0.2 m/s difference is
    # damped, C_frict x (0.2 - v_frict) towards the other's velocity.
    near = output("vasarhelyi", sensed_of(cfg, [[4.5, 5.0], [5.5, 5.0]], vel), cfg)
    excess = cfg.vasarhelyi_c_frict * (0.2 - cfg.vasarhelyi_v_frict)
    assert near[0] == pytest.approx([cfg.vasarhelyi_v_flock - excess, 0.0])
    # 3 m apart the braking curve allows more than 0.2 m/s: no alignment at all.
    slack = controllers.braking_curve(np.array(3.0 - cfg.vasarhelyi_r0_frict),
                                      cfg.vasarhelyi_a_frict, cfg.vasarhelyi_p_frict)
    assert slack > 0.2
    far = output("vasarhelyi", sensed_of(cfg, [[3.5, 5.0], [6.5, 5.0]], vel), cfg)
    assert np.array_equal(far[0], [cfg.vasarhelyi_v_flock, 0.0])


def test_vasarhelyi_repulsion_pushes_apart_within_r0_rep():
    cfg = free_config()
    still = np.zeros((2, 2))
    out = output("vasarhelyi", sensed_of(cfg, [[5.0, 5.0], [5.3, 5.0]], still), cfg)
    push = cfg.vasarhelyi_p_rep * (cfg.vasarhelyi_r0_rep - 0.3)
    assert out[0] == pytest.approx([-push, 0.0]) and out[1] == pytest.approx([push, 0.0])


def free_flock(name, boundary, seed=1):
    """15 robots of controller ``name`` without a task for 80 s in a 7 m box (the
    middle half to start), walled or wrap-around: (run summary, metrics recorder)."""
    import metrics

    cfg = config.load_config(overrides={
        "strategy": "none", "obstacles": [], "route": [], "arena": [0.0, 7.0, 0.0, 7.0],
        "boundary": boundary, "start_region": [1.75, 5.25, 1.75, 5.25],
        "target": [3.5, 3.5], "robots": 15, "max_time": 80.0, "controller": name})
    recorder = metrics.MetricsRecorder(cfg, every=500)
    return fs.run(cfg, seed=seed, record=False, on_step=recorder).summary, recorder


@pytest.mark.parametrize("name", ["reynolds", "vasarhelyi"])
def test_one_ordered_flock_in_free_space(name):
    """Reynolds's and Vasarhelyi's classic result, in a wrap-around box: from random
    headings, one flock moving one way (order above 0.9), the robots kept apart by
    the controller, hardly ever by the safety backstop."""
    summary, recorder = free_flock(name, "periodic")
    late = [r for r in recorder.rows if r["t_s"] >= 20.0]
    assert recorder.rows[0]["order"] < 0.6                 # the random start
    assert min(r["order"] for r in late) > 0.9
    assert all(r["fragments"] == 1 for r in late)
    assert summary["violations"] == 0
    assert summary["interventions"] < 1e-3 * summary["steps"] * 15


def test_vasarhelyi_keeps_off_the_walls_without_the_backstop():
    summary, recorder = free_flock("vasarhelyi", "walls")
    assert summary["min_clearance_m"] > 0.2          # shill agents, not contact
    assert summary["interventions"] < 1e-3 * summary["steps"] * 15
    assert recorder.rows[-1]["order"] > 0.9


def test_vasarhelyi_shill_agent_turns_a_robot_off_a_wall():
    cfg = free_config()
    heading_in = output("vasarhelyi", sensed_of(cfg, [[0.2, 5.0]], [[-0.15, 0.0]]), cfg)
    assert heading_in[0, 0] > 0                       # away from the left wall
    # Mid-arena the shills ask nothing: self-propulsion alone.
    free = output("vasarhelyi", sensed_of(cfg, [[5.0, 5.0]], [[-0.15, 0.0]]), cfg)
    assert free[0] == pytest.approx([-cfg.vasarhelyi_v_flock, 0.0])
