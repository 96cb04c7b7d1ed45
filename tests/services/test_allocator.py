"""The server's malloc keeps large blocks out of its arenas' heaps after a large free (services.allocator)."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
# In a fresh interpreter: free a 4 MB block (glibc then raises its mmap threshold to 4 MB unless it is fixed),
# then ask for 2 MB and print whether that block was mapped on its own (1) or cut from a heap (0).
PROBE = """
import ctypes, sys
sys.path.insert(0, {root!r})
class MallInfo2(ctypes.Structure):
    _fields_ = [(n, ctypes.c_size_t) for n in ("arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks",
                                               "fsmblks", "uordblks", "fordblks", "keepcost")]
libc = ctypes.CDLL(None)
libc.malloc.restype, libc.malloc.argtypes = ctypes.c_void_p, [ctypes.c_size_t]
libc.free.argtypes = [ctypes.c_void_p]
libc.mallinfo2.restype = MallInfo2
if sys.argv[1] == "tuned":
    from services.allocator import tune_malloc
    assert tune_malloc()
libc.free(libc.malloc(4 << 20))
before = libc.mallinfo2().hblks
block = libc.malloc(2 << 20)
print(libc.mallinfo2().hblks - before)
"""


def _mapped_after_a_large_free(mode: str) -> int:
    # glibc's own defaults: any of its malloc variables turns the dynamic threshold off (Dask's nanny, run by an
    # earlier test, leaves MALLOC_TRIM_THRESHOLD_ in this process's environment)
    env = {k: v for k, v in os.environ.items() if not k.startswith("MALLOC_") and k != "GLIBC_TUNABLES"}
    out = subprocess.run(
        [sys.executable, "-c", PROBE.format(root=str(ROOT)), mode], capture_output=True, text=True, check=False, env=env
    )
    assert out.returncode == 0, out.stderr
    return int(out.stdout)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt and mallinfo2")
def test_large_blocks_stay_mapped_after_a_large_free_once_tuned():
    assert _mapped_after_a_large_free("plain") == 0  # glibc's dynamic threshold: the heap takes it
    assert _mapped_after_a_large_free("tuned") == 1
