"""The one worker pool: runs independent simulations in local processes, each with one engine
thread (two processes on two cores beat one process with two threads: a bench run is mostly
serial Python between kernel calls), in this process when workers = 1, or on a Dask
distributed cluster when given its scheduler's address.

    for index, result in run_tasks(fn, tasks, workers=2):
        ...
    with WorkerPool(workers=2) as pool:          # one pool kept for many batches
        for index, result in pool.map(fn, batch):
            ...
    with WorkerPool(scheduler="tcp://10.0.0.5:8786") as pool:   # the same work on a cluster
        ...
    with pool_for(workers) as pool:   # `workers`: a count, or a pool the caller keeps open
        ...

A function that runs simulations takes `workers` as a count of local processes or as a
WorkerPool: a caller with many batches (a diagnosis, the blind check) passes its pool, so that
the processes are spawned once (each spawn imports numba and loads the compiled kernels,
1-1.5 s) rather than once per batch.

`fn` must be a module-level function (it is pickled into spawned processes or sent to Dask
workers). Results come back as they finish, with the index of their task; a task's exception
is re-raised in the caller unless `fn` catches it (the sweep and the campaign do, and record
the failure). A worker process that dies (killed, out of memory) raises `WorkerLost`.
"""
from __future__ import annotations

import os
import time
from contextlib import nullcontext
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from multiprocessing import get_context


class WorkerLost(RuntimeError):
    """A worker process or cluster worker died while running a task."""


PARENT_CHECK_EVERY = 1.0  # s


def _one_thread():
    import numba

    numba.set_num_threads(1)


def _worker_start():
    """A local worker's set-up: one engine thread, and a watch on its parent. A parent killed
    with SIGKILL cannot stop its workers, and an idle worker would wait for work forever (and
    multiprocessing's resource tracker with it): the worker exits once it is orphaned."""
    import threading

    _one_thread()
    parent = os.getppid()

    def watch():
        while True:
            time.sleep(PARENT_CHECK_EVERY)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="zbgym-parent-watch", daemon=True).start()


def _on_one_thread(fn, task):
    # Dask workers may run several threads; each engine run uses one (as local workers do).
    _one_thread()
    return fn(task)


