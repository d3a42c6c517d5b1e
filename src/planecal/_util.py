"""Small shared helpers: argument validation and atomic file output (lowest layer)."""

from __future__ import annotations

import contextlib
import itertools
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

    Only real numbers are accepted (see :func:`as_real_array`: no booleans, strings or other
    objects, which numpy would silently turn into numbers); the message gives the expected and
    the actual shape, or the offending value and its index, and names the argument.
    """
    arr = as_real_array(a, name, f"a numeric array of shape (N, {dim})")
    if arr.ndim != 2 or arr.shape[1] != dim:
        raise InputError(f"{name}: expected shape (N, {dim}), got {arr.shape}")
    if arr.shape[0] < min_count:
        raise InputError(f"{name}: expected at least {min_count} points, got {arr.shape[0]}")
    check_finite(arr, name)
    return arr


_NOT_NUMBERS = {"b": "booleans", "U": "strings", "S": "byte strings", "c": "complex numbers",
                "M": "dates", "m": "time differences", "V": "records"}


def _is_real(x: Any) -> bool:
    return isinstance(x, int | float | np.integer | np.floating) and not isinstance(x, bool | np.bool_)


def as_real_array(a: Any, name: str, expected: str = "a numeric array") -> np.ndarray:
    """``a`` as a float64 array, accepting real numbers only, or raise :class:`InputError`.

    ``np.asarray(..., dtype=float)`` turns ``True`` into 1, ``"3.5"`` into 3.5 and a JSON
    ``[true, false]`` into a point: a coordinate that is a boolean, a string, ``null`` or an
    object is refused here, naming the value and its index. An ndarray is checked by its dtype
    (no cost); a nested list by the types of its items (C-level ``map``; only an invalid input
    is searched for the index of its first bad item).
    """
    if isinstance(a, np.ndarray) and a.dtype.kind in "iuf":
        return a.astype(np.float64, copy=False)
    if isinstance(a, np.ndarray) and a.dtype.kind in _NOT_NUMBERS:
        raise InputError(f"{name}: expected {expected}, got an array of {_NOT_NUMBERS[a.dtype.kind]}")
    if isinstance(a, list | tuple):
        try:
            items = list(itertools.chain.from_iterable(a))
        except TypeError:  # a flat sequence (or a mix of numbers and sequences)
            items = list(a)
        types = set(map(type, items))
        ok_types = int | float | np.integer | np.floating | list | tuple | np.ndarray
        if any(issubclass(t, bool | np.bool_) or not issubclass(t, ok_types) for t in types) or (
                np.ndarray in types and _has_non_real_array(items)):
            idx, value = _first_non_real(a)
            what = "a boolean" if isinstance(value, bool | np.bool_) else "a string" if isinstance(value, str) else \
                "null" if value is None else f"a {type(value).__name__}"
            raise InputError(f"{name}: expected {expected}, got {value!r} ({what}) at index {idx}",
                             hint="coordinates must be JSON numbers (not true/false, strings or null)")
    try:
        arr = np.asarray(a)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name}: expected {expected}: {exc}") from None
    if arr.dtype.kind in "iuf":
        return arr.astype(np.float64, copy=False)
    if arr.dtype.kind == "O":
        try:
            idx, value = _first_non_real(a)
        except TypeError:
            raise InputError(f"{name}: expected {expected} (rows of equal length)") from None
        raise InputError(f"{name}: expected {expected}, got {value!r} at index {idx}")
    raise InputError(f"{name}: expected {expected}, got {_NOT_NUMBERS.get(arr.dtype.kind, arr.dtype.name)}")


def _has_non_real_array(items) -> bool:
    return any(isinstance(x, np.ndarray) and x.dtype.kind not in "iuf" for x in items)


def _first_non_real(a: Any, prefix: tuple = ()) -> tuple[tuple, Any]:
    """Index and value of the first item of a nested sequence that is not a real number
    (error path only); raises TypeError if every item is a number (ragged nesting)."""
    for i, x in enumerate(a):
        if isinstance(x, list | tuple | np.ndarray) and not isinstance(x, str):
            try:
                return _first_non_real(x, prefix + (i,))
            except TypeError:
                continue
        if not _is_real(x):
            return prefix + (i,), x
    raise TypeError("all items are numbers")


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
