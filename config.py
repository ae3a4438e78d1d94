"""Global parameters of the flocking framework: the user's control panel.

Edit the constants below to make a new scenario, as the paper's "global variables"
were (Section III). Nothing reads them at run time except
:func:`parameters.default_config`, which freezes them into a checked ``Config``;
overrides (a TOML scenario file, ``--set NAME=VALUE``) build a new frozen config and
never reassign the constants.

Each constant is one entry: ``NAME: "kind [range] | what it is" = default``. The
annotation is all the framework needs to know of it: ``Config`` gets the field, scenario
files and ``--set`` accept it, values are checked against the kind and range, and the
README's parameter table and the error-case table list it (see ``parameters.py``).
Kinds: ``int``, ``float``, a unit (``m``, ``s``, ``m/s``: a float in that unit),
``one of a, b``, ``profile``, ``strategy``, ``controller``, ``point``, ``box``,
``points``, ``obstacles``, ``moving obstacles``, ``paths``; ranges ``> 0``, ``>= 0``,
``in (0, 1]``. A new behaviour's ``WEIGHT_<NAME>`` needs no entry here: it comes with
the behaviour's registration (``behaviors.BEHAVIOURS``).

Units: metres, seconds, metres per second. The arena is an axis-aligned rectangle
given as ``(xmin, xmax, ymin, ymax)``.
"""

# --------------------------------------------------------------------------------------
# Robot profiles (ROBOTIS specifications; the paper models both as holonomic discs)
# --------------------------------------------------------------------------------------
PROFILES = {
    "burger": {"radius": 0.105, "max_speed": 0.22, "max_turn_rate": 2.84},  # [m], [m/s], [rad/s]
    "waffle_pi": {"radius": 0.17, "max_speed": 0.26, "max_turn_rate": 1.82},
}

# --------------------------------------------------------------------------------------
# The system (paper, Section IV)
# --------------------------------------------------------------------------------------
ROBOTS: "int > 0 | population size n" = 30
ROBOT_PROFILE: "profile | burger (0.105 m, 0.22 m/s) or waffle_pi (0.17 m, 0.26 m/s); sets RADIUS and MAX_SPEED" = "burger"
RADIUS: "m > 0 | body disc, centre at the LiDAR" = PROFILES[ROBOT_PROFILE]["radius"]
MAX_SPEED: "m/s > 0 | maximum forward speed" = PROFILES[ROBOT_PROFILE]["max_speed"]
# Inertia (motion.py): each step a robot's velocity moves towards the desired one by at
# most MAX_ACCELERATION x DT and its heading turns by at most MAX_TURN_RATE x DT; 0 = no
# limit (the paper's robots, whose velocity is the desired one at once). 0.5 m/s^2 is a
# fifth of the acceleration ROBOTIS's navigation stack allows a Burger (acc_lim_x
# 2.5 m/s^2, turtlebot3_navigation2 burger.yaml): enough to reach full speed in under
# half a second, and it keeps the flock from vibrating between switching rules.
MAX_ACCELERATION: "m/s^2 >= 0 | largest change of velocity per second (0: none)" = 0.5
MAX_TURN_RATE: "rad/s >= 0 | fastest turn of the heading (0: none)" = PROFILES[ROBOT_PROFILE]["max_turn_rate"]
# How a robot moves: "holonomic", the paper's disc that moves in any direction at once,
# or "unicycle", a differential-drive TurtleBot3 that drives along its heading and turns
# at most MAX_TURN_RATE (motion.py: a heading controller, each step an exact arc). The
# angular limit 3.2 rad/s^2 is ROBOTIS's navigation stack's for a Burger (acc_lim_theta,
# turtlebot3_navigation2 burger.yaml); a unicycle's forward speed changes by at most
# MAX_ACCELERATION.
KINEMATICS: "one of holonomic, unicycle | holonomic discs (the paper) or differential drive" = "holonomic"
MAX_ANGULAR_ACCELERATION: "rad/s^2 >= 0 | unicycle: largest change of turn rate per second (0: none)" = 3.2
HEADING_GAIN: "1/s > 0 | unicycle: turn rate per radian of heading error" = 4.0
SENSING_RANGE: "m > 0 | 360 degree LiDAR range" = 3.5
# How a robot senses: "ideal", the paper's perfect sensing of every robot, wall and
# obstacle within SENSING_RANGE, or "lidar", a TurtleBot3 LDS-01 (lidar.py,
# perception.py): LIDAR_RAYS rays out to SENSING_RANGE, a scan every 1 / LIDAR_RATE s
# (between scans a robot acts on its last one), Gaussian range noise LIDAR_NOISE (the
# official TurtleBot3 Gazebo model's 0.01 m; the datasheet's +-5 % beyond 0.5 m is
# looser). Robots see each other only through the scan: positions from the returns on
# a disc, velocities from successive scans; walls and obstacles from the nearest return.
SENSOR: "one of ideal, lidar | perfect sensing (the paper) or the LDS-01 LiDAR" = "ideal"
LIDAR_RAYS: "int > 0 | lidar: rays per scan, evenly spaced round the robot" = 360
LIDAR_MIN_RANGE: "m >= 0 | lidar: nearer returns are invalid" = 0.12
LIDAR_RATE: "1/s > 0 | lidar: scans per second" = 5.0
LIDAR_NOISE: "m >= 0 | lidar: standard deviation of a range" = 0.01
# Faults (lidar): a neighbour in view missed in a scan, a scan reaching the controller
# late, and noise on the own position the strategies with global coordinates use
# (waypoints, planners, potential field; the reactive strategy senses bearings only).
LIDAR_MISS_PROBABILITY: "float in [0, 1] | lidar: chance that a neighbour in view is missed in a scan" = 0.0
SENSING_DELAY: "s >= 0 | lidar: a scan reaches the controller this long after it is taken" = 0.0
ODOMETRY_NOISE: "m >= 0 | lidar: standard deviation of a robot's own position estimate" = 0.0
AVOIDANCE_DISTANCE: "m > 0 | distance that starts the avoidance policy" = 0.5
TARGET_TOLERANCE: "m > 0 | final distance to the target" = 0.5
DT: "s > 0 | simulation time step" = 0.01
MAX_TIME: "s > 0 | simulated-time cap: every run ends" = 600.0
SEED: "seed >= 0 | master seed of the run's one numpy.random.Generator; \"time\": from the clock" = 0

