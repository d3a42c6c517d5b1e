"""Small shared helpers: argument validation and atomic file output (lowest layer)."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from ._errors import InputError, OutputExistsError

__all__ = ["as_points", "check_finite", "atomic_write_text", "write_json", "json_default"]


def as_points(a: Any, dim: int, name: str, *, min_count: int = 0) -> np.ndarray:
    """Return ``a`` as a float64 array of shape (N, dim), or raise :class:`InputError`.

    The message gives the expected and the actual shape, and names the argument.
    """
    try:
        arr = np.asarray(a, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name}: expected a numeric array of shape (N, {dim}): {exc}") from None
    if arr.ndim != 2 or arr.shape[1] != dim:
        raise InputError(f"{name}: expected shape (N, {dim}), got {arr.shape}")
    if arr.shape[0] < min_count:
        raise InputError(f"{name}: expected at least {min_count} points, got {arr.shape[0]}")
    check_finite(arr, name)
    return arr


def check_finite(arr: np.ndarray, name: str) -> None:
    """Raise :class:`InputError` naming the first non-finite entry of ``arr``."""
    bad = ~np.isfinite(arr)
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        raise InputError(
            f"{name}: non-finite value ({arr[idx]}) at index {idx}",
            hint="remove or re-measure that point; NaN and Inf are not accepted",
        )


def json_default(obj: Any) -> Any:
    """``json.dump`` hook turning numpy scalars and arrays into plain Python values."""
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.integer | np.bool_):
        return obj.item()
    if isinstance(obj, np.floating):
        return float(obj)
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"cannot serialise {type(obj).__name__}")


def atomic_write_text(path: str | os.PathLike, text: str, *, force: bool = False) -> Path:
    """Write ``text`` to ``path`` atomically (temporary file in the same folder + rename).

    A reader never sees a half-written file, and a failure leaves no partial output.

    Raises
    ------
    OutputExistsError
        If ``path`` exists and ``force`` is false.
    """
    path = Path(path)
    if path.exists() and not force:
        raise OutputExistsError(f"output file {path} exists", hint="pass --force to overwrite it")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise InputError(f"output folder {parent} does not exist")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600 files; give the usual permissions
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return path


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def write_json(path: str | os.PathLike, payload: dict, *, force: bool = False) -> Path:
    """Serialise ``payload`` as indented JSON and write it atomically (see atomic_write_text)."""
    text = json.dumps(payload, indent=1, default=json_default, allow_nan=False)
    return atomic_write_text(path, text + "\n", force=force)
