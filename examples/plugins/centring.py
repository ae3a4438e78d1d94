"""A sixth behaviour as a plugin: centring, a pull towards the middle of the arena.

    python flocking_sim.py --plugin examples/plugins/centring.py --set weight_centring=0.4

Registering it is all it takes: the paper's controller adds it to the weighted sum
after the five built-in behaviours, and its weight ``weight_centring`` (default 0.2)
is a parameter like the others, in scenario files and ``--set``.
"""

import numpy as np

from behaviors import BEHAVIOURS


@BEHAVIOURS.register("centring", weight=0.2,
                     help="towards the centre of the arena, unit length "
                          "(examples/plugins/centring.py)")
def centring(sensed, cfg, rng):
    """Unit vectors from each robot towards the arena's centre: (n, 2), dimensionless."""
    xmin, xmax, ymin, ymax = cfg.arena
    offset = np.array([(xmin + xmax) / 2, (ymin + ymax) / 2]) - sensed.pos
    norm = np.sqrt((offset * offset).sum(axis=-1, keepdims=True))
    return np.divide(offset, norm, out=np.zeros_like(offset), where=norm > 0)