# Per-robot speed = multiplier x MAX_SPEED. "constant": every robot uses
# SPEED_MULTIPLIER; "random": each robot draws its multiplier uniformly in
# [SPEED_MULTIPLIER_MIN, SPEED_MULTIPLIER] once at the start.
SPEED_MODE: "one of constant, random | per-robot speed rule" = "constant"
SPEED_MULTIPLIER: "float in (0, 1] | fraction of MAX_SPEED" = 1.0
SPEED_MULTIPLIER_MIN: "float >= 0 | lower bound for SPEED_MODE random" = 0.5

# --------------------------------------------------------------------------------------
# Behaviour weights (paper: "small homing, high avoidance, moderate aggregation").
# Each behaviour gives a dimensionless vector (1 = full speed); the weighted sum is
# limited to length 1 and scaled by the robot's speed. Homing alone moves a robot at
# full speed and avoidance (dispersion, safe wandering) outweighs it three to one.
# Following (velocity alignment) at 6 and aggregation at 2.5 were chosen by
# measurement from the paper's random start: order in transit at 30 robots 0.81 over
# 20 runs (0.79 over the reproduction's 100) against 0.60 at the earlier 1.5 and 0.5,
# and shorter runs from 30 robots up (docs/measurements/flocking_weights.md). Tight
# places want less alignment (the trap scenarios set 1.5 and 0.5).
# --------------------------------------------------------------------------------------
WEIGHT_SAFE_WANDERING: "float >= 0 | walls, obstacles, random escape" = 3.0
WEIGHT_FOLLOWING: "float >= 0 | match neighbours' velocity" = 6.0
WEIGHT_AGGREGATION: "float >= 0 | towards neighbours' centroid" = 2.5
# Aggregation towards the centroid of every neighbour in sensing range (0), or of the
# k nearest (the paper: "towards its nearest neighbors").
AGGREGATION_NEIGHBOURS: "int >= 0 | aggregate towards this many nearest neighbours (0: all in range)" = 0
WEIGHT_DISPERSION: "float >= 0 | away from robots closer than AVOIDANCE_DISTANCE" = 3.0
WEIGHT_HOMING: "float >= 0 | towards the navigation attractor" = 1.0
WEIGHT_WANDERING: "float >= 0 | explore while no landmark is in sight" = 1.0
WANDER_DRIFT: "rad/s >= 0 | how fast a wandering robot's heading drifts at random" = 2.0

