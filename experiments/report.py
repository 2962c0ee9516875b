"""Fill the generated parts of README.md and docs/*.md from the committed run folders.

    python -m experiments.report            # rewrite every generated block
    python -m experiments.report --check    # exit 1 if any block is out of date

A page marks a generated block with a pair of comments on their own lines:

    <!-- report KIND:RUN -->
    ...generated, replaced on every run...
    <!-- /report -->

RUN is a folder under docs/runs/ (a study's run copied there: summary.json, table.txt,
figures), and KIND one of
    table       the run's table.md as it is (a markdown table), or its table.txt as a
                code block;
    provenance  the command that reproduces it, the commit and date, the wall time, and
                every checkpoint it read with its sha256;
    figure      every .png in the run folder;
    derived     RUN names a table of `experiments.report_tables.DERIVED`, computed from
                committed run files and checkpoints (paired tests, benchmark figures).
So a number lives in one place, the run's files, and every page that shows it agrees.
"""
from __future__ import annotations

import importlib
import json
import os
import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

from experiments.report_tables import derived_table
from sncbf_mj.common.cli import parse_dataclass, run_command
from sncbf_mj.common.io import write_atomic
from sncbf_mj.common.paths import REPO_DIR
from sncbf_mj.common.provenance import checkpoint_paths, command_line, digest, relative
from sncbf_mj.common.settings import with_overrides

RUNS = REPO_DIR / "docs" / "runs"
BLOCK = re.compile(r"(<!-- report (\w+):([\w.-]+) -->\n)(.*?)(<!-- /report -->)", re.S)
KINDS = ("table", "provenance", "figure", "derived")
MODULES = {"hardware_twin": "experiments.hardware_twin",
           "density_study": "experiments.density_study",
           "crowdnav_benchmark": "experiments.crowdnav_benchmark",
           "baselines": "experiments.baselines", "decomposability": "experiments.decomposability",
           "narrow_corridor": "experiments.narrow_corridor"}
"""summary.json's "experiment" -> the module whose Args rebuild a command (for runs
that predate the provenance record)."""


@dataclass(frozen=True)
class Args:
    check: bool = False
    """Change nothing; exit 1 naming every page whose generated blocks are out of date."""


def pages() -> list[Path]:
    return [REPO_DIR / "README.md", *sorted((REPO_DIR / "docs").glob("*.md"))]


def summary_of(run: str) -> dict:
    path = RUNS / run / "summary.json"
    if not path.is_file():
        raise ValueError(f"no committed run docs/runs/{run}/summary.json; copy the study's "
                         f"result folder there, or drop the block naming it")
    return json.loads(path.read_text())


def commit_date(git: str) -> str:
    out = subprocess.run(["git", "show", "-s", "--format=%cs", git.split("+")[0]], cwd=REPO_DIR,
                         capture_output=True, text=True)
    return out.stdout.strip() or "unknown"


def rebuilt_command(summary: dict) -> str:
    module = MODULES.get(summary.get("experiment", ""))
    if module is None or "args" not in summary:
        return "(not recorded)"
    args_cls = importlib.import_module(module).Args
    args = with_overrides(args_cls(), _tuples(summary["args"]), args_cls.__name__)
    return command_line(module, args)


def _tuples(d: dict) -> dict:
    fields = {}
    for k, v in d.items():
        fields[k] = _tuples(v) if isinstance(v, dict) else tuple(v) if isinstance(v, list) else v
    return fields


def provenance_block(run: str) -> str:
    s = summary_of(run)
    p = s.get("provenance")
    if p is not None:
        command, git, date = p["command"], p["git"], p["date"][:10]
        digests, note = p["checkpoints"], ""
    else:
        command, git = rebuilt_command(s), s.get("git", "unknown")
        date = commit_date(git)
        digests = {relative(c): digest(c) for c in checkpoint_paths(s)}
        note = " (the run recorded no digests: these are the files' now)"
    lines = [f"- command: `{command}`",
             f"- commit: `{git}`" + (" (with uncommitted changes)" if git.endswith("+dirty") else ""),
             f"- date: {date}"]
    wall = s.get("wall_s", s.get("seconds"))
    if wall is not None:
        lines.append(f"- wall time: {wall / 60:.1f} min on this project's 2-core machine")
    if digests:
        lines.append(f"- checkpoints (sha256){note}:")
        lines += [f"  - `{k}` `{v[:16]}`" for k, v in sorted(digests.items())]
    return "\n".join(lines) + "\n"


def table_block(run: str) -> str:
    markdown, text = RUNS / run / "table.md", RUNS / run / "table.txt"
    if markdown.is_file():
        return markdown.read_text().rstrip("\n") + "\n"
    if not text.is_file():
        raise ValueError(f"docs/runs/{run} has no table.md or table.txt")
    return "```\n" + text.read_text().rstrip("\n") + "\n```\n"


def figure_block(run: str, page: Path) -> str:
    figures = sorted((RUNS / run).glob("*.png"))
    if not figures:
        raise ValueError(f"docs/runs/{run} has no .png figure")
    return "".join(f"![{run}: {f.stem}]({os.path.relpath(f, page.parent)})\n" for f in figures)


def render(text: str, page: Path) -> str:
    def fill(m: re.Match) -> str:
        kind, run = m.group(2), m.group(3)
        if kind not in KINDS:
            raise ValueError(f"{relative(page)}: unknown report block {kind!r}; use one of {KINDS}")
        body = {"table": lambda: table_block(run), "provenance": lambda: provenance_block(run),
                "figure": lambda: figure_block(run, page),
                "derived": lambda: derived_table(run)}[kind]()
        return m.group(1) + body + m.group(5)
    return BLOCK.sub(fill, text)


def main(argv=None) -> list[str]:
    """Returns the pages that were (with --check: would be) changed."""
    a = parse_dataclass(Args, argv, __doc__)
    changed = []
    for page in pages():
        if not page.is_file():
            continue
        text = page.read_text()
        new = render(text, page)
        if new != text:
            changed.append(relative(page))
            if not a.check:
                write_atomic(page, new.encode())
    if a.check and changed:
        print("out of date (run `python -m experiments.report`): " + ", ".join(changed))
        sys.exit(1)
    print(("would change: " if a.check else "updated: ") + (", ".join(changed) or "nothing"))
    return changed


if __name__ == "__main__":
    run_command(main)
