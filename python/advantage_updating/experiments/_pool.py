"""The local worker pool of the experiments (:func:`~advantage_updating.experiments.run_cases`,
the ``lq`` and ``deep`` runs): processes that die with their parent and are killed, not
waited for, on Ctrl-C or a failure."""

from __future__ import annotations

import numbers
import os
import signal
import sys
from collections.abc import Iterator
from concurrent.futures import Executor, ProcessPoolExecutor
from contextlib import contextmanager

#: The most worker processes a run may ask for (``--jobs``); a run never starts more than
#: it has cases, and more than the cores only share them.
MAX_JOBS = 1024

#: The ``threads`` of each ``learn`` in this process: None (every core that gains) in the
#: parent, which runs a single job itself; in a pool's worker, its share of the cores, so
#: that ``jobs`` workers times their threads never exceed the cores (set by the pool).
_learn_threads: int | None = None


def learn_threads() -> int | None:
    """The ``threads`` argument for the experiments' ``learn`` calls in this process."""
    return _learn_threads


def threads_per_worker(jobs: int) -> int:
    """Each of ``jobs`` workers' share of the cores, at least one thread."""
    return max(1, (os.cpu_count() or 1) // jobs)


def check_jobs(jobs: int | None) -> None:
    """``jobs``: None (all cores) or a whole number from 1 to :data:`MAX_JOBS`."""
    if jobs is None:
        return
    whole = isinstance(jobs, numbers.Integral) and not isinstance(jobs, bool)
    if not whole or not 1 <= jobs <= MAX_JOBS:
        raise ValueError(f"--jobs must be >= 1 and <= {MAX_JOBS} (worker processes), got {jobs!r}")


@contextmanager
def _local_pool(jobs: int) -> Iterator[ProcessPoolExecutor]:
    """A process pool of ``jobs`` workers that die with this process and, on Ctrl-C or a
    failure, are killed at once rather than waited for (they may be minutes into a case)."""
    executor = ProcessPoolExecutor(
        max_workers=jobs,
        initializer=_init_worker,
        initargs=(os.getpid(), threads_per_worker(jobs)),
    )
    try:
        yield executor
    except BaseException:
        _kill_workers(executor)
        raise
    finally:
        executor.shutdown(wait=True, cancel_futures=True)


def _init_worker(parent: int, threads: int = 1) -> None:
    """In a worker: Ctrl-C is the parent's to handle (it stops the workers itself), and on
    Linux the worker is killed when its parent dies, however it dies (SIGKILL, say), rather
    than computing on as an orphan for minutes. Its ``learn`` calls use ``threads``."""
    global _learn_threads
    _learn_threads = threads
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            pr_set_pdeathsig = 1
            ctypes.CDLL(None).prctl(pr_set_pdeathsig, signal.SIGKILL)
        except (OSError, AttributeError):
            return
        if os.getppid() != parent:  # the parent died before prctl
            os._exit(1)


def _kill_workers(executor: Executor) -> None:
    kill = getattr(executor, "kill_workers", None)  # Python >= 3.14
    if callable(kill):
        kill()
        return
    for process in list((getattr(executor, "_processes", None) or {}).values()):
        process.kill()
