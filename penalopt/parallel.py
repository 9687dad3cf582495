"""Evaluating a batch of designs on several local processes.

``workers: N`` splits each batch the optimiser hands over into N contiguous
chunks, evaluates them in worker processes (each holding its own copy of the
mechanism and penalty, built once from the study spec), and joins the records
in order. Every design's evaluation, bisection included, depends on that design
alone, so the records are the same for any N: only the wall time changes.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
from concurrent.futures import ProcessPoolExecutor
from dataclasses import fields
from typing import Any

import numpy as np

from .penalty import EvaluationBatch

_WORKER_OBJECTIVE = None


def _init_worker(spec_data: dict[str, Any], file: str, threads: int) -> None:
    global _WORKER_OBJECTIVE
    # Ctrl-C reaches the whole process group: the main process stops the run at a safe
    # point (study._StopRequest); a worker dying mid-chunk would only break the pool
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    os.environ.setdefault("NUMBA_NUM_THREADS", str(threads))
    try:
        import numba

        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    except ImportError:  # pragma: no cover - numba is a dependency
        pass
    from .config import StudySpec
    from .study import build_study

    study = build_study(StudySpec.model_validate(spec_data), file=file)
    _WORKER_OBJECTIVE = study.objective


def _evaluate_chunk(designs: np.ndarray) -> EvaluationBatch:
    return _WORKER_OBJECTIVE(designs)


def concat_batches(batches: list[EvaluationBatch]) -> EvaluationBatch:
    return EvaluationBatch(**{f.name: np.concatenate([getattr(b, f.name) for b in batches]) for f in fields(EvaluationBatch)})


class PoolEvaluator:
    """A drop-in for PenalisedObjective.__call__ that spreads a batch over processes."""

    def __init__(self, objective, spec_data: dict[str, Any], file: str, workers: int, min_chunk: int = 1):
        self.objective = objective  # the local copy, for batches too small to split
        self.workers = workers
        self.min_chunk = min_chunk
        # spawn, not fork: numba's OpenMP threads may already run in this process,
        # and forking such a process is unsafe (the OpenMP runtime aborts the child)
        self._pool = ProcessPoolExecutor(max_workers=workers, initializer=_init_worker,
                                         initargs=(spec_data, file, 1), mp_context=multiprocessing.get_context("spawn"))

    def __call__(self, designs: np.ndarray) -> EvaluationBatch:
        designs = np.atleast_2d(designs)
        n = designs.shape[0]
        if n < 2 * self.min_chunk or self.workers == 1:
            return self.objective(designs)
        chunks = [c for c in np.array_split(designs, min(self.workers, n)) if len(c)]
        return concat_batches(list(self._pool.map(_evaluate_chunk, chunks)))

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)
