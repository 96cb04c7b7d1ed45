"""How the kernel's modules are compiled: numba's options, and a disk cache keyed on all their sources.

numba's own cache (``cache=True``) checks only the file that defines a function. The kernel's functions
inline and call one another across its modules, so an edit to a helper in one file would leave the
callers in the others loading machine code compiled from the old helper. ``compiled`` keys every
function's cache entry on the source of every kernel module as well.
"""

import hashlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numba as nb
from numba.core.caching import FunctionCache

# Fast-math for FMA contraction and reciprocals only: no "nnan"/"ninf" (the divergence check needs
# isfinite) and no "reassoc" (it would cancel the compensated sum in trig.sincos). error_model="numpy"
# makes x/0 inf as in the numpy reference and keeps zero-division checks out of the SIMD loops.
JIT: dict[str, Any] = {"fastmath": {"contract", "nsz", "arcp"}, "error_model": "numpy"}

_HERE = Path(__file__).resolve().parent
# every file whose code or constants end up in the compiled kernel (tests/sim/test_slots.py checks the list)
KERNEL_SOURCES = tuple(
    _HERE / name
    for name in ("jit.py", "slots.py", "rows.py", "trig.py", "plant_kernel.py", "control_kernel.py", "kernel.py")
) + (_HERE.parent / "units.py",)


def _sources_hash() -> str:
    h = hashlib.sha256()
    for path in KERNEL_SOURCES:
        h.update(path.read_bytes())
    return h.hexdigest()


SOURCES_HASH = _sources_hash()


class _KernelCache(FunctionCache):
    """numba's cache of one function, its entries keyed also on ``SOURCES_HASH``."""

    def _index_key(self, sig, codegen):
        return (*super()._index_key(sig, codegen), SOURCES_HASH)


def compiled(*, inline: bool = False) -> Callable[[Callable[..., Any]], Any]:
    """``numba.njit`` with the kernel's options, cached in ``__pycache__`` under a key of all kernel sources.

    ``inline`` inlines the function into its callers at numba level (small numeric helpers); array
    arguments are not passed to inlined functions inside loops, which would add reference counting to
    every iteration.
    """

    def decorate(function: Callable[..., Any]) -> Any:
        dispatcher = nb.njit(inline="always" if inline else "never", **JIT)(function)
        dispatcher._cache = _KernelCache(dispatcher.py_func)  # what njit(cache=True) does, with our key
        return dispatcher

    return decorate
