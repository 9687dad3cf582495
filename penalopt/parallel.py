"""Evaluating a batch of designs on several local processes.

``workers: N`` splits each batch the optimiser hands over into N contiguous
chunks, evaluates them in worker processes, and joins the records in order.
Every design's evaluation, bisection included, depends on that design alone, so
the records are the same for any N: only the wall time changes.

The pool knows nothing of studies: it takes any picklable ``factory`` that builds
the batched objective in each worker (as scipy's ``workers`` takes any map-like), and
puts the folders of its ``sys_path`` attribute, if any, on the worker's path first.
"""

from __future__ import annotations

import multiprocessing
import signal
import sys
from concurrent.futures import ProcessPoolExecutor
from dataclasses import fields
from typing import Callable

import numpy as np

from .records import EvaluationBatch

_WORKER_OBJECTIVE = None


def _init_worker(factory: Callable[[], Callable[[np.ndarray], EvaluationBatch]], threads: int) -> None:
    global _WORKER_OBJECTIVE
    # the folders the parent imported the study's plug-ins from (ObjectiveFactory.sys_path), before
    # the factory imports them: spawn copies the parent's sys.path as it is when the pool starts,
    # which may lack a folder put there for a while, or under a name relative to another folder
    for folder in reversed(getattr(factory, "sys_path", ())):
        if folder not in sys.path:
            sys.path.insert(0, folder)
    # Ctrl-C reaches the whole process group: the main process stops the run at a safe
    # point (run.StopRequest); a worker dying mid-chunk would only break the pool
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # only the number of active threads: NUMBA_NUM_THREADS must not be set here, as numba is
    # imported already (unpickling the factory imports penalopt) and compares its pool size with
    # the variable at every compilation, which then fails ("Cannot set NUMBA_NUM_THREADS to a
    # different value once the threads have been launched") wherever a worker compiles a kernel
    try:
        import numba

        numba.set_num_threads(max(1, min(threads, numba.config.NUMBA_NUM_THREADS)))
    except ImportError:  # pragma: no cover - numba is a dependency
        pass
    _WORKER_OBJECTIVE = factory()


def _evaluate_chunk(designs: np.ndarray, reference: tuple[np.ndarray, float] | None = None) -> EvaluationBatch:
    if reference is not None:  # a moving G: the one in force travels with the chunk
        _WORKER_OBJECTIVE.set_reference(*reference)
    return _WORKER_OBJECTIVE(designs)


def concat_batches(batches: list[EvaluationBatch]) -> EvaluationBatch:
    return EvaluationBatch(**{f.name: np.concatenate([getattr(b, f.name) for b in batches]) for f in fields(EvaluationBatch)})


class PoolEvaluator:
    """A drop-in for PenalisedObjective.__call__ that spreads a batch over processes."""

    def __init__(self, objective, factory: Callable[[], Callable], workers: int, min_chunk: int = 1):
        self.objective = objective  # the local copy, for batches too small to split
        self.workers = workers
        self.min_chunk = min_chunk
        self._reference: tuple[np.ndarray, float] | None = None
        # spawn, not fork: numba's threads may already run in this process, and
        # forking such a process is unsafe (a threading runtime may abort the child)
        self._pool = ProcessPoolExecutor(max_workers=workers, initializer=_init_worker, initargs=(factory, 1),
                                         mp_context=multiprocessing.get_context("spawn"))

    def __call__(self, designs: np.ndarray) -> EvaluationBatch:
        designs = np.atleast_2d(designs)
        n = designs.shape[0]
        if n < 2 * self.min_chunk or self.workers == 1:
            return self.objective(designs)
        chunks = [c for c in np.array_split(designs, min(self.workers, n)) if len(c)]
        return concat_batches(list(self._pool.map(_evaluate_chunk, chunks, [self._reference] * len(chunks))))

    def set_reference(self, reference: np.ndarray, value: float) -> None:
        self.objective.set_reference(reference, value)
        self._reference = (np.array(reference, dtype=float), float(value))

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)
