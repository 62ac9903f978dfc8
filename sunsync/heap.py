"""Handing freed native heap back to the OS, for long runs of native libraries."""

from __future__ import annotations

import ctypes
import sys
from collections.abc import Callable


def heap_trimmer() -> Callable[[], int] | None:
    """glibc's `malloc_trim(0)`, which returns the free pages of every malloc arena to
    the OS; None where the C library has none (macOS, musl).

    Why (issue 8: peak memory at most 3 GiB): the native libraries in the loop
    (open3d's ray-casting scene of the tiles, about 140 MiB, rebuilt at every tile
    change; pybullet's heightfields; the stereo matcher's and the maps' arrays)
    allocate and free large blocks from several threads, and glibc keeps what they
    free in its arenas, so that the resident size stays at its high-water mark.
    Measured after 15 and 60 min of devon-2001: the garbage collector finds nothing to
    collect, Python's own allocations grow by about 1 MiB per 2 min, iSAM2 holds
    0.6 MiB for 1117 keyframes, and one `malloc_trim` frees 180-190 MiB of 1.6 GiB."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        trim = ctypes.CDLL(None).malloc_trim  # the C library this process runs on
    except (OSError, AttributeError):
        return None
    trim.argtypes = [ctypes.c_size_t]
    trim.restype = ctypes.c_int
    return lambda: int(trim(0))
