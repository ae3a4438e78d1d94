"""A new controller as a plugin: plain Reynolds boids (1987) with a migration term.

    python flocking_sim.py --plugin examples/plugins/boids.py --controller boids

Each robot steers by four rules over the robots it senses (``sensed.nb``):

- separation: away from robots closer than the avoidance distance, stronger when closer;
- alignment: towards the mean velocity of its neighbours;
- cohesion: towards the centroid of its neighbours;
- migration: towards its attractor from the navigation strategy (the task).

The weighted sum, limited to unit length, times each robot's speed is the desired
velocity; the engine's safe move keeps the robots apart and off the walls.
"""

import numpy as np

from controllers import CONTROLLERS

SEPARATION, ALIGNMENT, COHESION, MIGRATION, WALLS = 2.0, 0.5, 0.3, 1.0, 2.0


def _unit(v):
    norm = np.sqrt((v * v).sum(axis=-1, keepdims=True))
    return np.divide(v, norm, out=np.zeros_like(v), where=norm > 0)


@CONTROLLERS.register("boids", output="velocity",
                      help="Reynolds boids: separation, alignment, cohesion, plus migration "
                           "to the navigation attractor (examples/plugins/boids.py)")
def boids(sensed, cfg, rng):
    nb, pos = sensed.nb, sensed.pos
    count = np.maximum(nb.count, 1.0)[..., None]
    has = (nb.count > 0)[..., None]
    separation = nb.close_push(cfg.radius, cfg.avoidance_distance)
    alignment = np.where(has, nb.neighbour_sum(sensed.vel) / count - sensed.vel, 0.0)
    alignment = alignment / cfg.max_speed
    centroid = np.where(has, nb.neighbour_sum(pos) / count - pos, 0.0)
    cohesion = _unit(centroid)
    goal = np.where(np.isfinite(sensed.attractor), sensed.attractor - pos, 0.0)
    migration = _unit(goal)
    # Walls and obstacles push like close robots do: 0 at the avoidance distance, 1 at contact.
    env = sensed.env
    strength = np.clip((cfg.avoidance_distance - env.boundary_dist)
                       / (cfg.avoidance_distance - cfg.radius), 0.0, 1.0)
    walls = strength[..., None] * env.boundary_normal
    total = (SEPARATION * separation + ALIGNMENT * alignment + COHESION * cohesion
             + MIGRATION * migration + WALLS * walls)
    norm = np.sqrt((total * total).sum(axis=-1, keepdims=True))
    return total / np.maximum(norm, 1.0) * sensed.speeds[..., None]
