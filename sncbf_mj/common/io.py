"""Provenance, atomic result files, and staged runs whose files appear together."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

from sncbf_mj.common.paths import REPO_DIR


def git_hash() -> str:
    """HEAD commit of the repository, with '+dirty' when there are local changes."""
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=REPO_DIR, capture_output=True,
                              text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=REPO_DIR, capture_output=True, text=True).stdout.strip()
        return head + ("+dirty" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def write_atomic(path: str | Path, data: bytes) -> Path:
    """Write to a temporary file in the same folder, then rename over `path`."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name + ".", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.chmod(tmp, 0o644)  # mkstemp makes 0600 files; results are meant to be shared
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def write_csv_atomic(path: str | Path, rows: list[dict]) -> Path:
    """Rows (dicts with the same keys) as a CSV with a header, atomically."""
    import csv
    import io
    if not rows:
        raise ValueError(f"no rows to write to {path}")
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(rows[0]))
    w.writeheader()
    w.writerows(rows)
    return write_atomic(path, buf.getvalue().encode())


def write_json_atomic(path: str | Path, obj) -> Path:
    return write_atomic(path, (json.dumps(obj, indent=2, default=_jsonable) + "\n").encode())


def _jsonable(x):
    if hasattr(x, "tolist"):
        return x.tolist()
    raise TypeError(f"not JSON serialisable: {type(x)}")


def check_writable_dir(folder: str | Path, setting: str) -> Path:
    """Create `folder` if needed and prove it writable, or raise ValueError naming
    `setting` (e.g. "--out") and the fix, before any work starts."""
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=folder, prefix=".write-check-")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise ValueError(f"{setting}: cannot write to {folder} ({exc.strerror or exc}); "
                         "choose a writable folder") from None
    return folder


class StagedRun:
    """A run folder written in one piece.

        with StagedRun(run_dir, "--out", extra={video: "--video-name"}) as stage:
            write(stage.dir / "summary.json")
            render(stage.path_for(video))

    Files go into a hidden staging folder beside `target`; on success it replaces
    `target` (the previous run's folder is removed) and each extra file is renamed to
    its destination; on any exception everything staged is deleted, so a failed run
    leaves neither partial files nor a mix of old and new ones. Every destination
    folder is checked for writability on entry, before any work."""

    def __init__(self, target: str | Path, setting: str, extra: dict | None = None):
        self.target = Path(target)
        self.setting = setting
        self.extra = {Path(p): s for p, s in (extra or {}).items()}
        self.dir: Path | None = None

    def __enter__(self) -> "StagedRun":
        check_writable_dir(self.target.parent, self.setting)
        for dest, setting in self.extra.items():
            check_writable_dir(dest.parent, setting)
        self.dir = Path(tempfile.mkdtemp(dir=self.target.parent, prefix=f".{self.target.name}.staging-"))
        return self

    def path_for(self, dest: str | Path) -> Path:
        """Where to write the extra file that will be moved to `dest` on success."""
        dest = Path(dest)
        if dest not in self.extra:
            raise KeyError(f"{dest} was not declared as an extra file of this run")
        return self.dir / ".extra" / dest.name

    def __exit__(self, kind, exc, tb) -> None:
        if kind is not None:
            shutil.rmtree(self.dir, ignore_errors=True)
            return
        staged = {dest: self.path_for(dest) for dest in self.extra}
        extras = self.dir / ".extra"
        moved = Path(tempfile.mkdtemp(dir=self.target.parent, prefix=f".{self.target.name}.extra-"))
        for dest, src in staged.items():  # out of the folder before it is renamed
            if src.exists():
                os.replace(src, moved / src.name)
        if extras.exists():
            shutil.rmtree(extras)
        os.chmod(self.dir, 0o755)
        old = None
        if self.target.exists():
            old = self.target.with_name(f".{self.target.name}.old-{os.getpid()}")
            os.replace(self.target, old)
        os.replace(self.dir, self.target)
        for dest, src in staged.items():
            if (moved / src.name).exists():
                os.replace(moved / src.name, dest)
        shutil.rmtree(moved, ignore_errors=True)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
