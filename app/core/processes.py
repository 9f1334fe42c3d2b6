"""Settings for the processes started one per core: worker processes and ``bench sweep``'s pool."""

from __future__ import annotations

import os

# OpenBLAS, OpenMP and MKL start a pool of one thread per core in every process, and an idle pool
# spins before it sleeps.  With one process per core the pools steal each other's cores: two
# workers on 2 cores took 0.45 s per sweep member, against 0.39 s with one thread each (the same
# as one process alone; measured, docs/performance.md).  A value the user set is kept.
NATIVE_THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def single_threaded_children() -> None:
    """Make the processes started from now on use one native thread each.

    Must run before the children start: the pools read these variables when NumPy is imported,
    which a spawned child does before any of our code runs.
    """
    for name in NATIVE_THREAD_VARIABLES:
        os.environ.setdefault(name, "1")
