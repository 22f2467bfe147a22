"""How a study runs its jobs: on any `concurrent.futures.Executor` (or in this process),
with progress, the same numbers whichever runs them."""

from __future__ import annotations

from concurrent.futures import Executor, as_completed

from ..workers import Progress


def check_executor(executor):
    if executor is not None and not (isinstance(executor, Executor)
                                     or callable(getattr(executor, "submit", None))):
        raise ValueError(f"executor must be None or a concurrent.futures.Executor (e.g. "
                         f"ProcessPoolExecutor(2), or a Dask client's get_executor()), got "
                         f"{executor!r}")


def run_jobs(func, jobs, executor, keep_errors=False, *, progress=False, desc=None,
              sizes=None):
    """func(*job) for every job, in order: serially, or submitted to an executor.

    With `keep_errors`, a job that raises gives its exception in its place and the others
    still return; otherwise the first error propagates. `progress` (see
    `tlfmctl.workers.Progress`) counts each job done as its entry of `sizes` (default 1),
    under the name `desc`."""
    check_executor(executor)
    jobs = list(jobs)
    sizes = [1] * len(jobs) if sizes is None else list(sizes)
    results = [None] * len(jobs)
    with Progress(sum(sizes), desc or getattr(func, "__name__", "jobs"), progress) as bar:
        if executor is None:
            for i, job in enumerate(jobs):
                try:
                    results[i] = func(*job)
                except Exception as error:  # noqa: BLE001 - reported in the job's place
                    if not keep_errors:
                        raise
                    results[i] = error
                bar.update(sizes[i])
            return results
        futures = {executor.submit(func, *job): i for i, job in enumerate(jobs)}
        for future in as_completed(futures):
            i = futures[future]
            try:
                results[i] = future.result()
            except Exception as error:  # noqa: BLE001 - reported in the job's place
                if not keep_errors:
                    for other in futures:
                        other.cancel()
                    raise
                results[i] = error
            bar.update(sizes[i])
    return results