# --------------------------------------------------------------------------------------
# The environment W and the obstacles O (disjoint, inside the arena)
# --------------------------------------------------------------------------------------
ARENA: "box | the arena: xmin, xmax, ymin, ymax" = (0.0, 10.0, 0.0, 10.0)
# "walls" around the arena (the paper), or "periodic": a wrap-around arena without
# walls, where a robot leaving one side enters the opposite one and distances are
# minimum images (the box of the classic flocking results; free flocking only:
# STRATEGY "none", ideal sensing, the dense neighbourhood).
BOUNDARY: "one of walls, periodic | walls around the arena, or a wrap-around arena" = "walls"
# The paper's tests start "Random in E": anywhere in the free space of the arena.
# experiments/scenarios/quarter_start.toml starts in the upper-left quarter instead.
START_REGION: "box | robots start uniformly in its free space (the whole arena: random in E)" = (0.0, 10.0, 0.0, 10.0)
START_CLEARANCE: "m >= 0 | a start keeps each robot's edge this far from walls and obstacles" = 0.1
# Each obstacle is a rectangle (x, y, width, height) with (x, y) its lower-left
# corner, or a simple polygon given as a list of at least three (x, y) vertices.
OBSTACLES: "obstacles | rectangles (x, y, w, h) or polygons ((x, y), ...), disjoint" = (
    (4.9, 7.2, 1.0, 1.2),                     # O1: in the top corridor, the flock passes over it
    (2.0, 1.8, 3.6, 3.4),                     # O2: central block, forces the clockwise route
    ((7.6, 5.0), (8.8, 5.2), (8.6, 6.4), (7.5, 6.0)),  # O3: across the right-hand leg
)

# Moving obstacles (the paper's "dynamic conditions making the obstacles change their
# position every so often"). Each entry names an obstacle by its index in OBSTACLES:
#   {"index": 0, "rule": "bounce", "velocity": (0.05, 0.0)}   # [m/s], bounces off
#       walls, other obstacles and robots
#   {"index": 2, "rule": "jump", "period": 30.0}              # [s], jumps to a random
#       free place every period
# An obstacle never moves onto a robot: a move that would is not made.
MOVING_OBSTACLES: "moving obstacles | {index, rule = bounce, velocity} or {index, rule = jump, period}" = ()

# --------------------------------------------------------------------------------------
# Navigation
# --------------------------------------------------------------------------------------
STRATEGY: "strategy | how robots find the target (--strategy help lists them)" = "reactive"
TARGET: "point | the lower-right target point" = (7.6, 2.5)
# Clockwise route: along the top, then down the right side. Used by "waypoints"
# (global coordinates, all known) and, as intensity landmarks, by "reactive". The
# target is always the route's last point. Consecutive points are less than 3.5 m
# apart, so a robot standing at one landmark senses the next.
ROUTE: "points | route points or landmarks before the target" = (
    (2.6, 8.2),
    (5.4, 9.2),
    (7.9, 8.4),
    (8.4, 6.9),
    (8.2, 4.4),
)
# The paper's "acceptable range to define that it has reached a certain point", +-0.5 m
# (Section II).
WAYPOINT_REACH: "m > 0 | a robot this close to its route point or landmark moves on (the paper's +-0.5 m)" = 0.5
# "reactive" landmarks are beacons: a robot senses a landmark's bearing and its
# intensity strength / d^2 (inverse square, d metres away) where that is at least
# LANDMARK_THRESHOLD; 1 / 3.5^2 senses a strength-1 landmark to 3.5 m, the paper's
# sensing range. Strengths are listed in ROUTE's order, then the target's.
LANDMARK_STRENGTHS: "numbers | each landmark's intensity at 1 m, ROUTE's order then the target (empty: all 1)" = ()
LANDMARK_THRESHOLD: "float > 0 | the weakest landmark intensity a robot senses" = 1 / 3.5 ** 2
LANDMARK_NOISE: "float >= 0 | relative standard deviation of a sensed intensity (0: perfect, as the paper)" = 0.0
# A reactive robot that senses neither its landmark nor the next heads for the first
# later landmark it senses ("later"); "any" also sends it, when it senses no later one,
# to the latest landmark it senses, so a robot the flock carried away from the route
# after it had passed its landmarks takes the route up again instead of wandering
# (docs/measurements/flocking_weights.md, "Robots lost past the route").
LANDMARK_RECOVERY: "one of later, any | a lost reactive robot: the first later landmark it senses (later), or else the latest it senses (any)" = "later"
# Global planners ("dijkstra", "astar") and the potential field ("potential_field").
GRID_RESOLUTION: "m > 0 | occupancy-grid cell size" = 0.1
PLANNER_MARGIN: "m >= 0 | obstacle inflation beyond the robot radius" = 0.1
PF_INFLUENCE: "m > 0 | obstacles and walls repel within this distance" = 1.0
PF_REPULSION_GAIN: "float >= 0 | repulsion strength relative to attraction" = 1.0
PF_STALL_TIME: "s > 0 | a robot this long without progress escapes" = 5.0

