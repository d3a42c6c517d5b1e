"""planecal._perf: the allocator is left alone on import and tuned by an explicit call; the BLAS
thread limit is scoped to a block."""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import subprocess
import sys

import pytest

# in a fresh interpreter: the number of mmap-ed malloc blocks (glibc's mallinfo2().hblks) that
# an 8 MB allocation adds, before and after the step named by argv[1]
_PROBE = r"""
import ctypes, ctypes.util, sys
class MI(ctypes.Structure):
    _fields_ = [(n, ctypes.c_size_t) for n in
                ("arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks", "uordblks",
                 "fordblks", "keepcost")]
libc = ctypes.CDLL(ctypes.util.find_library("c"))
libc.mallinfo2.restype = MI
def mmapped_by_8mb():
    before = libc.mallinfo2().hblks
    buf = ctypes.create_string_buffer(8_000_000)
    n = libc.mallinfo2().hblks - before
    del buf
    return n
import planecal
step = sys.argv[1]
if step == "cli":
    import planecal.cli
elif step == "call":
    print(planecal.tune_allocator())
print(mmapped_by_8mb())
"""


def _has_mallinfo2() -> bool:
    if not sys.platform.startswith("linux"):
        return False
    try:
        return hasattr(ctypes.CDLL(ctypes.util.find_library("c")), "mallinfo2")
    except OSError:
        return False


def _probe(step: str, env: dict | None = None) -> list[str]:
    out = subprocess.run([sys.executable, "-c", _PROBE, step], capture_output=True, text=True, check=True,
                         env={**os.environ, **(env or {})})
    return out.stdout.split()


@pytest.mark.skipif(not _has_mallinfo2(), reason="needs glibc >= 2.33 (mallinfo2)")
def test_import_leaves_the_allocator_alone_and_the_call_and_the_cli_tune_it():
    assert _probe("import") == ["1"]  # glibc's default: an 8 MB block is mmap-ed
    assert _probe("call") == ["True", "0"]  # served from the heap
    assert _probe("cli") == ["0"]  # the command line tunes its own process
    assert _probe("call", {"PLANECAL_NO_MALLOC_TUNING": "1"}) == ["False", "1"]


@pytest.mark.skipif(not _has_mallinfo2(), reason="needs glibc (libc.so.6)")
def test_the_cli_tunes_the_allocator_without_running_ldconfig():
    """glibc is found by its name: ctypes.util.find_library would run ldconfig -p at every start."""
    code = "import sys, planecal.cli, planecal._perf as p; print(p._done, 'ctypes.util' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["True", "False"]


def test_tune_allocator_respects_the_opt_out(monkeypatch):
    import planecal._perf as perf

    monkeypatch.setattr(perf, "_done", False)
    monkeypatch.setenv("PLANECAL_NO_MALLOC_TUNING", "1")
    assert perf.tune_allocator() is False
    assert perf._done is False


def test_blas_threads_limits_inside_the_block_and_restores_after():
    threadpoolctl = pytest.importorskip("threadpoolctl")
    import numpy as np  # noqa: F401  (loads numpy's BLAS)

    from planecal._perf import blas_threads

    def blas_limits():
        return sorted(p["num_threads"] for p in threadpoolctl.threadpool_info() if p["user_api"] == "blas")

    if not blas_limits():
        pytest.skip("no BLAS library seen by threadpoolctl")
    with threadpoolctl.threadpool_limits(limits=2, user_api="blas"):
        before = blas_limits()
        with blas_threads(1):
            assert set(blas_limits()) == {1}
        assert blas_limits() == before
