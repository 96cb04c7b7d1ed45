"""glibc's malloc set for a server that runs for weeks: a fixed mmap threshold and two arenas.

Left to itself, glibc raises its mmap threshold to the size of every large block that is freed (up to 32
MB), so buffers the size of a record block or a compressed chunk then come from the heaps of the threads'
arenas, where they are cut up, and one heap per thread that allocates (up to eight per core) each keep their
high-water mark. The server's resident memory then creeps up under churn, with nothing alive in Python
(``benchmarks/soak.py``: tracemalloc flat while RSS rose). A fixed threshold hands large blocks back to the
OS when they are freed, and two arenas bound how many heaps can hold fragments.

``tune_malloc`` runs before the server starts a thread; on a C library other than glibc it does nothing.
"""

import ctypes
import logging

_log = logging.getLogger(__name__)

M_MMAP_THRESHOLD = -3  # mallopt's parameter numbers (malloc.h)
M_ARENA_MAX = -8
MMAP_THRESHOLD_BYTES = 128 * 1024  # glibc's own starting value, now kept
ARENAS = 2


def tune_malloc() -> bool:
    """Set the threshold and the arena cap; whether the C library took them."""
    try:
        mallopt = ctypes.CDLL(None).mallopt  # the process's own C library, as services.procs reaches prctl
    except (OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    took = mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES) == 1 and mallopt(M_ARENA_MAX, ARENAS) == 1
    if not took:
        _log.warning("malloc: mallopt refused the mmap threshold or the arena cap; memory may creep under churn")
    return took
