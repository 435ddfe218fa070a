"""The heap helpers: what the allocator holds, and giving free pages back."""

from __future__ import annotations

import os
import platform
import subprocess
import sys

import pytest

from gnc_replay import heap

glibc = pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="glibc only")


@glibc
def test_in_use_follows_a_live_allocation() -> None:
    before = heap.in_use_bytes()
    assert before is not None
    block = bytearray(64 * 1024 * 1024)
    during = heap.in_use_bytes()
    del block
    after = heap.in_use_bytes()
    assert during is not None and after is not None
    assert during - before >= 64 * 1024 * 1024
    assert during - after >= 64 * 1024 * 1024


@glibc
def test_release_trims_and_keeps_live_data() -> None:
    keep = [bytes([k % 251]) * 200 for k in range(20_000)]
    churn = [bytearray(300) for _ in range(200_000)]
    del churn
    assert heap.release() is True
    assert all(b == bytes([k % 251]) * 200 for k, b in enumerate(keep))


def test_release_lets_go_of_names_the_method_cache_holds() -> None:
    class Probe:
        pass

    name = "".join(("gnc_replay_probe_", str(id(Probe))))  # a fresh, non-interned string
    before = sys.getrefcount(name)
    assert getattr(Probe(), name, None) is None  # the type lookup caches the name
    held = sys.getrefcount(name)
    if held == before:
        pytest.skip("this interpreter's method cache does not keep the names it looks up")
    heap.release()
    assert held == before + 1
    assert sys.getrefcount(name) == before


_REMAPPED = """
import ctypes, sys
from gnc_replay import heap

if sys.argv[1] == "pinned":
    assert heap.pin_thresholds()
elif sys.argv[1] == "user":
    assert not heap.pin_thresholds()
elif sys.argv[1] == "rosenv":
    from gnc_replay import rosenv

    rosenv.configure()
libc = heap._libc()
libc.malloc.restype = ctypes.c_void_p
libc.malloc.argtypes = [ctypes.c_size_t]
libc.free.argtypes = [ctypes.c_void_p]
libc.mallinfo2.restype = heap._MallInfo2
size = 4 * 1024 * 1024
libc.free(libc.malloc(size))  # mapped (above 128 KiB); freeing it raises the threshold
before = libc.mallinfo2().hblks
block = libc.malloc(size)
print(libc.mallinfo2().hblks - before)
libc.free(block)
"""


_USER_THRESHOLD = {"MALLOC_MMAP_THRESHOLD_": str(16 * 1024 * 1024)}


@glibc
@pytest.mark.parametrize(
    ("mode", "mapped", "user_env"),
    [("pinned", 1, {}), ("rosenv", 1, {}), ("default", 0, {}), ("user", 0, _USER_THRESHOLD)],
)
def test_pinned_thresholds_keep_large_blocks_out_of_the_heaps(
    mode: str, mapped: int, user_env: dict[str, str]
) -> None:
    """A large block freed raises glibc's threshold, so the next one comes from a heap and
    its pages stay resident when freed; pinned, every large block has its own mapping. A
    threshold the user gave glibc (here 16 MiB) is left alone."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(("MALLOC_", "GLIBC_TUNABLES"))}
    done = subprocess.run(
        [sys.executable, "-c", _REMAPPED, mode],
        env={**env, **user_env},
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    )
    assert int(done.stdout) == mapped
