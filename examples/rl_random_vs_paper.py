"""The paper's controller and a random policy through the Gymnasium environment.

    python examples/rl_random_vs_paper.py                    # 20 robots, 60 s, seeds 0 1
    python examples/rl_random_vs_paper.py --robots 10 --max-time 30 --seeds 0 1 2

Both policies drive the same episodes (``FlockingEnv.reset(seed=s)``). The paper's
policy is its controller's desired velocities (``controllers.paper`` on what the robots
sense, ``env.sensed()``, with the run's own generator, so the episode is the plain run
of that seed); the random policy draws each robot's desired velocity uniformly from
the action space. Prints each episode's return (the sum of the mean robot reward per
step: by default, the metres the flock's centroid came closer to the target, less 0.01
for each robot the safety check held back, that robot's share), whether the task
completed and when, and the safety record (violations stay 0 whatever the policy
does). Needs the rl extra
(``pip install -e '.[rl]'``); no deep-learning library.
"""

from __future__ import annotations

import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))

import cli  # noqa: E402
from parameters import ConfigError  # noqa: E402


def paper_policy(env, obs):
    """The paper's weighted behaviours as actions: (n, 2) desired velocities, m/s."""
    import controllers

    return controllers.paper(env.sensed(), env.cfg, env.runner.rng)


def random_policy(env, obs):
    """Uniform desired velocities from the action space (seeded at the episode start)."""
    return env.action_space.sample()


def episode(env, policy, seed: int) -> dict:
    """Run one episode of ``policy`` from ``reset(seed=seed)``: its return and record."""
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    total, done = 0.0, False
    while not done:
        obs, reward, terminated, truncated, info = env.step(policy(env, obs))
        total += reward
        done = terminated or truncated
    return {"return": total, "completed": terminated, "t": info["t"],
            "interventions": info["interventions"], "violations": info["violations"]}


def main(argv=None) -> int:
    parser = cli.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--robots", type=int, default=20, help="population (default 20)")
    parser.add_argument("--max-time", type=float, default=60.0,
                        help="episode cap, simulated seconds (default 60)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1],
                        help="episode seeds (default 0 1)")
    args = parser.parse_args(argv)
    try:
        import flocking_env

        env = flocking_env.FlockingEnv(overrides={"robots": args.robots,
                                                  "max_time": args.max_time})
    except (ConfigError, ImportError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"{'policy':<8} {'seed':>4} {'return':>8} {'completed':>9} {'t [s]':>7} "
          f"{'interventions':>13} {'violations':>10}")
    for name, policy in (("paper", paper_policy), ("random", random_policy)):
        returns = []
        for seed in args.seeds:
            r = episode(env, policy, seed)
            returns.append(r["return"])
            print(f"{name:<8} {seed:>4} {r['return']:>8.3f} {str(r['completed']):>9} "
                  f"{r['t']:>7.2f} {r['interventions']:>13} {r['violations']:>10}")
        print(f"{name:<8} mean {sum(returns) / len(returns):>8.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
