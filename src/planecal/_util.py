"""Small shared helpers: argument validation and atomic file output (lowest layer)."""

from __future__ import annotations

import contextlib
import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from ._errors import FileFormatError, InputError, OutputExistsError

__all__ = ["as_points", "check_finite", "atomic_path", "atomic_write_text", "write_json", "read_json", "json_default"]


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


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, *, force: bool = False, suffix: str = ".tmp"):
    """Yield a temporary path in the folder of ``path``; on success rename it to ``path``.

    A reader never sees a half-written file, and a failure (or an exception in the block)
    leaves no partial output. The file gets the permissions of the umask (not mkstemp's 0600).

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
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=parent)
    os.close(fd)
    try:
        yield tmp
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def atomic_write_text(path: str | os.PathLike, text: str, *, force: bool = False) -> Path:
    """Write ``text`` to ``path`` atomically (see :func:`atomic_path`)."""
    with atomic_path(path, force=force) as tmp:
        with open(tmp, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
    return Path(path)


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def write_json(path: str | os.PathLike, payload: dict, *, force: bool = False) -> Path:
    """Serialise ``payload`` as indented JSON and write it atomically (see atomic_write_text)."""
    text = json.dumps(payload, indent=1, default=json_default, allow_nan=False)
    return atomic_write_text(path, text + "\n", force=force)


def read_json(path: str | os.PathLike) -> dict:
    """Read a JSON object from a file; every failure is a :class:`FileFormatError` naming it.

    ``NaN``/``Infinity`` literals are read as NaN (so that validation can name them).
    """
    p = Path(path)
    if not p.is_file():
        raise FileFormatError(f"{p}: no such file")
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise FileFormatError(f"{p}: cannot be read as UTF-8 text ({exc})") from None
    try:
        d = json.loads(text, parse_constant=lambda c: math.nan)
    except json.JSONDecodeError as exc:
        raise FileFormatError(f"{p}: not valid JSON (line {exc.lineno}: {exc.msg})") from None
    if not isinstance(d, dict):
        raise FileFormatError(f"{p}: expected a JSON object at the top level")
    return d
