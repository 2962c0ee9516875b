"""Where evaluation work runs: a local process pool, or Ray tasks.

    for index, result in EXECUTORS[name](fn, items, workers, address):
        ...

Each executor applies a picklable, module-level `fn` to every item and yields
(index, result) pairs as they complete, in any order; callers that need job order sort
by index. `fn` must be pure (its result depends only on its item), so the executors
are interchangeable: the same items give the same results on either.

- "local": `workers` processes of a spawn-context pool (1: this process).
- "ray": one Ray task per item (ray 2.60). With no `address` it starts a private
  local Ray with `workers` CPUs and shuts it down afterwards; with `address`
  ("auto", "ray://host:10001", "host:6379") it joins that cluster, where the same code
  runs on every node that has this package installed. `RAY_AUTH_MODE=disabled` (no
  token file in ~/.ray for a private local Ray) and `RAY_USAGE_STATS_ENABLED=0` are
  set unless the environment already sets them. A task whose worker dies is retried
  (RAY_TASK_RETRIES); when the retries run out, the error names the job.
"""
from __future__ import annotations

import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from typing import Any, Callable, Iterator, Sequence

RAY_TASK_RETRIES = 3
"""Times Ray runs a task again after its worker process dies; a task that raises is
not retried (its error is the result)."""

Executor = Callable[[Callable[[Any], Any], Sequence[Any], int, str], Iterator[tuple[int, Any]]]


def run_local(fn, items: Sequence, workers: int, address: str = "") -> Iterator[tuple[int, Any]]:
    if address:
        raise ValueError(f"the local executor takes no address (got {address!r}); "
                         "use --executor ray for a cluster")
    if workers <= 1:
        for i, item in enumerate(items):
            yield i, fn(item)
        return
    with ProcessPoolExecutor(workers, mp_context=get_context("spawn")) as pool:
        futures = {pool.submit(fn, item): i for i, item in enumerate(items)}
        for f in as_completed(futures):
            yield futures[f], f.result()


def ray_environment() -> None:
    """The environment a local Ray needs on a fresh machine (kept if already set)."""
    os.environ.setdefault("RAY_AUTH_MODE", "disabled")
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")


def run_ray(fn, items: Sequence, workers: int, address: str = "") -> Iterator[tuple[int, Any]]:
    ray_environment()
    try:
        import ray
    except ImportError as e:  # pragma: no cover - ray is a pinned dependency
        raise ValueError("--executor ray needs ray (pip install ray==2.60.0)") from e
    started = not ray.is_initialized()
    if started:
        if address:
            ray.init(address=address, include_dashboard=False, log_to_driver=False)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
    try:
        # fn is pure, so a task whose worker died (killed, out of memory, node lost) is
        # run again on another worker: the result is the same
        task = ray.remote(num_cpus=1, max_retries=RAY_TASK_RETRIES)(fn)
        refs = {task.remote(item): i for i, item in enumerate(items)}
        pending = list(refs)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                try:
                    result = ray.get(ref)
                except ray.exceptions.WorkerCrashedError as exc:
                    raise RuntimeError(f"item {refs[ref]} ({items[refs[ref]]!r}) lost its Ray "
                                       f"worker {RAY_TASK_RETRIES + 1} times; finished items "
                                       "are kept, so running again resumes") from exc
                yield refs[ref], result
    finally:
        if started:
            ray.shutdown()


EXECUTORS: dict[str, Executor] = {"local": run_local, "ray": run_ray}


def get_executor(name: str) -> Executor:
    if name not in EXECUTORS:
        raise ValueError(f"unknown executor {name!r}; choose one of {sorted(EXECUTORS)}")
    return EXECUTORS[name]
