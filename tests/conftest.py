"""Shared fixtures: headless matplotlib, the repository root on sys.path, shared runs."""

import os
import sys

import matplotlib

matplotlib.use("Agg")

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

import pytest  # noqa: E402

QUARTER_START = os.path.join(ROOT, "experiments", "scenarios", "quarter_start.toml")


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    import matplotlib.pyplot as plt

    plt.close("all")


def run_quarter_start(robots, seed):
    """The default task from the quarter start (experiments/scenarios/quarter_start.toml)
    with ``robots`` robots, every step recorded: ``(cfg, result)``."""
    import config
    import flocking_sim as fs

    cfg = config.load_config(QUARTER_START, overrides={"robots": robots})
    return cfg, fs.run(cfg, seed=seed, record=True, record_every=1)


@pytest.fixture(scope="session")
def quarter_start_run():
    """``run(robots, seed) -> (cfg, result)``: :func:`run_quarter_start`, each run made
    once per session and shared by the tests that check it (tests/test_sim.py and
    tests/test_emergent.py both check 30 robots, seed 0). Tests only read the result."""
    runs = {}

    def run(robots, seed):
        if (robots, seed) not in runs:
            runs[robots, seed] = run_quarter_start(robots, seed)
        return runs[robots, seed]

    return run
