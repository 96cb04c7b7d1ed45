"""The design cache: a design is a pure function of its inputs and of the code, so it is kept by content hash.

A key hashes the design's inputs (names, options, matrices) together with the code that designs: every
module of this package (a designer may use any of them) and the versions of the numerical packages, so the
cache never serves a design the current code would not produce. Designs are kept in memory and as JSON
under ``MILLSIM_CACHE_DIR`` (default ``~/.cache/millsim``), which processes share.
"""

import hashlib
import json
import os
from collections.abc import Callable
from importlib import metadata
from pathlib import Path
from typing import TypeVar

import numpy as np

# what a design is computed with besides its inputs
_DESIGN_PACKAGES = ("numpy", "scipy", "numba", "cvxpy", "clarabel")

T = TypeVar("T")


def _design_code_hash() -> str:
    """Hash of the modules of this package and the versions of the numerical packages."""
    h = hashlib.sha256()
    for module in sorted(Path(__file__).resolve().parent.glob("*.py")):
        h.update(module.name.encode() + b"\0" + module.read_bytes())
    for package in _DESIGN_PACKAGES:
        h.update(f"{package}={_version(package)};".encode())
    return h.hexdigest()


def _version(package: str) -> str:
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return "absent"


_CODE_HASH = _design_code_hash()
_MEMORY: dict[str, object] = {}


def content_key(text: str, arrays=()) -> str:
    """Key of a design from a text naming its inputs and the matrices it is computed from (rounded to 1e-12,
    so that the last bits of a linearisation do not miss the cache)."""
    h = hashlib.sha256()
    h.update(f"{_CODE_HASH}|{text}".encode())
    for arr in arrays:
        h.update(np.ascontiguousarray(np.round(arr, 12)).tobytes())
    return h.hexdigest()


def cached(
    kind: str, key: str, compute: Callable[[], T], encode: Callable[[T], dict], decode: Callable[[dict], T]
) -> T:
    """The design under ``key``: from memory, else from disk (``decode``), else ``compute()`` it and store it
    (``encode``); the same object for the same key within a process."""
    hit = _MEMORY.get(key)
    if hit is None:
        hit = _decoded(_load_disk(kind, key), decode)
    if hit is None:
        hit = compute()
        _store_disk(kind, key, encode(hit))
    _MEMORY[key] = hit
    return hit  # type: ignore[return-value]


def remembered(key: str, compute: Callable[[], T]) -> T:
    """``compute()``, kept in this process's memory only under ``key``: for what a design is made from, cheap
    enough to make again in another process but asked for many times in one (a looper segment's linear model)."""
    hit = _MEMORY.get(key)
    if hit is None:
        hit = _MEMORY[key] = compute()
    return hit  # type: ignore[return-value]


def forget_in_memory() -> None:
    """Drop the designs (and what ``remembered`` keeps) this process holds; the disk cache stays: for a benchmark
    that times designing afresh in one process, with ``MILLSIM_CACHE_DIR`` pointed at an empty folder."""
    _MEMORY.clear()


def _decoded(doc: dict | None, decode: Callable[[dict], T]) -> T | None:
    """``decode(doc)``, or None for a missing document or one written in a layout this code does not read."""
    if doc is None:
        return None
    try:
        return decode(doc)
    except (KeyError, TypeError, ValueError):
        return None


def _cache_dir() -> Path:
    return Path(os.environ.get("MILLSIM_CACHE_DIR", Path.home() / ".cache" / "millsim"))


def _load_disk(kind: str, key: str) -> dict | None:
    try:
        return json.loads((_cache_dir() / f"{kind}-{key}.json").read_text())
    except (OSError, ValueError):
        return None


def _store_disk(kind: str, key: str, doc: dict) -> None:
    directory = _cache_dir()
    try:
        directory.mkdir(parents=True, exist_ok=True)
        tmp = directory / f".{kind}-{key}.{os.getpid()}.tmp"
        tmp.write_text(json.dumps(doc))
        tmp.replace(directory / f"{kind}-{key}.json")
    except OSError:
        pass  # the cache is an optimisation: a read-only home must not stop a design
