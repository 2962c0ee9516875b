"""A training run's saved state, so that a run stopped at any moment carries on.

    state = RunState(folder)
    state.commit({"model.zip": data, ...}, progress={"timesteps": 120_000, ...},
                 logs=["monitor_main_0_0.monitor.csv"])
    progress = state.load()                   # None for a new run
    state.member("model.zip")                 # the committed bytes, digest checked

The folder holds versioned members (`model.<n>.zip`) and `progress.json`, which names
the current version of each member with its sha256, and how many lines each append-only
log (the SB3 Monitor files) had at that moment. `progress.json` is written last and
atomically, so it is the commit: a kill before it leaves the previous commit in force,
and `load()` cuts every log back to its committed length and removes members and logs
that no commit names (written after the last one).
"""
from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
from pathlib import Path

from sncbf_mj.common.io import write_atomic, write_json_atomic
from sncbf_mj.common.settings import with_overrides

PROGRESS = "progress.json"
STATE_FORMAT = "sncbf_mj.run_state/1"


class RunStateError(ValueError):
    """A saved state that cannot be trusted (a digest mismatch, a missing member)."""


class RunState:
    def __init__(self, folder: str | Path):
        self.folder = Path(folder)
        self._progress: dict | None = None

    @property
    def exists(self) -> bool:
        return (self.folder / PROGRESS).is_file()

    def load(self) -> dict | None:
        """The committed progress (None if nothing was committed). Logs are cut back to
        their committed length and uncommitted files removed."""
        path = self.folder / PROGRESS
        if not path.is_file():
            return None
        progress = json.loads(path.read_text())
        if progress.get("format") != STATE_FORMAT:
            raise RunStateError(f"{path}: format {progress.get('format')!r}, expected "
                                f"{STATE_FORMAT!r}")
        self._progress = progress
        for name, lines in progress["logs"].items():
            log = self.folder / name
            if not log.is_file():
                raise RunStateError(f"{path} names the log {name}, which is missing; the run "
                                    "state is incomplete: start the run afresh")
            kept = log.read_text().splitlines(keepends=True)[:lines]
            write_atomic(log, "".join(kept).encode())
        known = {PROGRESS, *progress["logs"], *(m["file"] for m in progress["members"].values())}
        for f in self.folder.iterdir():
            if f.is_file() and f.name not in known and not f.name.startswith("."):
                f.unlink()
        for name in progress["members"]:
            self.member(name)  # every digest checked now, not at first use
        return progress["progress"]

    def member(self, name: str) -> bytes:
        """The committed bytes of member `name`, checked against their digest."""
        if self._progress is None:
            raise RunStateError("load() the state before reading its members")
        entry = self._progress["members"].get(name)
        if entry is None:
            raise RunStateError(f"the run state in {self.folder} has no member {name!r}")
        data = (self.folder / entry["file"]).read_bytes()
        if hashlib.sha256(data).hexdigest() != entry["sha256"]:
            raise RunStateError(f"{self.folder / entry['file']} does not match its digest in "
                                f"{PROGRESS}; the run state is corrupt: start afresh")
        return data

    def commit(self, members: dict[str, bytes], progress: dict, logs: list[str]) -> None:
        """Write `members` as a new version, then progress.json naming them and the
        current line counts of `logs` (file names in the folder)."""
        self.folder.mkdir(parents=True, exist_ok=True)
        version = (self._progress or {}).get("version", 0) + 1
        entries = {}
        for name, data in members.items():
            stem, dot, ext = name.partition(".")
            fname = f"{stem}.{version}{dot}{ext}"
            write_atomic(self.folder / fname, data)
            entries[name] = {"file": fname, "sha256": hashlib.sha256(data).hexdigest()}
        counts = {name: len((self.folder / name).read_text().splitlines())
                  for name in logs if (self.folder / name).is_file()}
        previous = self._progress
        self._progress = {"format": STATE_FORMAT, "version": version, "members": entries,
                          "logs": counts, "progress": progress}
        write_json_atomic(self.folder / PROGRESS, self._progress)
        for entry in (previous or {}).get("members", {}).values():
            if entry["file"] not in {e["file"] for e in entries.values()}:
                (self.folder / entry["file"]).unlink(missing_ok=True)


def resume_flag(argv) -> str:
    """The value of --resume in argv ("" without it), before the full parse."""
    peek = argparse.ArgumentParser(add_help=False)
    peek.add_argument("--resume", default="")
    return peek.parse_known_args(argv)[0].resume


def saved_config(state: RunState, default):
    """The config a run saved (in its progress "config"), rebuilt on `default`'s class."""
    return with_overrides(default, _tuples(state.load()["config"]))


def refuse_changes(saved, given, resumable: tuple[str, ...]) -> None:
    """A resumed run keeps its own settings: raise naming every top-level setting of
    `given` that differs from `saved` other than those in `resumable`."""
    now, then = dataclasses.asdict(given), dataclasses.asdict(saved)
    clash = sorted(k for k in then if now[k] != then[k] and k not in resumable)
    if clash:
        raise ValueError(f"--resume carries on with the run's own settings; these flags "
                         f"change them: {clash}. Only {list(resumable)} may change")


def _tuples(d: dict) -> dict:
    """JSON's lists back to the tuples the config holds."""
    return {k: _tuples(v) if isinstance(v, dict) else tuple(v) if isinstance(v, list) else v
            for k, v in d.items()}
