"""The kernel's layout is declared once: the tables generate the offsets, and the compiled code's cache
key covers every source it is compiled from."""

import ast
from pathlib import Path

import numpy as np
import pytest

from millsim.physics.mill import Layout
from millsim.sim import jit, kernel, slots
from millsim.sim.tables import Bank

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("table, prefix", slots.TABLES, ids=[t.name for t, _ in slots.TABLES])
def test_module_names_are_the_offsets_of_their_table(table, prefix):
    declared = {f"{prefix}{name.upper()}": offset for (name, _), offset in zip(table.slots, table.offsets)}
    totals = (f"{prefix}ROWS", f"{prefix}SIZE")  # the table's size, beside its offsets
    bound = {name: getattr(slots, name) for name in dir(slots) if name.startswith(prefix) and name not in totals}
    assert bound == declared
    assert all(type(value) is int for value in bound.values())  # plain ints: numba freezes them as constants


@pytest.mark.parametrize("table", [t for t, _ in slots.TABLES], ids=[t.name for t, _ in slots.TABLES])
def test_no_two_slots_overlap_and_the_sizes_add_up(table):
    owner = np.full(table.size, -1)
    for i, (name, size) in enumerate(table.slots):
        span = table.span(name)
        assert size > 0 and len(span) == size, name
        assert (owner[span.start : span.stop] == -1).all(), f"{table.name}: {name} overlaps another slot"
        owner[span.start : span.stop] = i
    assert (owner >= 0).all()  # no gap: the sizes add up to the table
    assert len({name for name, _ in table.slots}) == len(table.slots)


def test_the_sizes_the_compiled_code_assumes():
    # _record copies u0, u1, s as six consecutive columns from CS_U0
    assert (slots.CS_U1, slots.CS_S) == (slots.CS_U0 + 2, slots.CS_U0 + 4)
    assert [len(slots.CONTROLLER_STATE.span(n)) for n in ("u0", "u1", "s")] == [2, 2, 2]
    # to_working copies the first four working rows from the first four blocks of the public layout
    lay = Layout(7)
    blocks = [lay.theta, lay.omega, lay.sigma, lay.torque]
    assert [b.start // lay.n_loopers for b in blocks] == [slots.X_THETA, slots.X_OMEGA, slots.X_SIGMA, slots.X_TORQUE]
    # Bank views K, G, G A (2x7) and G B (2x2) row-major from their slots
    assert [len(slots.BANK.span(n)) for n in ("gain", "g_proj", "ga", "gb")] == [2 * 7, 2 * 7, 2 * 7, 2 * 2]
    assert slots.ROW % slots.PAD == 0 and slots.ROW >= 7 * 10 + 2  # ten members of a seven-stand mill fit


def test_bank_views_cover_their_slots():
    table = np.zeros((slots.BANK_SLOTS, 3))
    bank = Bank(table)
    bank.gain[1] = np.arange(14).reshape(2, 7)
    bank.gb[0] = [[1, 2], [3, 4]]
    bank.cascade[0] = 1.0
    np.testing.assert_array_equal(table[slots.B_GAIN : slots.B_GAIN + 14, 1], np.arange(14))
    np.testing.assert_array_equal(table[slots.B_GB : slots.B_GB + 4, 0], [1, 2, 3, 4])
    assert table[slots.B_CASCADE, 0] == 1.0 and table.sum() == np.arange(14).sum() + 10 + 1


def test_an_unknown_slot_is_refused():
    with pytest.raises(KeyError, match="no slot named 'gian'"):
        slots.BANK.span("gian")


def _millsim_imports(path: Path) -> set[Path]:
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("millsim"):
            found.add(ROOT / (node.module.replace(".", "/") + ".py"))
    return found


def test_the_cache_key_covers_every_source_of_the_compiled_code():
    sources = set(jit.KERNEL_SOURCES)
    for path in jit.KERNEL_SOURCES:
        assert _millsim_imports(path) <= sources, path
    assert isinstance(kernel.advance._cache, jit._KernelCache)  # compiled(), not a plain njit(cache=True)


def test_a_changed_source_changes_the_cache_key(monkeypatch):
    cache = kernel.advance._cache
    codegen = kernel.advance.targetctx.codegen()
    before = cache._index_key((), codegen)
    monkeypatch.setattr(jit, "SOURCES_HASH", "another source")
    assert cache._index_key((), codegen) != before
    assert before[-1] == jit._sources_hash()
