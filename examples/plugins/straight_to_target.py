"""A new navigation strategy as a plugin: every robot heads straight for the target.

    python flocking_sim.py --plugin examples/plugins/straight_to_target.py --strategy straight

A strategy is a factory ``make(cfg, obstacles) -> strategy`` registered in
``navigation.STRATEGIES``; the strategy object has ``init(pos) -> nav`` (each robot's
navigation state at the start) and ``attractors(pos, nav) -> (attractor, nav)``
(where each robot heads now, (n, 2) metres, NaN rows for none). The metadata says
whether each robot's attractor depends on that robot alone (then the batched engine
stacks the replicates of a sweep into one call) and which config keys it reads.
"""

from dataclasses import dataclass

import numpy as np

from navigation import STRATEGIES


@dataclass(frozen=True)
class StraightToTarget:
    target: np.ndarray          # (2,) metres

    def init(self, pos):
        return np.zeros(len(pos), dtype=np.int64)      # no state

    def attractors(self, pos, nav):
        return np.broadcast_to(self.target, pos.shape).copy(), nav


@STRATEGIES.register("straight", robots_independent=True, reads=("target",),
                     help="every robot heads straight for the target; walls and obstacles "
                          "are left to the flock's avoidance "
                          "(examples/plugins/straight_to_target.py)")
def make(cfg, obstacles):
    return StraightToTarget(np.asarray(cfg.target, dtype=float))
