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


def opencv_fisheye_observations(side: str = "left"):
    """The corners of OpenCV's fisheye test set (``data/opencv_fisheye_chessboard``: ``left.xml`` or
    ``right.xml`` with ``object.xml``, 34 views, 1280 x 800) as planecal Observations (board in mm)."""
    import cv2

    from planecal import Observations

    def read(name, key, width):
        fs = cv2.FileStorage(str(DATA / "opencv_fisheye_chessboard" / name), cv2.FILE_STORAGE_READ)
        n = fs.getNode(key)
        return np.array([n.at(i).real() for i in range(n.size())]).reshape(-1, width)

    obj = [read("object.xml", f"image_{i}", 3) * 1000.0 for i in range(34)]
    img = [read(f"{side}.xml", f"image_{i}", 2) for i in range(34)]
    return Observations.from_arrays(obj, img, image_size=(1280, 800), units="mm")


def run_cli(*args, cwd=None):
    """Run the real command ``python -m planecal ARGS``; returns (exit code, stdout, stderr)."""
    import subprocess
    import sys

    p = subprocess.run([sys.executable, "-m", "planecal", *map(str, args)], capture_output=True, text=True, cwd=cwd)
    return p.returncode, p.stdout, p.stderr


def no_traceback(err: str) -> None:
    """Bad input must give a message, never a Python traceback."""
    assert "Traceback" not in err, err


def confirm_equal(x, ref, *, atol=0.0, rtol=0.0, what=""):
    """Assert ``|x - ref| <= atol + rtol |ref|`` elementwise, with a message naming ``what``.

    A NaN equals only a NaN at the same place, an infinity only the same infinity (a NaN where
    ``ref`` is a number passed before: ``NaN > tol`` is False)."""
    x = np.asarray(x, dtype=np.float64)
    ref = np.asarray(ref, dtype=np.float64)
    x, ref = np.broadcast_arrays(x, ref)
    with np.errstate(invalid="ignore"):
        err = np.abs(x - ref)
    tol = atol + rtol * np.abs(np.where(np.isfinite(ref), ref, 0.0))
    same = (x == ref) | (np.isnan(x) & np.isnan(ref))
    bad = ~same & ~(err <= tol)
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
