"""The physics mission's heap trimmer (`sunsync.heap.heap_trimmer`) hands
freed C heap back to the OS: blocks freed in the middle of the heap stay resident
until it runs (glibc keeps them in its arena), and leave with it."""

from __future__ import annotations

import sys

import psutil
import pytest

from sunsync.heap import heap_trimmer

BLOCK_B = 100_000  # below glibc's 128 KiB mmap threshold: served from the heap
BLOCKS = 400  # 40 MB, well above the process's RSS noise between two readings


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's malloc_trim")
def test_trim_returns_blocks_freed_in_the_middle_of_the_heap() -> None:
    trim = heap_trimmer()
    assert trim is not None
    proc = psutil.Process()
    trim()
    blocks = [b"x" * BLOCK_B for _ in range(BLOCKS)]  # written, hence resident
    keep = b"y" * BLOCK_B  # above them: glibc's own trim of the heap's top cannot reach them
    del blocks
    held_b = proc.memory_info().rss
    trim()
    freed_b = held_b - proc.memory_info().rss
    # at least half of the 40 MB (page rounding and other threads' allocations aside)
    assert freed_b >= BLOCKS * BLOCK_B / 2, f"trim released {freed_b / 2**20:.1f} MiB"
    assert len(keep) == BLOCK_B
