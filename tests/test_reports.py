"""The side-by-side report scripts' own logic: summary rows (the backstop's share),
a cut-short or missing sweep, the classic runs' cache, Vicsek's box."""

import json
import math

import pytest

import config
from experiments import compare_controllers as cc
from experiments import side_by_side


def _row(population, run, success, t, steps, interventions, order=0.9, sep=0.3):
    return {"population": population, "run": run, "success": success,
            "time_to_target_s": t, "steps": steps, "interventions": interventions,
            "transit_order": order, "min_separation_m": sep, "violations": 0}


def test_summary_rows_count_successes_times_and_the_backstop_share():
    rows = {"a": [_row(5, 0, True, 10.0, 1000, 50), _row(5, 1, False, 600.0, 60000, 0),
                  _row(20, 0, True, 30.0, 3000, 600, sep=0.21)]}
    out = side_by_side.summary_rows(rows, [("a", "A", {})], key="controller")
    assert [(r["controller"], r["population"], r["runs"], r["successes"]) for r in out] == \
        [("A", 5, 2, 1), ("A", 20, 1, 1)]
    assert out[0]["median_s"] == 10.0
    assert out[0]["backstop_share"] == pytest.approx(50 / (5 * 61000))
    assert out[1]["backstop_share"] == pytest.approx(600 / (20 * 3000))
    assert out[1]["min_separation_m"] == 0.21
    lines = side_by_side.markdown_table(out, ("controller", "population", "median_s"))
    assert lines[2] == "| A | 5 | 10.0 |" and len(lines) == 4


def test_a_missing_sweep_has_no_rows(tmp_path):
    assert side_by_side.finished_rows(tmp_path / "none") == []
    (tmp_path / "broken").mkdir()
    (tmp_path / "broken" / "results.csv").write_text("not,a,sweep\n")
    assert side_by_side.finished_rows(tmp_path / "broken") == []


def test_classic_results_are_kept_and_read_back_unchanged(tmp_path):
    calls = []

    def compute():
        calls.append(1)
        return [{"order": 0.5, "inf": math.inf}]

    path = tmp_path / "classic" / "x.json"
    first = cc.cached(path, compute)
    again = cc.cached(path, compute)
    assert first == again and len(calls) == 1 and again[0]["inf"] == math.inf


def test_vicsek_s_box_has_the_density_asked_and_loads():
    box = cc.vicsek_box(100)
    side = box["arena"][1]
    assert 100 / (side / config.SENSING_RANGE) ** 2 == pytest.approx(cc.VICSEK_DENSITY)
    cfg = config.load_config(overrides={**box, "vicsek_noise": 1.0})
    assert cfg.boundary == "periodic" and cfg.max_acceleration == 0 and cfg.strategy == "none"


def test_a_classic_result_of_other_settings_is_made_again(tmp_path, capsys):
    path = tmp_path / "classic" / "x.json"
    assert cc.cached(path, lambda: [1], settings={"seeds": [1, 2]}) == [1]
    assert cc.cached(path, lambda: [2], settings={"seeds": (1, 2)}) == [1]   # the same
    # Changed constants: without --no-simulate it runs again and says so; with it, the
    # part counts as not run.
    assert cc.cached(path, lambda: [3], simulate=False, settings={"seeds": [1, 2, 3]}) is None
    assert cc.cached(path, lambda: [3], settings={"seeds": [1, 2, 3]}) == [3]
    assert "made with other settings" in capsys.readouterr().err
    assert cc.cached(path, lambda: [4], settings={"seeds": [1, 2, 3]}) == [3]


def test_a_classic_result_made_before_a_config_edit_counts_as_not_run(tmp_path):
    """config.py's constants are part of a classic part's settings: a kept Vicsek
    result is reported while they are unchanged, and not once one of them differs."""
    rows = [{"noise_rad": 1.0, "runs": 2, "order_mean": 0.5, "order_std": 0.1,
             "random_order": 0.06}]
    constants = config.load_config().to_dict()
    kept = tmp_path / "sweeps" / "classic" / "vicsek.json"
    kept.parent.mkdir(parents=True)

    def not_run_with(constants):
        settings = {**cc.VICSEK_SETTINGS, "config": constants}
        kept.write_text(json.dumps({"settings": settings, "value": rows}), encoding="utf-8")
        assert cc.main(["--out", str(tmp_path), "--no-simulate", "--quiet"]) == 0
        return (tmp_path / "REPORT.md").read_text(encoding="utf-8").count("Not run yet")

    assert not_run_with(constants) == 7
    assert (tmp_path / "vicsek.csv").exists()
    assert not_run_with({**constants, "weight_following": constants["weight_following"] + 1}) == 8


def test_without_simulate_a_classic_part_not_run_is_none_and_computes_nothing(tmp_path):
    def compute():
        raise AssertionError("--no-simulate must run nothing")

    assert cc.cached(tmp_path / "classic" / "x.json", compute, simulate=False) is None
    assert not (tmp_path / "classic").exists()


def test_no_simulate_on_a_new_folder_runs_nothing_and_says_so(tmp_path, capsys):
    """`--no-simulate` reports what the folders hold: nothing yet, so no classic run
    starts, the parts say they have not run, and no table or picture of them is made."""
    assert cc.main(["--out", str(tmp_path), "--no-simulate", "--quiet"]) == 0
    report = (tmp_path / "REPORT.md").read_text(encoding="utf-8")
    # The task, the library, four free flocking tables and two curves.
    assert report.count("Not run yet") == 8
    assert not (tmp_path / "sweeps" / "classic").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["REPORT.md", "boxplot.png"]


def test_a_bad_library_runs_is_refused_before_any_sweep(tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_:
        cc.main(["--out", str(tmp_path / "out"), "--library-runs", "-2", "--quiet"])
    assert exit_.value.code == 2
    assert capsys.readouterr().err.strip() == "error: --library-runs: must be >= 1, got -2"
    assert not (tmp_path / "out").exists()