# Task completion: "centroid" (flock centroid within TARGET_TOLERANCE of TARGET),
# "first" (any robot within), "fraction" (COMPLETION_FRACTION of robots within),
# "all" (every robot within TARGET_REGION_RADIUS of TARGET).
COMPLETION: "one of centroid, first, fraction, all | when the task is done" = "centroid"
COMPLETION_FRACTION: "float in (0, 1] | share of robots for COMPLETION fraction" = 0.5
TARGET_REGION_RADIUS: "m > 0 | the target region for fraction and all" = 1.5

RECORD_EVERY: "int > 0 | keep every RECORD_EVERY-th step in the trajectory" = 1

# Neighbourhoods: "dense" (pdist + squareform, an n x n matrix), "sparse" (pairs
# within sensing range from a k-d tree), or "auto": sparse above SPARSE_ABOVE robots
# (the measured crossover is near 250 robots, benchmarks/README.md).
NEIGHBOURHOOD: "one of auto, dense, sparse | dense matrices, a k-d tree, or auto: the tree above SPARSE_ABOVE robots" = "auto"
SPARSE_ABOVE: "int >= 0 | auto uses the k-d tree above this many robots" = 300

# --------------------------------------------------------------------------------------
# Controller and plugins
# --------------------------------------------------------------------------------------
# What each robot does with what it senses: "paper" is the weighted sum of the
# behaviours above (`python flocking_sim.py --controller help` lists the others).
CONTROLLER: "controller | what each robot does with what it senses (--controller help lists them)" = "paper"
# User .py files that register behaviours, strategies or controllers (plugins.py);
# a scenario file's `plugins` are relative to that file.
PLUGINS: "paths | user .py files that register behaviours, strategies or controllers (docs/extending.md)" = ()

