"""Give the C heap back between replays, and say how much of it is really in use.

A long-lived process that replays bag after bag (``gnc-replay run`` on many bags, the soak)
starts and stops a DDS participant and its threads per bag. glibc serves each thread from
an arena of its own and keeps the freed pages of those arenas mapped, so the resident set
wanders upwards with fragmentation even when nothing leaks. :func:`release` returns the
free pages (``malloc_trim``) once a replay has ended; :func:`in_use_bytes` reads what the
allocator actually holds for live objects (``mallinfo2``), the figure a leak would raise.

Python's own small-object allocator frees a 1 MiB arena only when the last object in it
dies. The interpreter's method cache (4096 slots) keeps the name string of each slot's
last lookup alive, and rosidl's message conversions make a new string per field lookup,
so after a replay thousands of such strings sit scattered through arenas the replay
otherwise emptied, holding them. :func:`release` empties that cache first.

Off glibc both are harmless no-ops (``release`` returns False, ``in_use_bytes`` None).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import gc
import sys
from functools import cache
from typing import Any


class _MallInfo2(ctypes.Structure):
    _fields_ = [
        (name, ctypes.c_size_t)
        for name in (
            "arena",
            "ordblks",
            "smblks",
            "hblks",
            "hblkhd",
            "usmblks",
            "fsmblks",
            "uordblks",
            "fordblks",
            "keepcost",
        )
    ]


@cache
def _libc() -> Any:
    name = ctypes.util.find_library("c")
    if name is None:
        return None
    try:
        return ctypes.CDLL(name)
    except OSError:
        return None


def release() -> bool:
    """Empty the method cache, collect Python garbage, then return the C heap's free
    pages to the system.

    Returns:
        True when glibc's ``malloc_trim`` ran (it reports whether pages were released,
        which this ignores: nothing to release is fine).
    """
    clear_type_cache = getattr(sys, "_clear_type_cache", None)  # CPython
    if clear_type_cache is not None:
        clear_type_cache()
    gc.collect()
    libc = _libc()
    trim = getattr(libc, "malloc_trim", None)
    if trim is None:
        return False
    trim.argtypes = [ctypes.c_size_t]
    trim.restype = ctypes.c_int
    trim(0)
    return True


def in_use_bytes() -> int | None:
    """Bytes the C allocator holds for live allocations, all arenas plus mmapped blocks.

    Returns:
        ``uordblks + hblkhd`` of glibc's ``mallinfo2``, or None without glibc 2.33+.
    """
    fn = getattr(_libc(), "mallinfo2", None)
    if fn is None:
        return None
    fn.argtypes = []
    fn.restype = _MallInfo2
    info = fn()
    return int(info.uordblks + info.hblkhd)
