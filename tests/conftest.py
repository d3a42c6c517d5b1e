"""Shared fixtures and the comparison helper of the test suite."""

from __future__ import annotations

import os
from pathlib import Path

# Small dense solves inside the optimiser get much slower with multi-threaded BLAS on a loaded
# machine (oversubscription); the tests measure correctness, so pin BLAS to one thread.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np
import pytest

DATA = Path(os.environ.get("PLANECAL_TEST_DATA", Path(__file__).resolve().parent.parent / "data"))


def confirm_equal(x, ref, *, atol=0.0, rtol=0.0, what=""):
    """Assert ``|x - ref| <= atol + rtol |ref|`` elementwise, with a message naming ``what``."""
    x = np.asarray(x, dtype=np.float64)
    ref = np.asarray(ref, dtype=np.float64)
    x, ref = np.broadcast_arrays(x, ref)
    err = np.abs(x - ref)
    tol = atol + rtol * np.abs(ref)
    bad = err > tol
    if np.any(bad):
        i = np.unravel_index(np.argmax(err - tol), err.shape) if err.ndim else ()
        raise AssertionError(
            f"{what}: |{x[i] if err.ndim else x} - {ref[i] if err.ndim else ref}| = "
            f"{err[i] if err.ndim else err:.3g} > {tol[i] if err.ndim else tol:.3g} "
            f"({int(bad.sum())} of {bad.size} entries)"
        )


@pytest.fixture
def rng():
    return np.random.default_rng(20261212)
