"""The heap helpers: what the allocator holds, and giving free pages back."""

from __future__ import annotations

import platform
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
