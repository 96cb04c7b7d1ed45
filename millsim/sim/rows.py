"""How a chunk of members shares the kernel's rows, and how compiled code indexes them.

Runs ("members") are advanced in chunks of ``width`` members (``chunk_width``: as many as a row holds).
Every quantity of a chunk is a row of ``ROW`` floats holding it for every stand (or looper) and member,
stand ``i`` of member ``b`` at ``row * ROW + i * width + b``, and the loops run over whole rows: a single
run is vectorised across its stands and loopers, a batch across stands and members. The row stride is a
compile-time constant, which lets LLVM prove the rows independent and turn every loop into SIMD
instructions; indices are unsigned (``at``) so that numba adds no negative-index wraparound, which would
make LLVM gather element by element. Loops over a row run to a multiple of ``PAD`` entries, the entries
past the last stand being scratch, so no loop ends in a scalar remainder.
"""

import numpy as np

from millsim.sim.jit import compiled
from millsim.sim.slots import PAD, ROW


def chunk_width(n_stands: int, n_members: int) -> int:
    """Members per chunk: as many as a (padded) row holds for this mill, spread evenly over the chunks.

    >>> chunk_width(7, 1), chunk_width(7, 100), chunk_width(2, 5)
    (1, 10, 5)
    """
    most = (ROW // PAD * PAD) // n_stands
    while most > 1 and -(-n_stands * most // PAD) * PAD > ROW:
        most -= 1
    if most < 1:
        raise ValueError(f"n_stands={n_stands}: the kernel's rows hold at most {ROW} stands")
    n_chunks = -(-n_members // most)
    return max(1, -(-n_members // n_chunks))


@compiled(inline=True)
def at(row, q):
    """Index of entry ``q`` of ``row``. Unsigned, so numba skips its negative-index wraparound, whose
    selects would stop LLVM from loading consecutive entries as one vector."""
    return unsigned(row * ROW + q)


@compiled(inline=True)
def unsigned(i):
    """An index known to be non-negative, unsigned for the same reason as ``at``."""
    return np.uint64(i)


@compiled(inline=True)
def padded(count):
    """``count`` rounded up to a multiple of ``PAD``."""
    return -(-count // PAD) * PAD


def row_layout(per_member: np.ndarray, width: int) -> np.ndarray:
    """Rows (n_rows, ROW), flattened, of a chunk from a per-member table (n_rows, columns[, members]); spare
    members repeat the last one."""
    table = per_member if per_member.ndim == 3 else per_member[..., None]
    table = table[..., np.minimum(np.arange(width), table.shape[-1] - 1)]
    rows = np.zeros((table.shape[0], ROW))
    rows[:, : table.shape[1] * width] = table.reshape(table.shape[0], -1)
    return rows.reshape(-1)


def member_columns(rows: np.ndarray, n_columns: int, width: int, b: int = 0) -> np.ndarray:
    """The per-member table (n_rows, n_columns) of member ``b`` of a chunk's rows (a view: writing it writes
    the rows)."""
    return rows.reshape(-1, ROW)[:, : n_columns * width].reshape(-1, n_columns, width)[..., b]
