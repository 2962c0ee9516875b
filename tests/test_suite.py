"""The suite: a user's controller on every benchmark's stored episodes, beside the
shipped rows; analytic kinematics marked; errors recorded; McNemar as scipy's."""
import pytest
from scipy.stats import binomtest

from experiments import suite
from sncbf_mj.common.cli import parse_dataclass


def run(tmp_path, monkeypatch, controller, *extra):
    monkeypatch.setattr(suite, "RESULTS_DIR", tmp_path)
    argv = ["--controller", controller, "--per-cell", "1", "--workers", "1", "--no-progress",
            *extra]
    return suite.main(parse_dataclass(suite.Args, argv))


def test_a_tiny_suite_run_gives_rows_on_every_benchmark_marked_analytic(tmp_path, monkeypatch):
    result = run(tmp_path, monkeypatch, "suite_controllers:straight", "--name", "t")
    board = result["leaderboard"]
    assert {r["benchmark"] for r in board} == {"twin", "density", "crowdnav"}
    assert "highway" in result["not_driven"]
    mine = [r for r in board if r["row"].startswith("yours")]
    # one twin cell, 4 robots x 2 densities, 2 crowds: each with one episode of ours
    assert len(mine) == 1 + 8 + 2 and all(r["episodes"] == 1 for r in mine)
    assert result["analytic"] and all(r["row"] == "yours [analytic]" for r in mine)
    # the shipped rows are read for the same episodes
    twin = [r for r in board if r["benchmark"] == "twin"]
    assert {"sncbf", "planner_alone", "sncbf_paper"} <= {r["row"] for r in twin}
    assert all(r["episodes"] == 1 for r in twin)
    files = sorted(p.name for p in (tmp_path / "suite" / "t").iterdir())
    assert files == ["episodes.csv", "leaderboard.json", "leaderboard.md", "leaderboard.png"]


def test_a_nan_action_is_recorded_in_its_row_and_the_suite_finishes(tmp_path, monkeypatch):
    result = run(tmp_path, monkeypatch, "suite_controllers:nan_after", "--benchmarks", "twin",
                 "crowdnav")
    mine = [r for r in result["leaderboard"] if r["row"] == "yours"]
    assert all(r["errors"] == r["episodes"] == r["failures"] for r in mine)
    assert result["errors"] and all("ValueError" in e["error"] for e in result["errors"])
    assert not result["analytic"]


def test_the_leaderboards_mcnemar_is_scipys_on_the_same_counts(tmp_path, monkeypatch):
    monkeypatch.setattr(suite, "QUICK", {**suite.QUICK, "crowdnav": 12})
    result = run(tmp_path, monkeypatch, "suite_controllers:straight", "--benchmarks",
                 "crowdnav", "--per-cell", "12")
    rivals = [r for r in result["leaderboard"] if r["exact_mcnemar_p"] is not None]
    assert rivals and any(r["only_yours_fail"] + r["only_this_fails"] > 0 for r in rivals)
    for r in rivals:
        b, c = r["only_yours_fail"], r["only_this_fails"]
        expected = 1.0 if b + c == 0 else binomtest(b, b + c, 0.5).pvalue
        assert r["exact_mcnemar_p"] == pytest.approx(expected, rel=1e-12)


def test_a_factory_that_cannot_be_imported_is_named_with_the_fix():
    with pytest.raises(ValueError, match="cannot import 'no_such_pkg.mod'.*PYTHONPATH"):
        parse_dataclass(suite.Args, ["--controller", "no_such_pkg.mod:make"]).spec
    with pytest.raises(ValueError, match="has no 'nope'"):
        parse_dataclass(suite.Args, ["--controller", "suite_controllers:nope"]).spec


def test_the_shipped_sncbf_through_the_suite_reproduces_its_stored_rows():
    import json
    from sncbf_mj.evaluation.specs import ControllerSpec
    shipped = next(c for c in json.loads((suite.RUNS / "hardware_twin" / "summary.json")
                                         .read_text())["controllers"] if (c["label"] or c["name"]) == "sncbf")
    from pathlib import Path
    from sncbf_mj.common.paths import CHECKPOINTS
    here = lambda paths: ",".join(str(CHECKPOINTS / Path(p).name) for p in paths.split(","))
    settings = {**shipped["settings"], "dynamics": here(shipped["settings"]["dynamics"]),
                "barrier": here(shipped["settings"]["barrier"])}  # recorded in another clone
    spec = ControllerSpec("sncbf", settings, label="sncbf")
    stored = {(r["seed"], r["episode"]): r for r in suite.stored_rows("twin")
              if r["controller"] == "sncbf"}
    import csv
    with open(suite.RUNS / "hardware_twin" / "episodes.csv", newline="") as f:
        text = {(int(r["seed"]), int(r["episode"])): r for r in csv.DictReader(f)
                if r["controller"] == "sncbf"}
    for key in [(10, 0), (10, 1)]:  # a goal and a collision
        row = suite.run_suite_job(("twin", key, spec))
        assert not row["analytic"] and row["error"] == ""
        for col in ("success", "outcome", "time", "time_to_goal", "min_separation", "steps",
                    "reset_seed"):
            assert str(row[col]) == text[key][col], (key, col)  # as the CSV holds it
    assert {stored[(10, 0)]["outcome"], stored[(10, 1)]["outcome"]} == {"goal", "collision"}
