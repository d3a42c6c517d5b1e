"""Process-level performance settings: the allocator, and BLAS threads inside the solvers.

Allocator: keep large numpy temporaries on the heap.

The vectorised solvers create many short-lived arrays of a few megabytes. With glibc's
default dynamic thresholds such blocks are served by ``mmap`` and returned with ``munmap``,
so every new temporary pays first-touch page faults; on the bundle adjustment this costs a
factor of 2-5 in wall time. Raising ``M_MMAP_THRESHOLD`` and ``M_TRIM_THRESHOLD`` lets the
allocator reuse freed memory instead. The only cost is that freed memory is returned to the
operating system later (at exit, or when the heap top is free).

Importing planecal does not change the host process: the setting is an explicit call,
:func:`tune_allocator` (``planecal.tune_allocator()``), which the ``planecal`` command makes
for its own process (:mod:`planecal.cli`). It applies on Linux with glibc only, once per
process, and the environment variable ``PLANECAL_NO_MALLOC_TUNING=1`` turns it off.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import os
import sys

__all__ = ["tune_allocator", "blas_threads", "find_blas", "single_threaded_blas"]

_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3
_done = False


def tune_allocator(mmap_threshold: int = 32 * 1024 * 1024) -> bool:
    """Raise glibc's mmap and trim thresholds for this process (see the module docstring).

    A process-wide setting, so a library does not make it on import: call it once from a
    program that runs large calibrations (the ``planecal`` command does). Blocks below
    ``mmap_threshold`` bytes come from the heap, and the heap is trimmed only when twice that
    is free at its top.

    Parameters
    ----------
    mmap_threshold
        Bytes (default 32 MiB).

    Returns
    -------
    bool
        True if applied now or earlier in this process; False on another platform or C
        library, or with ``PLANECAL_NO_MALLOC_TUNING`` set.
    """
    global _done
    if _done:
        return True
    if not sys.platform.startswith("linux") or os.environ.get("PLANECAL_NO_MALLOC_TUNING"):
        return False
    try:
        mallopt = _libc().mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    ok = bool(mallopt(_M_MMAP_THRESHOLD, int(mmap_threshold))) and bool(
        mallopt(_M_TRIM_THRESHOLD, int(2 * mmap_threshold))
    )
    _done = ok
    return ok


def _libc() -> ctypes.CDLL:
    """The C library: glibc by its name, else what ``ctypes.util.find_library`` finds (it runs
    ``ldconfig -p``: ~3 ms of every start of the command, so only when the name is not there)."""
    try:
        return ctypes.CDLL("libc.so.6")
    except OSError:
        from ctypes.util import find_library

        return ctypes.CDLL(find_library("c") or "libc.so.6")


# ----------------------------------------------------------------------------- BLAS threads
_controller = None
_controller_scipy = False


def _blas_controller():
    """A threadpoolctl controller of the BLAS libraries loaded now (cached).

    scipy brings its own OpenBLAS; it is controlled once ``scipy.linalg`` is loaded (the
    controller is rebuilt then). scipy is not imported here: the single-camera solvers do not
    need it, and importing it would cost ~0.15 s of every command's start-up.
    """
    global _controller, _controller_scipy
    scipy_loaded = "scipy.linalg" in sys.modules
    if _controller is None or (_controller and scipy_loaded != _controller_scipy):
        try:
            from threadpoolctl import ThreadpoolController
        except ImportError:  # optional at run time: without it BLAS keeps its own setting
            _controller = False
        else:
            _controller = ThreadpoolController()
            _controller_scipy = scipy_loaded
    return _controller


def find_blas() -> None:
    """Find the BLAS libraries loaded now, for :func:`blas_threads` (threadpoolctl looks at every
    loaded library: ~5 ms with OpenCV's); e.g. in a thread while other work runs."""
    _blas_controller()


@contextlib.contextmanager
def blas_threads(n: int | None = None):
    """Limit the BLAS thread pools (numpy's and scipy's OpenBLAS) to ``n`` threads in a block.

    planecal's linear algebra is many small dense problems (6x6 blocks, Schur complements of
    at most a few hundred unknowns) and its own linearisation already runs on a thread pool;
    a multi-threaded BLAS on top is oversubscribed and, measured on a 2-core machine, makes
    small triangular and Cholesky solves 100-1000 times slower. ``n`` defaults to 1, or to the
    environment variable ``PLANECAL_BLAS_THREADS``. The previous setting is restored on exit,
    so the user's own numpy code is not affected.
    """
    if n is None:
        try:
            n = max(1, int(os.environ.get("PLANECAL_BLAS_THREADS", "1")))
        except ValueError:
            n = 1
    ctl = _blas_controller()
    if not ctl:
        yield
        return
    with ctl.limit(limits=n, user_api="blas"):
        yield


def single_threaded_blas(fn):
    """Decorator: run ``fn`` inside :func:`blas_threads` (for the public solver entry points)."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with blas_threads():
            return fn(*args, **kwargs)

    return wrapper
