"""numba's threading layer, chosen once for every compiled kernel, and whether this process is a
forked child (where the threaded kernels must not run).

Imported by the engine and by the Hunt platform's kernel before either launches a parallel
kernel: numba reads the layer at its first parallel launch.
"""

from __future__ import annotations

import os

import numba


def _choose_threading_layer() -> str:
    """OpenMP with passive waiting where numba has it, else numba's own work queue.

    Measured on a 2-core machine, one design shared between the two threads with ~0.3 ms of
    Python between calls (the simplex's pattern), per call: OpenMP passive 0.58 ms idle and
    0.97 ms beside a CPU-bound process; the work queue 1.13 / 0.98 ms (its sleeping worker wakes
    slowly, so the split gained little); OpenMP's default spin-then-sleep 0.54 / 1.67 ms mean
    (and 7.7 ms for a design on one thread, the spinning worker starving it). So OpenMP, told
    not to spin (OMP_WAIT_POLICY=PASSIVE). GNU OpenMP is not fork-safe: see ``forked``.
    NUMBA_THREADING_LAYER (and OMP_WAIT_POLICY) set by the user win.
    """
    import importlib.util

    if "NUMBA_THREADING_LAYER" in os.environ:
        return os.environ["NUMBA_THREADING_LAYER"]
    if importlib.util.find_spec("numba.np.ufunc.omppool") is not None:
        os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # read by libgomp when it loads, at the first launch
        numba.config.THREADING_LAYER = "omp"
        return "omp"
    numba.config.THREADING_LAYER = "workqueue"
    return "workqueue"


LAYER = _choose_threading_layer()
_PARENT_PID = os.getpid()


def forked() -> bool:
    """True in a child forked from this process: a parallel kernel must not run there (GNU
    OpenMP, once used, aborts a forked child that launches it), so callers use the serial
    variants (``serial``) instead. Spawned processes import afresh and are not affected."""
    return os.getpid() != _PARENT_PID