class WorkerPool:
    """Local processes (`workers`) or a Dask cluster (`scheduler`, an address such as
    tcp://host:8786). Connecting to the scheduler happens at construction, so an unreachable
    one fails before any work starts (ValueError naming the address)."""

    def __init__(self, workers: int = 1, scheduler: str | None = None, connect_timeout: float = 5.0):
        if not isinstance(workers, int) or workers < 1:
            raise ValueError(f"workers must be a whole number >= 1, got {workers!r}")
        self.workers = workers
        self.scheduler = scheduler
        self._executor = None
        self._client = None
        if scheduler is not None:
            try:
                from distributed import Client
            except ImportError:
                raise ValueError("--scheduler needs Dask's 'distributed' package: pip install \"zbgym[dask]\"") from None
            try:
                self._client = Client(scheduler, timeout=connect_timeout, set_as_default=False)
            except (OSError, TimeoutError) as err:
                raise ValueError(f"cannot reach the Dask scheduler at {scheduler}: {err}") from None

    @property
    def slots(self) -> int:
        """Runs the pool makes at once: its local processes, or the cluster's worker threads."""
        if self._client is not None:
            workers = self._client.scheduler_info().get("workers", {})
            return max(1, sum(int(w.get("nthreads", 1)) for w in workers.values()))
        return self.workers

    @property
    def description(self) -> str:
        if self._client is not None:
            n = len(self._client.scheduler_info().get("workers", {}))
            return f"Dask cluster at {self.scheduler} ({n} workers)"
        return f"{self.workers} local process{'es' if self.workers > 1 else ''}"

    def _local(self):
        if self._executor is None:
            # Spawned children read NUMBA_NUM_THREADS when numba loads; the initializer makes sure.
            saved = os.environ.get("NUMBA_NUM_THREADS")
            os.environ["NUMBA_NUM_THREADS"] = "1"
            try:
                self._executor = ProcessPoolExecutor(self.workers, mp_context=get_context("spawn"),
                                                     initializer=_worker_start)
            finally:
                if saved is None:
                    os.environ.pop("NUMBA_NUM_THREADS", None)
                else:
                    os.environ["NUMBA_NUM_THREADS"] = saved
        return self._executor

    def map(self, fn, tasks: list):
        """Yield (index, fn(task)) for every task, in the order they finish."""
        tasks = list(tasks)
        if self._client is not None:
            yield from self._map_dask(fn, tasks)
        elif self.workers == 1 or len(tasks) <= 1:
            for i, task in enumerate(tasks):
                yield i, fn(task)
        else:
            pool = self._local()
            futures = {pool.submit(fn, task): i for i, task in enumerate(tasks)}
            try:
                for f in as_completed(futures):
                    try:
                        result = f.result()
                    except BrokenProcessPool as err:
                        self._executor = None  # a fresh pool for the next batch
                        raise WorkerLost(f"a worker process died ({err})") from None
                    yield futures[f], result
            finally:  # interrupted or failed: drop the tasks not yet started
                for f in futures:
                    f.cancel()

    def _map_dask(self, fn, tasks):
        from distributed import as_completed as dask_completed
        from distributed.client import FutureCancelledError

        # pure=False: the same task twice is two runs (Dask would otherwise share one result).
        futures = [self._client.submit(_on_one_thread, fn, t, pure=False) for t in tasks]
        index = {f.key: i for i, f in enumerate(futures)}
        try:
            for f in dask_completed(futures, loop=self._client.loop):
                try:
                    result = f.result()
                except (FutureCancelledError, OSError) as err:
                    raise WorkerLost(f"the cluster lost the task ({err})") from None
                except Exception as err:
                    if type(err).__name__ == "KilledWorker":
                        raise WorkerLost(f"a cluster worker died running the task ({err})") from None
                    raise
                yield index[f.key], result
        finally:
            for f in futures:
                f.cancel()

    def close(self, abandon: bool = False):
        """Shut the pool down; `abandon`: stop the running tasks too (their processes are
        terminated), as when the caller is being interrupted."""
        if self._executor is not None:
            if abandon:
                # ProcessPoolExecutor has no public way to stop a running task; without this
                # a terminated caller leaves its workers running on, orphaned.
                for process in list(getattr(self._executor, "_processes", {}).values()):
                    process.terminate()
            self._executor.shutdown(wait=not abandon, cancel_futures=True)
            self._executor = None
        if self._client is not None:
            self._client.close()
            self._client = None

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        self.close(abandon=exc_type is not None and issubclass(exc_type, (KeyboardInterrupt, SystemExit)))


def exit_on_sigterm():
    """Turn SIGTERM into SystemExit in this (main) process, so that `with WorkerPool(...)`
    stops its workers and finished runs stay recorded (the command line calls it)."""
    import signal
    import sys

    signal.signal(signal.SIGTERM, lambda signum, frame: sys.exit(128 + signum))


def pool_for(workers, scheduler: str | None = None):
    """A context giving a WorkerPool: `workers` itself when it is one (left open for its
    owner), else a new pool of that many local processes (or on the Dask `scheduler`), closed
    on leaving."""
    if isinstance(workers, WorkerPool):
        if scheduler is not None:
            raise ValueError("give either a WorkerPool or a scheduler address, not both")
        return nullcontext(workers)
    return WorkerPool(workers, scheduler)


def run_tasks(fn, tasks: list, workers=1, scheduler: str | None = None):
    """Yield (index, fn(task)) for every task, in the order they finish; `workers`: a count
    (a pool for this batch) or a WorkerPool."""
    with pool_for(workers, scheduler) as pool:
        yield from pool.map(fn, tasks)
