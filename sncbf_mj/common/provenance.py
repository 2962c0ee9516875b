"""Where a result came from: the command that reproduces it, the commit, the date and the
checkpoints it read, each with its sha256.

    summary["provenance"] = provenance("experiments.hardware_twin", args, summary)

The command is rebuilt from the run's Args (a frozen config dataclass): every setting that
differs from its default becomes its flag, so it reproduces the run whatever way it was
started (the shell, a test, a sweep). Checkpoints are found in the summary itself: every
string naming a .pt or .zip file (comma-separated lists included) that exists (a path
recorded in another clone is looked up in this one's checkpoints/).
"""
from __future__ import annotations

import dataclasses
import datetime
import hashlib
import shlex
from pathlib import Path

from sncbf_mj.common.io import git_hash
from sncbf_mj.common.paths import CHECKPOINTS, REPO_DIR

CHECKPOINT_SUFFIXES = (".pt", ".zip")


def command_line(module: str, args) -> str:
    """`python -m module --flag value ...` for the non-default leaf settings of `args`."""
    parts = ["python", "-m", module]
    for name, value, default in _leaf_values(args, type(args)()):
        if value == default:
            continue
        flag = "--" + name.replace("_", "-")
        if isinstance(value, bool):
            parts.append(flag if value else "--no-" + name.replace("_", "-"))
        elif isinstance(value, tuple):
            parts += [flag, *map(str, value)]
        elif value is not None:
            parts += [flag, str(value)]
    return shlex.join(parts)


def _leaf_values(obj, default):
    for f in dataclasses.fields(obj):
        value, base = getattr(obj, f.name), getattr(default, f.name)
        if dataclasses.is_dataclass(value) and dataclasses.is_dataclass(base):
            yield from _leaf_values(value, base)
        else:
            yield f.name, value, base


def checkpoint_paths(obj) -> list[Path]:
    """Every existing .pt/.zip file named by a string anywhere in a JSON-like object."""
    found: set[Path] = set()

    def walk(x):
        if isinstance(x, dict):
            for v in x.values():
                walk(v)
        elif isinstance(x, (list, tuple)):
            for v in x:
                walk(v)
        elif isinstance(x, str):
            for part in x.split(","):
                p = Path(part.strip())
                if p.suffix in CHECKPOINT_SUFFIXES:
                    p = p if p.is_absolute() else REPO_DIR / p
                    if (not p.is_file() and p.parent.name == "checkpoints"
                            and not p.resolve().is_relative_to(REPO_DIR.resolve())):
                        p = CHECKPOINTS / p.name  # recorded in another clone of the repo
                    if p.is_file():
                        found.add(p.resolve())
    walk(obj)
    return sorted(found)


def digest(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def relative(path: Path) -> str:
    try:
        return str(Path(path).resolve().relative_to(REPO_DIR))
    except ValueError:
        return str(path)


def provenance(module: str, args, summary=None, staged: tuple[Path, Path] | None = None) -> dict:
    """{command, git, date (UTC, ISO 8601), checkpoints: {repo-relative path: sha256}}.

    staged: (staging folder, run folder) of a run that writes its own checkpoints: those
    are read in the staging folder and named by where they will be once it lands."""
    found = {relative(p): digest(p) for p in checkpoint_paths(summary or {})}
    if staged is not None:
        src, dst = (relative(Path(d)) + "/" for d in staged)
        found = {(dst + k[len(src):] if k.startswith(src) else k): v for k, v in found.items()}
    return {"command": command_line(module, args), "git": git_hash(),
            "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            "checkpoints": found}
