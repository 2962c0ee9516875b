"""Provenance, atomic result files, and staged runs whose files appear together."""
from __future__ import annotations

import errno
import glob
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
    """Write to a temporary file in the same folder (named with this process's pid),
    flush it to disk, then rename it over `path`: a reader sees the old file or the
    new one, never part of one. Temporaries of killed writers are removed first."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    for stale in path.parent.glob(f"{glob.escape(path.name)}.*.tmp"):
        pid = stale.name[len(path.name) + 1:].split(".")[0]
        if pid.isdigit() and not _alive(int(pid)):
            stale.unlink(missing_ok=True)  # left by a writer that was killed mid-write
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f"{path.name}.{os.getpid()}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())  # the bytes are on disk before the name points at them
        os.chmod(tmp, 0o644)  # mkstemp makes 0600 files; results are meant to be shared
        os.replace(tmp, path)
    except BaseException as exc:
        if os.path.exists(tmp):
            os.unlink(tmp)
        if isinstance(exc, OSError) and exc.errno in WRITE_ERRNOS:
            raise OSError(exc.errno, f"cannot write {path}: {exc.strerror or exc} (free space "
                          "or choose another output folder; files written before are "
                          "unchanged)") from exc
        raise
    return path


WRITE_ERRNOS = (errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EFBIG)
"""Write failures a user fixes outside the program (space, quota, permissions)."""


def write_csv_atomic(path: str | Path, rows: list[dict]) -> Path:
    """Rows as a CSV with a header, atomically: the columns are every key in order of
    first appearance, and a row without one leaves it empty (rows stored by an earlier
    version of a job beside newer ones)."""
    import csv
    import io
    if not rows:
        raise ValueError(f"no rows to write to {path}")
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(dict.fromkeys(k for r in rows for k in r)))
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
        self.recover()
        self.dir = Path(tempfile.mkdtemp(dir=self.target.parent,
                                         prefix=f".{self.target.name}.staging-{os.getpid()}-"))
        return self

    def recover(self) -> None:
        """Tidy up after a process that was killed inside __exit__ or while staging
        (SIGKILL runs no cleanup): its hidden folders carry its pid; for each whose
        process is gone, a previous run moved aside (.old-) goes back to the target if
        the target is missing, and staging folders and extras are removed."""
        for hidden in sorted(self.target.parent.glob(f".{self.target.name}.*-*")):
            kind, _, rest = hidden.name[len(self.target.name) + 2:].partition("-")
            pid = rest.split("-")[0]
            if kind not in ("staging", "extra", "old") or not pid.isdigit() or _alive(int(pid)):
                continue
            if kind == "old" and not self.target.exists():
                os.replace(hidden, self.target)
            else:
                shutil.rmtree(hidden, ignore_errors=True)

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
        moved = Path(tempfile.mkdtemp(dir=self.target.parent,
                                      prefix=f".{self.target.name}.extra-{os.getpid()}-"))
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
        try:
            os.replace(self.dir, self.target)
        except OSError as error:
            raise self._unplaced(error, old, moved, staged) from error
        for dest, src in staged.items():
            if (moved / src.name).exists():
                os.replace(moved / src.name, dest)
        shutil.rmtree(moved, ignore_errors=True)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)

    def _unplaced(self, error: OSError, old: Path | None, moved: Path,
                  staged: dict[Path, Path]) -> OSError:
        """The final rename failed: put the previous run back where it was, gather the
        new files (extras included) in one visible folder beside the target, and return
        the error that says where they are."""
        if old is not None:
            os.replace(old, self.target)
        for src in staged.values():
            if (moved / src.name).exists():
                (self.dir / ".extra").mkdir(exist_ok=True)
                os.replace(moved / src.name, self.dir / ".extra" / src.name)
        shutil.rmtree(moved, ignore_errors=True)
        keep = self.dir
        visible = self.target.with_name(f"{self.target.name}.unplaced-{os.getpid()}")
        try:
            os.replace(self.dir, visible)
            keep = visible
        except OSError:
            pass  # the new files stay in the staging folder, named below
        previous = (f"the previous run is untouched in {self.target}" if old is not None
                    else f"{self.target} was not created")
        return OSError(error.errno, f"{self.setting}: could not move the new run into "
                       f"{self.target} ({error.strerror or error}); {previous}; the new files "
                       f"are in {keep} (extras under .extra/)")


def _alive(pid: int) -> bool:
    """Whether a process with this pid exists (on this machine)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True
