"""Process-level performance setting: keep large numpy temporaries on the heap.

The vectorised solvers create many short-lived arrays of a few megabytes. With glibc's
default dynamic thresholds such blocks are served by ``mmap`` and returned with ``munmap``,
so every new temporary pays first-touch page faults; on the bundle adjustment this costs a
factor of 2-5 in wall time. Raising ``M_MMAP_THRESHOLD`` and ``M_TRIM_THRESHOLD`` lets the
allocator reuse freed memory instead. The only cost is that freed memory is returned to the
operating system later (at exit, or when the heap top is free).

It is applied once when planecal is imported, on Linux with glibc only, and can be turned
off by setting the environment variable ``PLANECAL_NO_MALLOC_TUNING=1`` before the import.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import sys

__all__ = ["tune_allocator"]

_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3
_done = False


def tune_allocator(mmap_threshold: int = 32 * 1024 * 1024) -> bool:
    """Raise glibc's mmap/trim thresholds (see the module docstring). Returns True if applied."""
    global _done
    if _done:
        return True
    if not sys.platform.startswith("linux") or os.environ.get("PLANECAL_NO_MALLOC_TUNING"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    ok = bool(mallopt(_M_MMAP_THRESHOLD, int(mmap_threshold))) and bool(
        mallopt(_M_TRIM_THRESHOLD, int(2 * mmap_threshold))
    )
    _done = ok
    return ok
