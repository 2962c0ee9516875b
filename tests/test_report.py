"""The record: generated blocks come from the committed run folders, and commands rebuilt
from a run's settings reproduce those settings."""
import shlex

import pytest

from experiments import report
from sncbf_mj.common.cli import parse_dataclass
from sncbf_mj.common.provenance import command_line


def test_every_page_agrees_with_the_committed_runs():
    assert report.main(["--check"]) == []  # a hand-edited generated number fails here


def test_a_block_is_filled_from_its_run_and_refilled_when_the_run_changes(tmp_path, monkeypatch):
    page = tmp_path / "page.md"
    page.write_text("intro\n<!-- report table:hardware_twin -->\nstale 0.99\n<!-- /report -->\nend\n")
    monkeypatch.setattr(report, "pages", lambda: [page])
    assert report.main([]) == [str(page)]
    text = page.read_text()
    assert "stale" not in text and "planner_alone" in text and text.endswith("end\n")
    table = (report.RUNS / "hardware_twin" / "table.txt").read_text().splitlines()[2]
    assert table in text  # the sncbf row, exactly as the run wrote it
    assert report.main([]) == []  # filled once, stable after
    page.write_text("<!-- report tabel:hardware_twin -->\n<!-- /report -->\n")
    with pytest.raises(ValueError, match="unknown report block 'tabel'"):
        report.main([])
    page.write_text("<!-- report table:no_such_run -->\n<!-- /report -->\n")
    with pytest.raises(ValueError, match="no_such_run has no table.md or table.txt"):
        report.main([])


@pytest.mark.parametrize("argv", [[], ["--seeds", "2", "--no-video", "--composition", "paper"],
                                  ["--overrides", '{"filter": {"margin": 0.3}}', "--members", "2"]])
def test_a_rebuilt_command_parses_back_to_the_same_settings(argv):
    from experiments.hardware_twin import Args, parse_args
    args = parse_args(argv)
    cmd = shlex.split(command_line("experiments.hardware_twin", args))
    assert cmd[:3] == ["python", "-m", "experiments.hardware_twin"]
    assert parse_dataclass(Args, cmd[3:]) == args


def test_a_derived_block_is_computed_from_the_committed_files(tmp_path, monkeypatch):
    page = tmp_path / "page.md"
    page.write_text("<!-- report derived:dynamics_accuracy -->\nstale\n<!-- /report -->\n")
    monkeypatch.setattr(report, "pages", lambda: [page])
    assert report.main([]) == [str(page)]
    text = page.read_text()
    assert "stale" not in text and "| car |" in text and "| Dubins |" in text
    page.write_text("<!-- report derived:no_such_table -->\n<!-- /report -->\n")
    with pytest.raises(ValueError, match="registered"):
        report.main([])


def test_the_settings_tables_follow_the_code(monkeypatch):
    import dataclasses
    from experiments import report_settings
    from sncbf_mj.controllers import compositions
    from sncbf_mj.robots.registry import ROBOTS
    table = report_settings.compositions()
    paper, deployed = compositions.PAPER.planner.approach, compositions.DEPLOYED.planner.approach
    assert paper.radius != deployed.radius
    assert (f"| `planner.approach.radius` | m | **{paper.radius:g}** | **{deployed.radius:g}** |"
            in table)  # differs: bold
    assert "| `planner.approach.hold` | s | 0.5 | 0.5 |" in table  # same in both, its unit read
    wider = dataclasses.replace(compositions.DEPLOYED, filter=dataclasses.replace(
        compositions.DEPLOYED.filter, margin=0.7))
    monkeypatch.setitem(report_settings.COMPOSITIONS, "deployed", wider)
    assert "| `filter.margin` |  | **0.3** | **0.7** |" in report_settings.compositions()
    robots = report_settings.robots()
    assert all(f"| `{name}` |" in robots for name in ROBOTS)
    assert "speed [m/s] in [-1, 2], steer [rad] in [-0.4, 0.4]" in robots  # the car's box
    assert "direction [rad] in [-pi, pi]" in robots


def test_a_staged_run_names_its_own_checkpoints_by_where_they_land(tmp_path, monkeypatch):
    from experiments.hardware_twin import Args
    from sncbf_mj.common import provenance as prov
    monkeypatch.setattr(prov, "REPO_DIR", tmp_path)
    shipped = tmp_path / "checkpoints" / "dynamics_car.pt"
    staged = tmp_path / "results" / ".run.staging" / "checkpoints" / "dynamics_car.pt"
    for path, body in ((shipped, b"shipped"), (staged, b"refitted")):
        path.parent.mkdir(parents=True)
        path.write_bytes(body)
    run = tmp_path / "results" / "run"
    summary = {"controllers": [{"dynamics": str(staged)}],
               "checkpoints": {"dynamics": str(run / "checkpoints" / "dynamics_car.pt")}}
    found = prov.provenance("experiments.hardware_twin", Args(), summary,
                            staged=(staged.parents[1], run))["checkpoints"]
    # the refitted model, under its final name; not the shipped file of the same name
    assert found == {"results/run/checkpoints/dynamics_car.pt": prov.digest(staged)}
