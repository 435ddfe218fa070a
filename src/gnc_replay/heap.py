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

glibc also raises its mmap threshold each time a large block it had mapped is freed (up
to 32 MiB), and the trim threshold with it (twice that). After a few replays, large
blocks then come from the allocating thread's arena, and a thread arena gives the free
top of its heap back only above the raised trim threshold (``malloc_trim`` returns only
the main arena's top), so the freed pages stay resident. :func:`pin_thresholds` fixes
both thresholds, which turns the raise off: a large block is mapped and, when freed,
unmapped. Every entry point that starts rclpy calls it (through
:func:`gnc_replay.rosenv.configure`), unless the user set glibc's own thresholds
(``MALLOC_MMAP_THRESHOLD_``, ``MALLOC_TRIM_THRESHOLD_``, or ``GLIBC_TUNABLES``).

Off glibc all three are harmless no-ops (``release`` and ``pin_thresholds`` return False,
``in_use_bytes`` None).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import gc
import os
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


#: ``mallopt`` parameters (glibc's malloc.h)
M_TRIM_THRESHOLD = -1
M_MMAP_THRESHOLD = -3
#: Blocks of this size or more are mapped on their own, bytes (glibc's default is 128 KiB,
#: raised at run time; 256 KiB measured as fast as the default on the graph benchmark)
MMAP_THRESHOLD = 256 * 1024
#: Free memory at a heap's top beyond this is given back on free, bytes
TRIM_THRESHOLD = 512 * 1024


def pin_thresholds(
    mmap_threshold: int = MMAP_THRESHOLD, trim_threshold: int = TRIM_THRESHOLD
) -> bool:
    """Fix glibc's mmap and trim thresholds for the rest of the process.

    Args:
        mmap_threshold: blocks of at least this size get a mapping of their own, bytes.
        trim_threshold: free top memory beyond this is returned on free, bytes.

    Returns:
        True when glibc took both settings; False off glibc or when the environment sets
        glibc's malloc thresholds (the user's choice wins).
    """
    mallopt = getattr(_libc(), "mallopt", None)
    if mallopt is None or _user_thresholds():
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mallopt.restype = ctypes.c_int
    return bool(mallopt(M_MMAP_THRESHOLD, mmap_threshold)) and bool(
        mallopt(M_TRIM_THRESHOLD, trim_threshold)
    )


def _user_thresholds() -> bool:
    """Whether the environment sets glibc's mmap or trim threshold."""
    env = os.environ
    tunables = env.get("GLIBC_TUNABLES", "")
    return (
        "MALLOC_MMAP_THRESHOLD_" in env
        or "MALLOC_TRIM_THRESHOLD_" in env
        or "malloc.mmap_threshold" in tunables
        or "malloc.trim_threshold" in tunables
    )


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