# --------------------------------------------------------------------------------------
# The classic flocking controllers (controllers.py; --controller NAME). Each one's
# parameters below, with where they come from. Lengths, speeds and times of the
# published values are scaled to the TurtleBot3 Burger (0.105 m radius, 0.22 m/s,
# 3.5 m sensing); each block says how.
# --------------------------------------------------------------------------------------
# reynolds: boids (Reynolds 1987, "Flocks, herds and schools", SIGGRAPH) in the steering
# form of Reynolds 1999 ("Steering behaviors for autonomous characters", GDC): each rule
# gives a desired velocity at the robot's speed, its steering is desired - current
# velocity times the rule's gain, and the sum is limited to the largest steering
# acceleration. Alignment and cohesion use every robot sensed; the migration rule
# heads for the navigation attractor; the avoidance rule steers away from walls and
# obstacles nearer than the separation radius (Reynolds 1987's environmental
# obstacle avoidance). The gains favour separation and avoidance over flocking,
# as Reynolds's priority order does (collision avoidance first).
REYNOLDS_SEPARATION: "1/s >= 0 | reynolds: gain of separation, away from robots within REYNOLDS_SEPARATION_RADIUS" = 4.0
REYNOLDS_ALIGNMENT: "1/s >= 0 | reynolds: gain of alignment, towards the mean heading of the robots sensed" = 1.0
REYNOLDS_COHESION: "1/s >= 0 | reynolds: gain of cohesion, towards the centroid of the robots sensed" = 1.0
REYNOLDS_MIGRATION: "1/s >= 0 | reynolds: gain of migration, towards the navigation attractor" = 1.0
REYNOLDS_AVOIDANCE: "1/s >= 0 | reynolds: gain of steering away from walls and obstacles within REYNOLDS_SEPARATION_RADIUS" = 6.0
REYNOLDS_SEPARATION_RADIUS: "m > 0 | reynolds: robots and boundaries closer than this (from the centre) are avoided" = 0.5
REYNOLDS_MAX_STEERING: "m/s^2 > 0 | reynolds: largest steering acceleration (Reynolds's max_force per unit mass)" = 0.5
# olfati_saber: Olfati-Saber 2006 ("Flocking for multi-agent dynamic systems:
# algorithms and theory", IEEE TAC 51(3)), Algorithm 2 (alpha-lattice: gradient of the
# pair potential of action function phi_alpha plus velocity consensus, and the gamma
# navigation term towards the attractor) with the obstacle beta-agents of Algorithm 3
# at each wall and at the nearest obstacle point. ALGORITHM 1 drops the gamma term
# (free flocking, which fragments from a random start). The shape parameters are the
# paper's simulation values (Section VIII: a = b = 5, h = 0.2 for phi_alpha and 0.9 for
# phi_beta, epsilon = 0.1, r = 1.2 d, d' = 0.6 d), in the paper's own units: its length
# unit is mapped to d / 7 (its d = 7 becomes OLFATI_SABER_DISTANCE, 0.7 m: a gap of
# 0.49 m between Burgers) and its time unit to 1 s, so the sigma-norm, phi_alpha and
# phi_beta have the paper's shapes and its accelerations come out times d / 7 in m/s^2
# (a = 5: 0.5 m/s^2, the Burger's MAX_ACCELERATION). Gains: c2 = 2 sqrt(c1) for each
# term, as the paper's simulations; c1_gamma is small, as the navigation feedback is
# linear in the distance to the attractor (a landmark up to 3.5 m away). GAMMA_PULL
# "bounded" is the pull of the paper's simulations, -c1 sigma_1(q - q_r) with
# sigma_1(z) = z / sqrt(1 + |z|^2) in its units: at most c1 x d / 7 m/s^2, so robots
# gather slowly (about 0.02 m/s at c1 = 0.2), but the pull does not grow with the
# distance, nor press the outer robots into the inner ones: the lattice forms.
OLFATI_SABER_ALGORITHM: "int in [1, 2] | olfati_saber: 1 (no gamma term: free flocking) or 2 (with the navigation term)" = 2
OLFATI_SABER_DISTANCE: "m > 0 | olfati_saber: lattice distance d, centre to centre (the paper's 7 scaled by 1/10)" = 0.7
OLFATI_SABER_RANGE_RATIO: "float > 1 | olfati_saber: interaction range r = ratio x d, at most SENSING_RANGE (paper: 1.2)" = 1.2
OLFATI_SABER_EPSILON: "float in (0, 1] | olfati_saber: epsilon of the sigma-norm, lengths in units of d / 7 (paper: 0.1)" = 0.1
OLFATI_SABER_A: "float > 0 | olfati_saber: a of the action function phi, 0 < a <= b, in the paper's units (paper: 5)" = 5.0
OLFATI_SABER_B: "float > 0 | olfati_saber: b of the action function phi, in the paper's units (paper: 5)" = 5.0
OLFATI_SABER_H_ALPHA: "float in [0, 1] | olfati_saber: h of the bump function of phi_alpha and the adjacency (paper: 0.2)" = 0.2
OLFATI_SABER_H_BETA: "float in [0, 1] | olfati_saber: h of the bump function of phi_beta (paper: 0.9)" = 0.9
OLFATI_SABER_OBSTACLE_RATIO: "float > 0 | olfati_saber: beta-agent distance d' = ratio x d, centre to wall or obstacle (paper: 0.6)" = 0.6
OLFATI_SABER_C1_ALPHA: "float >= 0 | olfati_saber: gain of the lattice gradient term (its consensus gain is 2 sqrt of it)" = 1.0
OLFATI_SABER_C1_BETA: "float >= 0 | olfati_saber: gain of the obstacle term (its velocity gain is 2 sqrt of it)" = 10.0
OLFATI_SABER_C1_GAMMA: "float >= 0 | olfati_saber: gain (per s^2) of the navigation term -c1 (q - q_r) (its damping gain is 2 sqrt of it)" = 0.2
OLFATI_SABER_GAMMA_PULL: "one of linear, bounded | olfati_saber: the navigation pull -c1 (q - q_r) of Algorithm 2, or -c1 sigma_1(q - q_r), at most c1 (paper units), as the paper's simulations" = "linear"
# vicsek: Vicsek et al. 1995 ("Novel type of phase transition in a system of
# self-driven particles", PRL 75): every robot moves at its speed; its heading is the
# direction of the sum of the unit headings of itself and the robots it senses, plus
# noise uniform in [-VICSEK_NOISE / 2, VICSEK_NOISE / 2] (the paper's eta), turned
# towards the attractor by VICSEK_HOMING (0: the pure model, which has no task).
VICSEK_NOISE: "float in [0, 6.283185307179586] | vicsek: width eta of the uniform heading noise, radians" = 0.5
VICSEK_HOMING: "float >= 0 | vicsek: weight of the attractor's direction against the mean heading (0: pure Vicsek)" = 0.0
# vasarhelyi: Vasarhelyi et al. 2018 ("Optimized flocking of autonomous drones in
# confined environments", Science Robotics 3, eaat3536): self-propulsion, repulsion,
# velocity alignment limited by the braking curve D(r, a, p), and shill agents at
# walls and obstacles, with the paper's optimised parameters for v_flock = 6 m/s
# (v_max 8 m/s): r0_rep 25 m, p_rep 0.13 /s, r0_frict 85.3 m, C_frict 0.05, v_frict
# 0.63 m/s, p_frict 3.20 /s, a_frict 4.16 m/s^2, r0_shill 0.3 m, v_shill 13.6 m/s,
# p_shill 3.55 /s, a_shill 3.02 m/s^2. Scaled: speeds by 0.22 / 8 (their v_max is the
# Burger's top speed), lengths by 0.5 / 25 (their repulsion range is our avoidance
# distance), so times by 0.02 / 0.0275 = 0.727: gains p / 0.727, accelerations
# a x 0.0378. Distances to walls and obstacles are from the robot's edge.
VASARHELYI_V_FLOCK: "m/s > 0 | vasarhelyi: self-propulsion speed v_flock (6 m/s scaled)" = 0.165
VASARHELYI_R0_REP: "m > 0 | vasarhelyi: repulsion range r0_rep, centre to centre (25 m scaled)" = 0.5
VASARHELYI_P_REP: "1/s >= 0 | vasarhelyi: repulsion gain p_rep (0.13 /s scaled)" = 0.179
VASARHELYI_R0_FRICT: "m >= 0 | vasarhelyi: alignment braking-curve offset r0_frict (85.3 m scaled)" = 1.706
VASARHELYI_C_FRICT: "float >= 0 | vasarhelyi: alignment coefficient C_frict (0.05)" = 0.05
VASARHELYI_V_FRICT: "m/s >= 0 | vasarhelyi: alignment velocity slack v_frict (0.63 m/s scaled)" = 0.0173
VASARHELYI_P_FRICT: "1/s > 0 | vasarhelyi: alignment braking-curve gain p_frict (3.20 /s scaled)" = 4.40
VASARHELYI_A_FRICT: "m/s^2 > 0 | vasarhelyi: alignment braking-curve acceleration a_frict (4.16 m/s^2 scaled)" = 0.157
VASARHELYI_R0_SHILL: "m >= 0 | vasarhelyi: shill braking-curve offset r0_shill, from the robot's edge (0.3 m scaled)" = 0.006
VASARHELYI_V_SHILL: "m/s >= 0 | vasarhelyi: shill agents' speed v_shill, away from walls and obstacles (13.6 m/s scaled)" = 0.374
VASARHELYI_P_SHILL: "1/s > 0 | vasarhelyi: shill braking-curve gain p_shill (3.55 /s scaled)" = 4.88
VASARHELYI_A_SHILL: "m/s^2 > 0 | vasarhelyi: shill braking-curve acceleration a_shill (3.02 m/s^2 scaled)" = 0.114


def __getattr__(name):
    """``config.load_config``, ``config.Config`` and the rest of the machinery that reads
    these constants live in ``parameters.py``; this keeps them reachable from here."""
    import parameters

    try:
        return getattr(parameters, name)
    except AttributeError:
        raise AttributeError(f"module 'config' has no attribute {name!r}") from None
