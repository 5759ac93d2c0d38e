"""One interface for every set of runs: serial, local processes, or a Dask cluster.

An :class:`Executor` maps a picklable top-level function over a list of picklable tasks and
returns the results in task order.  Tasks are grouped into chunks so the per-task overhead of
shipping work to another process is small (by default chunks that shrink towards the end, so
the workers finish together: :func:`guided_chunks`); every task carries what it needs (its own seed
included), so the same tasks give the same results on every executor.

- :class:`SerialExecutor`: in this process (the default everywhere).
- :class:`ProcessExecutor`: ``workers`` local processes (``concurrent.futures`` with the
  ``spawn`` start method, safe with threads and on every platform).
- :class:`DaskExecutor`: Dask distributed (the ``lcegait[dask]`` extra): ``workers`` starts a
  local cluster of that many single-threaded worker processes, ``scheduler`` joins an existing
  cluster at an address.  What it started it closes.

:func:`make_executor` turns the command line's ``--workers N`` / ``--scheduler ADDRESS`` into one.
The three executors here also have ``warm(fn, task)`` (not part of the protocol: callers look
for it): run a function once in every worker ahead of the tasks (import the modules and design
what the tasks need), so that a caller can overlap that start-up cost with its own work.

docs/sweeps.md describes the interface.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any, Protocol, TypeVar

__all__ = [
    "LOCAL_CLUSTER_CONFIG",
    "DaskExecutor",
    "Executor",
    "ProcessExecutor",
    "SerialExecutor",
    "chunked",
    "guided_chunks",
    "make_executor",
]

T = TypeVar("T")
R = TypeVar("R")

#: ``progress(done, total)``: tasks finished so far and the number of tasks.
Progress = Callable[[int, int], None]

#: Dask settings of the local cluster a :class:`DaskExecutor` starts: its background work made
#: rarer.  Its tasks are seconds of CPU-bound Python on as many workers as there are cores,
#: where each worker's statistical profiler (every 10 ms), event-loop check (20 ms) and memory
#: check (100 ms) cost about 5 % of the CPU besides the tasks (measured on 128 certification
#: runs: worker process CPU / task thread CPU 1.04–1.07 by default, 1.005 with these).
LOCAL_CLUSTER_CONFIG: dict[str, object] = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.worker.memory.monitor-interval": "1s",
}


class Executor(Protocol):
    """Maps a function over tasks, results in task order (a structural protocol).

    ``fn`` must be a top-level (importable) function and every task picklable, so that an
    executor running elsewhere can ship them; ``fn`` must not depend on global random state.
    """

    def map(
        self, fn: Callable[[Any], R], tasks: Sequence[Any], progress: Progress | None = None
    ) -> list[R]:
        """``[fn(task) for task in tasks]``, computed by the executor.

        Parameters
        ----------
        fn : callable
            A picklable top-level function of one task.
        tasks : sequence
            Picklable tasks.
        progress : callable, optional
            ``progress(done, total)`` after every finished chunk (in this process).

        Returns
        -------
        list
            The results, in the order of ``tasks``.
        """
        ...

    def close(self) -> None:
        """Release what the executor started (worker processes, a local cluster)."""
        ...


def chunked(tasks: Sequence[T], size: int) -> list[list[T]]:
    """``tasks`` in consecutive chunks of ``size`` (the last may be shorter).

    Parameters
    ----------
    tasks : sequence
    size : int
        Tasks per chunk (≥ 1).

    Returns
    -------
    list of list
    """
    if size < 1:
        raise ValueError(f"chunk size must be >= 1, got {size}")
    return [list(tasks[i : i + size]) for i in range(0, len(tasks), size)]


def run_chunk(fn: Callable[[Any], R], chunk: Sequence[Any]) -> list[R]:
    """``[fn(task) for task in chunk]``: what one worker does with one chunk.

    Parameters
    ----------
    fn : callable
        The task function (picklable: it is shipped to the worker).
    chunk : sequence
        The tasks of this chunk, in order.

    Returns
    -------
    list
        ``fn(task)`` of each task, in the chunk's order.
    """
    return [fn(task) for task in chunk]


def run_warmers(warmers: Sequence[tuple[Callable[[Any], object], Any]]) -> None:
    """``fn(task)`` of every ``(fn, task)`` pair: a worker process's start-up warm-ups.

    Parameters
    ----------
    warmers : sequence of (callable, object)
        The warm-ups given to :meth:`ProcessExecutor.warm`, in order.
    """
    for fn, task in warmers:
        try:
            fn(task)
        except Exception:  # best effort: a task that needs what failed raises the error
            pass


def _nothing(task: object) -> None:
    """A task that does nothing (starts a worker process)."""


def guided_chunks(tasks: Sequence[T], workers: int) -> list[list[T]]:
    """``tasks`` in consecutive chunks that shrink as the tasks run out (guided scheduling).

    Each chunk takes 1/(4·workers) of the tasks not yet chunked (so the first is the
    fixed default's size), but not fewer than 1/(64·workers) of all tasks: large chunks
    first keep the per-chunk cost of shipping small, small ones last let the workers finish
    together (with equal chunks the last one runs while the other workers wait).

    Parameters
    ----------
    tasks : sequence
    workers : int
        The workers that take chunks (≥ 1).

    Returns
    -------
    list of list
        The chunks, in the tasks' order (concatenated they are ``tasks``).
    """
    share = 4 * max(1, workers)
    least = max(1, math.ceil(len(tasks) / (16 * share)))
    out: list[list[T]] = []
    start = 0
    while start < len(tasks):
        size = max(least, math.ceil((len(tasks) - start) / share))
        out.append(list(tasks[start : start + size]))
        start += size
    return out


def _chunks(tasks: Sequence[T], workers: int, chunk_size: int | None) -> list[list[T]]:
    """Chunks of ``chunk_size`` tasks if given, else :func:`guided_chunks`."""
    if chunk_size is not None:
        if chunk_size < 1:
            raise ValueError(f"chunk_size must be >= 1, got {chunk_size}")
        return chunked(tasks, chunk_size)
    return guided_chunks(tasks, workers)


class SerialExecutor:
    """Runs every task in this process, in order.

    Parameters
    ----------
    chunk_size : int, optional
        Tasks between progress reports (default: about 1 % of the tasks).
    """

    def __init__(self, chunk_size: int | None = None) -> None:
        self.chunk_size = chunk_size

    def map(
        self, fn: Callable[[Any], R], tasks: Sequence[Any], progress: Progress | None = None
    ) -> list[R]:
        """``[fn(task) for task in tasks]`` (see :meth:`Executor.map`).

        Parameters
        ----------
        fn : callable
            The task function.
        tasks : sequence
            The tasks.
        progress : callable, optional
            ``progress(done, total)`` after each chunk.

        Returns
        -------
        list
            ``fn(task)`` of each task, in the tasks' order.
        """
        size = self.chunk_size or max(1, len(tasks) // 100)
        out: list[R] = []
        for chunk in chunked(tasks, size):
            out.extend(run_chunk(fn, chunk))
            if progress is not None:
                progress(len(out), len(tasks))
        return out

    def warm(self, fn: Callable[[Any], object], task: Any, *, wait: bool = False) -> None:
        """``fn(task)`` now, in this process (the one worker; see :meth:`DaskExecutor.warm`).

        Unlike the other executors' warm-ups, an error here is raised.

        Parameters
        ----------
        fn : callable
            What to run once per worker (its result is dropped).
        task : object
            Its argument.
        wait : bool
            Ignored: it has run when this returns.
        """
        fn(task)

    def close(self) -> None:
        """Nothing to release."""

    def __enter__(self) -> SerialExecutor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class ProcessExecutor:
    """Runs chunks of tasks in ``workers`` local processes (started on first use, reused).

    Parameters
    ----------
    workers : int
        Number of worker processes (≥ 1).
    chunk_size : int, optional
        Tasks per chunk (default: shrinking chunks, :func:`guided_chunks`).
    """

    def __init__(self, workers: int, chunk_size: int | None = None) -> None:
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
        self.workers = workers
        self.chunk_size = chunk_size
        self._pool: Any = None
        self._warmers: list[tuple[Callable[[Any], object], Any]] = []

    def _executor(self) -> Any:
        if self._pool is None:
            import multiprocessing
            from concurrent.futures import ProcessPoolExecutor

            # spawn: no inherited threads or locks (fork is unsafe with BLAS/dask threads);
            # every worker process runs the warm-ups first (they are fixed when the pool starts)
            self._pool = ProcessPoolExecutor(
                max_workers=self.workers,
                mp_context=multiprocessing.get_context("spawn"),
                initializer=run_warmers,
                initargs=(tuple(self._warmers),),
            )
        return self._pool

    def warm(self, fn: Callable[[Any], object], task: Any, *, wait: bool = False) -> None:
        """Run ``fn(task)`` first in every worker process (see :meth:`DaskExecutor.warm`).

        Worker processes not started yet run it before their first task (every warm-up so
        far, in order); running ones get it as ``workers`` tasks, which is best effort (one
        worker may take two).  A warm-up's error is dropped (a task that needs what failed
        raises it).

        Parameters
        ----------
        fn : callable
            A picklable top-level function (result dropped).
        task : object
            Its picklable argument.
        wait : bool
            Start the workers now and return when they have run it; else they start with the
            next :meth:`map`.
        """
        self._warmers.append((fn, task))
        if self._pool is None and not wait:
            return
        fresh = self._pool is None
        pool = self._executor()
        job = (_nothing, None) if fresh else (run_warmers, [(fn, task)])
        futures = [pool.submit(*job) for _ in range(self.workers)]
        if wait:
            for future in futures:
                future.result()

    def map(
        self, fn: Callable[[Any], R], tasks: Sequence[Any], progress: Progress | None = None
    ) -> list[R]:
        """``[fn(task) for task in tasks]`` in the worker processes (see :meth:`Executor.map`).

        Parameters
        ----------
        fn : callable
            The task function (picklable).
        tasks : sequence
            The tasks (picklable).
        progress : callable, optional
            ``progress(done, total)`` as chunks finish.

        Returns
        -------
        list
            ``fn(task)`` of each task, in the tasks' order.
        """
        from concurrent.futures import as_completed

        if not tasks:
            return []
        chunks = _chunks(tasks, self.workers, self.chunk_size)
        pool = self._executor()
        futures = {pool.submit(run_chunk, fn, chunk): i for i, chunk in enumerate(chunks)}
        results: list[list[R] | None] = [None] * len(chunks)
        done = 0
        for future in as_completed(futures):
            index = futures[future]
            results[index] = future.result()
            done += len(chunks[index])
            if progress is not None:
                progress(done, len(tasks))
        return [r for part in results if part is not None for r in part]

    def close(self) -> None:
        """Shut the worker processes down."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def __enter__(self) -> ProcessExecutor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class DaskExecutor:
    """Runs chunks of tasks on a Dask distributed cluster (the ``lcegait[dask]`` extra).

    Give exactly one of ``workers`` and ``scheduler``.  The local cluster (or the client
    connection) is opened here and closed by :meth:`close`.

    Parameters
    ----------
    workers : int, optional
        Start a local cluster of this many single-threaded worker processes (with
        :data:`LOCAL_CLUSTER_CONFIG`).
    scheduler : str, optional
        Join the existing cluster whose scheduler is at this address (``tcp://host:8786``).
    chunk_size : int, optional
        Tasks per chunk (default: shrinking chunks, :func:`guided_chunks`).
    processes : bool
        For a local cluster, worker processes (True) or threads in this process (False, for
        small tests).
    """

    def __init__(
        self,
        workers: int | None = None,
        scheduler: str | None = None,
        chunk_size: int | None = None,
        *,
        processes: bool = True,
    ) -> None:
        if (workers is None) == (scheduler is None):
            raise ValueError("DaskExecutor: give exactly one of workers and scheduler")
        if workers is not None and (isinstance(workers, bool) or workers < 1):
            raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
        distributed = _distributed()
        self.chunk_size = chunk_size
        self._cluster: Any = None
        if workers is not None:
            import importlib

            dask_config: Any = importlib.import_module("dask.config")  # untyped, like _distributed
            with dask_config.set(LOCAL_CLUSTER_CONFIG):  # the nannies pass it to the workers
                self._cluster = distributed.LocalCluster(
                    n_workers=workers,
                    threads_per_worker=1,
                    processes=processes,
                    dashboard_address=":0",  # any free port: several clusters may run at once
                )
            self._client: Any = distributed.Client(self._cluster)
        else:
            self._client = distributed.Client(scheduler)
        self.workers = workers or max(1, len(self._client.scheduler_info()["workers"]))
        self._warming: list[Any] = []

    def warm(self, fn: Callable[[Any], object], task: Any, *, wait: bool = False) -> None:
        """Run ``fn(task)`` once on every worker of the cluster, ahead of the next tasks.

        For the start-up cost of a worker (imports, a controller design kept per worker): the
        call returns at once (unless ``wait``) so the caller can do its own part meanwhile; each
        worker runs it once, in the thread that runs its tasks, normally before the tasks
        submitted after it (the scheduler decides: a task that needs what it prepares must not
        rely on it having run).
        A warm-up is best effort: its error is dropped (a task that needs what failed raises
        it), and the next :meth:`map` waits for it.

        Parameters
        ----------
        fn : callable
            A picklable top-level function (its result is dropped).
        task : object
            Its picklable argument.
        wait : bool
            Return only when every worker has run it.
        """
        for address in self._client.scheduler_info()["workers"]:
            self._warming.append(
                self._client.submit(
                    fn, task, workers=[address], allow_other_workers=False, pure=False
                )
            )
        if wait:
            self._finish_warming()

    def _finish_warming(self) -> None:
        """Wait for the warm-ups and release them (an error there is not raised: see warm)."""
        warming, self._warming = self._warming, []
        if warming:
            _distributed().wait(warming)

    def map(
        self, fn: Callable[[Any], R], tasks: Sequence[Any], progress: Progress | None = None
    ) -> list[R]:
        """``[fn(task) for task in tasks]`` on the cluster (see :meth:`Executor.map`).

        Parameters
        ----------
        fn : callable
            The task function (picklable).
        tasks : sequence
            The tasks (picklable).
        progress : callable, optional
            ``progress(done, total)`` as chunks finish.

        Returns
        -------
        list
            ``fn(task)`` of each task, in the tasks' order.
        """
        if not tasks:
            return []
        as_completed = _distributed().as_completed
        chunks = _chunks(tasks, self.workers, self.chunk_size)
        futures = [self._client.submit(run_chunk, fn, chunk, pure=False) for chunk in chunks]
        index = {future.key: i for i, future in enumerate(futures)}
        done = 0
        for future in as_completed(futures):
            done += len(chunks[index[future.key]])
            if progress is not None:
                progress(done, len(tasks))
        parts: list[list[R]] = self._client.gather(futures)
        self._finish_warming()
        return [r for part in parts for r in part]

    def worker_cpu_seconds(self) -> dict[str, float]:
        """CPU time each worker process has used so far (all its threads) [s].

        For benchmarks: the difference over a computation is each worker's work, which the
        load of other jobs on the machine changes far less than the wall time.

        Returns
        -------
        dict of str to float
            Worker address → :func:`time.process_time` of its process [s].
        """
        import time

        times: dict[str, float] = self._client.run(time.process_time)
        return {address: float(t) for address, t in times.items()}

    def close(self) -> None:
        """Close the client, and the local cluster if this executor started it."""
        self._warming = []
        self._client.close()
        if self._cluster is not None:
            self._cluster.close()
            self._cluster = None

    def __enter__(self) -> DaskExecutor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def make_executor(workers: int | None = None, scheduler: str | None = None) -> Executor:
    """The executor of the command line's ``--workers N`` / ``--scheduler ADDRESS``.

    Parameters
    ----------
    workers : int, optional
        Local worker processes: 1 or None (with no ``scheduler``) → :class:`SerialExecutor`;
        N > 1 → a local Dask cluster of N workers if ``dask.distributed`` is installed, else
        :class:`ProcessExecutor` of N processes.
    scheduler : str, optional
        Address of a running Dask scheduler → :class:`DaskExecutor` joining it.

    Returns
    -------
    Executor
        Close it (``close()``) when done.

    Raises
    ------
    ValueError
        Both given, ``workers`` < 1, or a scheduler address without ``dask.distributed``
        installed (the message names ``--scheduler`` and the extra).
    """
    if workers is not None and scheduler is not None:
        raise ValueError("--workers and --scheduler: give one of them, not both")
    if workers is not None and (isinstance(workers, bool) or workers < 1):
        raise ValueError(f"--workers must be an integer >= 1, got {workers!r}")
    if scheduler is not None:
        if not _has_dask():
            raise ValueError(
                f"--scheduler {scheduler!r}: needs dask.distributed (pip install lcegait[dask])"
            )
        return DaskExecutor(scheduler=scheduler)
    if workers is None or workers == 1:
        return SerialExecutor()
    if _has_dask():
        return DaskExecutor(workers=workers)
    return ProcessExecutor(workers)


def _distributed() -> Any:
    """The ``dask.distributed`` module (imported only when a Dask executor is used; untyped)."""
    import importlib

    return importlib.import_module("dask.distributed")


def _has_dask() -> bool:
    """Whether ``dask.distributed`` can be imported (without importing it)."""
    import importlib.util

    try:
        return importlib.util.find_spec("dask.distributed") is not None
    except ModuleNotFoundError:
        return False
