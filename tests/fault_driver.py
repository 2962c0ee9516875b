"""Run a command with one injected fault: the process SIGKILLs itself at a chosen point.

    python tests/fault_driver.py MODE N MODULE [ARGS ...]

MODE, and where the N-th occurrence kills the process:
    episode-step   inside NavigationEnv.step, before the physics runs (mid-episode)
    job-write      writing a sweep job file: its temporary file is complete, the rename
                   has not happened (mid-write)
    summary        writing summary.json into the run's staging folder (mid-summary)
    final-rename   after the previous run folder was moved aside, before the new one
                   moves in (inside StagedRun's commit)
    resume-write   writing a training resume file (train_sncbf): after its temporary
                   file is complete, before the rename
    state-commit   committing a resumable run's state (train_ppo, train_highway_dqn):
                   the new model and statistics are written, progress.json is not

SIGKILL runs no handler and no `finally`: what is on disk is what a power cut, the OOM
killer or `kill -9` leaves. MODULE runs as `python -m MODULE ARGS`.
"""
from __future__ import annotations

import os
import runpy
import signal
import sys
from pathlib import Path


def _die() -> None:
    os.kill(os.getpid(), signal.SIGKILL)


def install(mode: str, n: int) -> None:
    count = [0]

    def nth() -> bool:
        count[0] += 1
        return count[0] == n

    if mode == "episode-step":
        from sncbf_mj.scenarios.navigation import NavigationEnv
        step = NavigationEnv.step

        def killing_step(self, action):
            if nth():
                _die()
            return step(self, action)
        NavigationEnv.step = killing_step
        return
    replace = os.replace
    match = {
        "job-write": lambda src, dst: dst.parent.name == "jobs" and dst.suffix == ".json",
        "summary": lambda src, dst: dst.name == "summary.json",
        "final-rename": lambda src, dst: ".staging-" in src.name and not dst.name.startswith("."),
        "resume-write": lambda src, dst: dst.name.endswith(".resume.pt"),
        "state-commit": lambda src, dst: dst.name == "progress.json",
    }[mode]

    def killing_replace(src, dst, *a, **k):
        if match(Path(src), Path(dst)) and nth():
            _die()
        return replace(src, dst, *a, **k)
    os.replace = killing_replace


if __name__ == "__main__":
    mode, n, module, *args = sys.argv[1:]
    install(mode, int(n))
    sys.argv = [module, *args]
    runpy.run_module(module, run_name="__main__", alter_sys=True)
