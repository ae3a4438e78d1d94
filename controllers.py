"""Controllers: what each robot does with what it senses.

A controller is a function ``controller(sensed, cfg, rng) -> array`` registered in
:data:`CONTROLLERS` with a one-line help and its ``output``:

- ``"velocity"``: the desired velocity of every robot, shape like ``sensed.pos``,
  m/s, at most each robot's speed ``sensed.speeds``;
- ``"acceleration"``: m/s^2; the engine integrates it over the step,
  ``v + a dt``, and limits the result to each robot's speed.

Either way the engine's safe move then enforces the safety invariant (no overlap,
no contact with walls or obstacles), whatever the controller asks for.

The paper's weighted sum of behaviours is the controller ``paper``, the
default (``CONTROLLER`` in config, ``--controller NAME`` on the command line);
a plugin file registers more (:mod:`plugins` shows one).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from behaviors import Surroundings, flocking, norms
from registry import Registry

CONTROLLERS = Registry("controller")


class Sensed(NamedTuple):
    """What every robot senses and knows of itself at one step; a batch of B runs adds
    a leading axis B to every shape.

    Attributes
    ----------
    pos : (n, 2) float, metres, each robot's position
    vel : (n, 2) float, m/s, each robot's velocity (that of its last move)
    speeds : (n,) float, m/s, each robot's cruising speed
    attractor : (n, 2) float, metres, where the navigation strategy sends each robot
        (NaN rows: no attractor)
    nb : the neighbourhood (behaviors.Neighbourhood or SparseNeighbourhood): the
        robots each one senses within sensing range, with pair sums, counts, the
        nearest robot and offsets
    env : behaviors.Surroundings, each robot's distances and normals to walls and
        obstacles
    """

    pos: np.ndarray
    vel: np.ndarray
    speeds: np.ndarray
    attractor: np.ndarray
    nb: object
    env: Surroundings


@CONTROLLERS.register("paper", output="velocity",
                      help="the paper's flocking: its five weighted basic behaviours (safe "
                           "wandering, following, aggregation, dispersion, homing) "
                           "and wandering")
def paper(sensed: Sensed, cfg, rng) -> np.ndarray:
    """The weighted sum of the registered behaviours (:func:`behaviors.flocking`)."""
    return flocking(sensed, cfg, rng)


def desired_velocity(controller, sensed: Sensed, cfg, rng) -> np.ndarray:
    """The velocity each robot asks for, m/s, from ``controller`` (a registry Entry).

    An acceleration controller's output is integrated over one step and limited to
    each robot's speed; a velocity controller's output is used as it is.
    """
    out = controller.obj(sensed, cfg, rng)
    if controller.meta.get("output", "velocity") == "velocity":
        return out
    vel = sensed.vel + out * cfg.dt
    speed = norms(vel)
    room = np.maximum(speed, sensed.speeds)
    scale = np.divide(sensed.speeds, room, out=np.zeros_like(room), where=room > 0)
    return vel * scale[..., None]
