"""plant.executors: every executor returns [fn(task) for task in tasks], in order."""

from __future__ import annotations

import itertools
import threading

import numpy as np
import pytest

import plant
from plant.executors import chunked, guided_chunks


def seeded_draws(task: tuple[int, int]) -> list[float]:
    """A task that carries its own seed (no global random state): ``size`` normal draws."""
    seed, size = task
    return [float(v) for v in np.random.default_rng(seed).standard_normal(size)]


_TASKS = [(seed, 1 + seed % 3) for seed in range(23)]
# the reference: the plain loop, not an executor
_EXPECTED = [seeded_draws(task) for task in _TASKS]


def test_chunked_keeps_order_and_sizes() -> None:
    assert chunked(list(range(7)), 3) == [[0, 1, 2], [3, 4, 5], [6]]
    assert chunked([], 2) == []
    with pytest.raises(ValueError, match="chunk size"):
        chunked([1], 0)


@pytest.mark.parametrize(
    ("n_tasks", "workers"), [(0, 2), (1, 2), (7, 1), (34, 2), (579, 2), (5000, 3)]
)
def test_guided_chunks_shrink_and_keep_order(n_tasks: int, workers: int) -> None:
    tasks = list(range(n_tasks))
    chunks = guided_chunks(tasks, workers)
    assert [t for chunk in chunks for t in chunk] == tasks
    sizes = [len(c) for c in chunks]
    assert all(a >= b for a, b in itertools.pairwise(sizes))  # large first, small last
    if n_tasks:
        assert sizes[0] == -(-n_tasks // (4 * workers))  # the fixed default's chunk first
        assert min(sizes) >= 1
        assert sizes[-1] <= max(1, -(-n_tasks // (64 * workers)))  # a small last chunk
    if n_tasks >= 64 * workers:
        assert len(chunks) <= 16 * 4 * workers  # never one chunk per task


@pytest.mark.dask
def test_dask_default_chunks_are_guided_and_equal_the_loop() -> None:
    calls: list[tuple[int, int]] = []
    with plant.DaskExecutor(workers=2, processes=False) as executor:
        out = executor.map(seeded_draws, _TASKS, progress=lambda d, t: calls.append((d, t)))
    assert out == _EXPECTED
    assert len(calls) == len(guided_chunks(_TASKS, 2))  # one report per chunk
    assert calls[-1] == (len(_TASKS), len(_TASKS))


@pytest.mark.parametrize("chunk_size", [None, 1, 5, 100])
def test_serial_executor_equals_the_loop(chunk_size: int | None) -> None:
    calls: list[tuple[int, int]] = []
    out = plant.SerialExecutor(chunk_size).map(
        seeded_draws, _TASKS, progress=lambda d, t: calls.append((d, t))
    )
    assert out == _EXPECTED
    assert calls[-1] == (len(_TASKS), len(_TASKS))
    assert all(a[0] < b[0] for a, b in itertools.pairwise(calls))


@pytest.mark.slow
def test_process_executor_equals_the_loop() -> None:
    calls: list[tuple[int, int]] = []
    with plant.ProcessExecutor(2, chunk_size=4) as executor:
        out = executor.map(seeded_draws, _TASKS, progress=lambda d, t: calls.append((d, t)))
        again = executor.map(seeded_draws, _TASKS[:3])  # the pool is reused
    assert out == _EXPECTED
    assert again == _EXPECTED[:3]
    assert sorted(calls)[-1] == (len(_TASKS), len(_TASKS)) and len(calls) == 6


@pytest.mark.dask
def test_dask_executor_equals_the_loop() -> None:
    calls: list[tuple[int, int]] = []
    with plant.DaskExecutor(workers=2, processes=False, chunk_size=4) as executor:
        out = executor.map(seeded_draws, _TASKS, progress=lambda d, t: calls.append((d, t)))
        assert executor.map(seeded_draws, []) == []
    assert out == _EXPECTED
    assert calls[-1] == (len(_TASKS), len(_TASKS)) and len(calls) == 6


def test_make_executor_choices_and_errors() -> None:
    assert isinstance(plant.make_executor(), plant.SerialExecutor)
    assert isinstance(plant.make_executor(workers=1), plant.SerialExecutor)
    with pytest.raises(ValueError, match="--workers and --scheduler"):
        plant.make_executor(2, "tcp://localhost:1")
    with pytest.raises(ValueError, match="--workers"):
        plant.make_executor(0)
    with pytest.raises(ValueError, match="workers"):
        plant.ProcessExecutor(0)
    assert plant.ProcessExecutor(2).map(seeded_draws, []) == []


@pytest.mark.dask
@pytest.mark.slow
def test_make_executor_starts_a_local_dask_cluster() -> None:
    executor = plant.make_executor(workers=2)
    try:
        assert isinstance(executor, plant.DaskExecutor)
        assert executor.map(seeded_draws, _TASKS[:5]) == _EXPECTED[:5]
    finally:
        executor.close()


@pytest.mark.dask
def test_dask_executor_joins_a_scheduler_and_leaves_it_running() -> None:
    from dask.distributed import LocalCluster

    with LocalCluster(
        n_workers=1, threads_per_worker=1, processes=False, dashboard_address=":0"
    ) as cluster:
        executor = plant.make_executor(scheduler=cluster.scheduler_address)
        assert isinstance(executor, plant.DaskExecutor)
        assert executor.map(seeded_draws, _TASKS[:4]) == _EXPECTED[:4]
        executor.close()
        # the cluster was not the executor's: it still serves a new client
        with plant.DaskExecutor(scheduler=cluster.scheduler_address) as again:
            assert again.map(seeded_draws, _TASKS[4:6]) == _EXPECTED[4:6]


# what the warm-ups did: the threads that ran one (a Dask cluster of threads shares this list)
_WARMED: list[int] = []
_FLAG = "cold"


def record_thread(task: str) -> None:
    """A warm-up: note which thread ran it (``task`` is ignored)."""
    _WARMED.append(threading.get_ident())


def failing_warm_up(task: str) -> None:
    """A warm-up that fails (executors drop its error)."""
    raise RuntimeError(task)


def thread_of(task: int) -> int:
    """The thread running the task."""
    return threading.get_ident()


def set_flag(value: str) -> None:
    """A warm-up that leaves a mark in the worker process."""
    global _FLAG
    _FLAG = value


def test_serial_warm_runs_now_and_raises() -> None:
    _WARMED.clear()
    executor = plant.SerialExecutor()
    executor.warm(record_thread, "x")
    assert _WARMED == [threading.get_ident()]
    with pytest.raises(RuntimeError, match="boom"):
        executor.warm(failing_warm_up, "boom")


@pytest.mark.dask
def test_dask_warm_runs_once_in_every_worker_thread() -> None:
    _WARMED.clear()
    with plant.DaskExecutor(workers=2, processes=False, chunk_size=1) as executor:
        executor.warm(record_thread, "x")
        out = executor.map(thread_of, list(range(12)))
        assert len(_WARMED) == 2 and len(set(_WARMED)) == 2  # once per worker, map waited
        assert set(out) <= set(_WARMED)  # in the threads that run the tasks
        executor.warm(record_thread, "again", wait=True)  # returns when every worker has run it
        assert len(_WARMED) == 4
        executor.warm(failing_warm_up, "dropped")  # best effort: not raised, tasks still run
        assert executor.map(seeded_draws, _TASKS) == _EXPECTED


def pid_and_flag(task: int) -> tuple[int, str]:
    """The worker process and its mark."""
    import os

    return os.getpid(), _FLAG


@pytest.mark.slow
def test_process_warm_runs_in_every_worker_process_first() -> None:
    with plant.ProcessExecutor(2, chunk_size=1) as executor:
        executor.warm(failing_warm_up, "dropped")  # best effort: the workers still start
        executor.warm(set_flag, "warm")  # run by every worker process before its first task
        first = executor.map(pid_and_flag, list(range(8)))
        assert [flag for _, flag in first] == ["warm"] * 8
        # a running pool keeps its processes (a certificate per call must not respawn them)
        executor.warm(set_flag, "warmer", wait=True)
        again = executor.map(pid_and_flag, list(range(8)))
        assert {pid for pid, _ in again} <= {pid for pid, _ in first}
        assert {flag for _, flag in again} <= {"warm", "warmer"}
        assert executor.map(seeded_draws, _TASKS) == _EXPECTED
    with plant.ProcessExecutor(2) as executor:
        executor.warm(set_flag, "started", wait=True)  # starts the workers now
        assert [flag for _, flag in executor.map(pid_and_flag, [0, 1])] == ["started"] * 2
