"""The potential field out of a cup open towards the flock and through a narrow slot
(experiments/scenarios/concave_trap.toml, narrow_passage.toml). The full check, every
strategy on five seeds at the scenarios' own populations, is
``python experiments/scenario_checks.py --docs`` (docs/scenarios/REPORT.md); here a
smaller flock on two seeds each."""

import dataclasses
import os
import warnings

import numpy as np
import pytest

import config
import flocking_sim as fs
import navigation as nv
from navigation import STRATEGIES, strategy_names

SCENARIOS = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                         "experiments", "scenarios")


def _scenario(name, **overrides):
    return config.load_config(os.path.join(SCENARIOS, f"{name}.toml"),
                              overrides={"strategy": "potential_field", **overrides})


def test_inside_the_cup_the_field_leads_out_of_its_mouth():
    """The classic attraction points through the cup's base at the target (a local
    minimum against the base); the navigation function's points out of the open side."""
    cfg = _scenario("concave_trap")
    pf = nv.make_strategy(cfg)
    inside = np.array([[5.5, 5.0], [5.0, 4.0], [5.0, 6.0]])
    straight = pf.target - inside
    assert (straight[:, 0] > 0).all()                      # into the base
    way = pf.way.towards(inside, straight)
    assert (way[:, 0] < 0).all()                           # back out of the mouth
    classic = dataclasses.replace(pf, way=None)
    force, _ = classic.force(np.array([[5.5, 5.0]]))
    assert np.linalg.norm(force) < 0.3                     # the classic field's minimum
    force, _ = pf.force(np.array([[5.5, 5.0]]))
    assert force[0, 0] < -0.5


@pytest.mark.parametrize("seed", [1, 2])
@pytest.mark.parametrize("name, robots", [("concave_trap", 10), ("narrow_passage", 12)])
def test_the_potential_field_gets_the_flock_through_the_traps(name, robots, seed):
    """Half the flock in the target region within 120 s (the classic field keeps every
    robot in the cup, or scatters the flock along the wall by the slot)."""
    cfg = _scenario(name, robots=robots, max_time=120.0, completion="fraction",
                    completion_fraction=0.5)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", nv.StallWarning)
        summary = fs.run(cfg, seed=seed, record=False).summary
    assert summary["success"], summary
    assert summary["violations"] == 0
    assert summary["robots_in_target_region"] >= robots // 2


def test_scenario_checks_runs_every_strategy_with_a_target_and_refuses_the_others(
        tmp_path, capsys):
    """The default strategies are those with a target to reach; a strategy without one
    ("none": no success to count) is refused before any run."""
    from experiments import scenario_checks

    assert scenario_checks.main(["--scenarios", "corridor", "--seeds", "1", "--max-time",
                                 "1", "--workers", "1"]) == 0
    table = capsys.readouterr().out
    tasks = [n for n in strategy_names() if STRATEGIES.entry(n).meta.get("task", True)]
    assert sorted(line.split(" | ")[1] for line in table.splitlines()
                  if line.startswith("| corridor")) == sorted(tasks)
    assert "none" not in tasks and "rendezvous" not in tasks
    assert scenario_checks.main(["--scenarios", "corridor", "--strategies", "none"]) == 2
    assert "'none' is not a strategy with a target to reach" in capsys.readouterr().err
