"""Small shared helpers: argument validation and atomic file output (lowest layer)."""

from __future__ import annotations

import contextlib
import itertools
import json
import math
import os
import re
import stat
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from ._errors import FileFormatError, InputError, OutputError, OutputExistsError

__all__ = [
    "as_points",
    "as_coords",
    "as_real_array",
    "check_real",
    "check_path",
    "is_real",
    "check_finite",
    "check_bool",
    "check_int",
    "check_output_path",
    "atomic_path",
    "atomic_write_text",
    "write_json",
    "read_json",
    "json_default",
]


def as_points(a: Any, dim: int, name: str, *, min_count: int = 0, copy: bool = False) -> np.ndarray:
    """Return ``a`` as a float64 array of shape (N, dim), or raise :class:`InputError`.

    Only real numbers are accepted (see :func:`as_real_array`: no booleans, strings or other
    objects, which numpy would silently turn into numbers); the message gives the expected and
    the actual shape, or the offending value and its index, and names the argument. With
    ``copy`` the result never shares memory with ``a`` (validated data the caller cannot edit).
    """
    arr = as_real_array(a, name, f"a numeric array of shape (N, {dim})", copy=copy)
    if arr.ndim != 2 or arr.shape[1] != dim:
        raise InputError(f"{name}: expected shape (N, {dim}), got {arr.shape}")
    if arr.shape[0] < min_count:
        raise InputError(f"{name}: expected at least {min_count} points, got {arr.shape[0]}")
    check_finite(arr, name)
    return arr


def as_coords(a: Any, dim: int, name: str) -> np.ndarray:
    """``a`` as a float64 array of shape ``(..., dim)`` (points, pixels), or raise :class:`InputError`.

    The API's projection functions take any leading shape; the last axis must hold the ``dim``
    coordinates (a transposed ``(2, N)`` array of pixels is refused, not read as 2 pixels). Only
    real numbers are accepted (:func:`as_real_array`); non-finite values are kept (they project to
    NaN). No copy is made of a float64 array.
    """
    arr = as_real_array(a, name, f"a numeric array of shape (..., {dim})")
    if arr.ndim == 0 or arr.shape[-1] != dim:
        raise InputError(f"{name} must have shape (..., {dim}), got {arr.shape}",
                         hint=f"put the {dim} coordinates of each point on the last axis (transpose a "
                         f"({dim}, N) array)")
    return arr


#: Largest accepted image width or height (pixels): beyond any sensor, and small enough that pixel
#: arithmetic (and an image of that side) stays far from overflow. Observations and cameras use it.
MAX_IMAGE_SIDE = 1 << 20

_NOT_NUMBERS = {"b": "booleans", "U": "strings", "S": "byte strings", "c": "complex numbers",
                "M": "dates", "m": "time differences", "V": "records"}


def is_real(x: Any) -> bool:
    """True for a Python or numpy real number (int or float; not a bool, complex or string)."""
    return isinstance(x, int | float | np.integer | np.floating) and not isinstance(x, bool | np.bool_)


def as_real_array(a: Any, name: str, expected: str = "a numeric array", *, copy: bool = False) -> np.ndarray:
    """``a`` as a float64 array, accepting real numbers only, or raise :class:`InputError`.

    ``np.asarray(..., dtype=float)`` turns ``True`` into 1, ``"3.5"`` into 3.5 and a JSON
    ``[true, false]`` into a point: a coordinate that is a boolean, a string, ``null`` or an
    object is refused here, naming the value and its index. An ndarray is checked by its dtype
    (no cost); a nested list by the types of its items (C-level ``map``; only an invalid input
    is searched for the index of its first bad item). A float64 array is returned as it is
    unless ``copy`` (then the result never shares memory with ``a``).
    """
    if isinstance(a, np.ndarray) and a.dtype.kind in "iuf":
        return a.astype(np.float64, copy=copy)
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
                             hint="give real numbers (in a file: JSON numbers, not true/false, strings or null)")
    try:
        arr = np.asarray(a)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name}: expected {expected}: {exc}") from None
    if arr.dtype.kind in "iuf":  # (an object exporting its buffer, e.g. a memoryview, may share memory)
        return arr.astype(np.float64, copy=copy)
    if arr.dtype.kind == "O":
        if arr.ndim == 0:
            raise InputError(f"{name}: expected {expected}, got {a!r}")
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
        if not is_real(x):
            return prefix + (i,), x
    raise TypeError("all items are numbers")


def check_finite(arr: np.ndarray, name: str) -> None:
    """Raise :class:`InputError` naming the first non-finite entry of ``arr``."""
    bad = ~np.isfinite(arr)
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        v = arr[idx]
        kind = "NaN" if np.isnan(v) else "Infinity" if v > 0 else "-Infinity"
        raise InputError(
            f"{name}: non-finite value ({kind}) at index {idx}",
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


def json_kind(v: Any) -> str:
    """The JSON type of ``v`` in words, for messages ("an object", "a list", "a text", "a boolean",
    "null", "a number"; another Python type by its name)."""
    return {dict: "an object", list: "a list", str: "a text", bool: "a boolean", type(None): "null"}.get(
        type(v), "a number" if isinstance(v, int | float) and not isinstance(v, bool) else type(v).__name__)


def same_version(value: Any, expected: int) -> bool:
    """Whether a file's ``version`` field is the integer ``expected`` (``true`` is not version 1,
    though ``True == 1`` in Python; ``1.0`` is taken, as JSON does not tell it from ``1``)."""
    return not isinstance(value, bool) and isinstance(value, int | float) and value == expected


def check_bool(value: Any, name: str) -> bool:
    """``value`` as a bool, or :class:`InputError` if it is not one (``"no"`` and ``1`` are refused).

    Every public entry point runs its boolean options through this: a string such as ``"no"``
    is truthy in Python, and silently taking it as True (or 1 as True) is a wrong answer.
    """
    if isinstance(value, bool | np.bool_):
        return bool(value)
    raise InputError(f"{name} must be True or False, got {value!r}")


def check_int(value: Any, name: str, *, minimum: int | None = None) -> int:
    """``value`` as an int (a Python or numpy integer, not a bool, float or string), at least ``minimum``."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, int | np.integer):
        raise InputError(f"{name} must be an integer, got {value!r}")
    if minimum is not None and value < minimum:
        raise InputError(f"{name} must be at least {minimum}, got {value}")
    return int(value)


def check_real(value: Any, name: str, *, minimum: float | None = None, positive: bool = False,
               unit: str = "") -> float:
    """``value`` as a finite float, or :class:`InputError` naming ``name``.

    A Python or numpy real number only: a bool (``True`` is not 1 pixel), a string, a complex
    number, None, NaN and infinity are refused; ``minimum`` (inclusive) and ``positive`` (> 0)
    bound it. ``unit`` (e.g. ``"pixels"``) is named in the message.
    """
    what = f"a {'positive ' if positive else ''}number" + (f" ({unit})" if unit else "")
    if not is_real(value) or not math.isfinite(value):
        raise InputError(f"{name} must be {what}, got {value!r}")
    v = float(value)
    if positive and not v > 0:
        raise InputError(f"{name} must be {what}, got {value!r}")
    if minimum is not None and v < minimum:
        raise InputError(f"{name} must be at least {minimum:g}" + (f" {unit}" if unit else "") + f", got {value!r}")
    return v


def check_path(value: Any, name: str = "path") -> str | os.PathLike:
    """``value`` if it is a file path (a ``str`` or an ``os.PathLike``), else :class:`InputError`.

    ``os.fspath(None)`` raises a bare ``TypeError``; the API says which argument is wrong. (An
    empty path is the caller's to refuse: reading and writing say different things about it.)
    """
    if isinstance(value, str | os.PathLike) and isinstance(os.fspath(value), str):
        return value
    raise InputError(f"{name} must be a file path (a str or os.PathLike), got {value!r}")


# ----------------------------------------------------------------------------- output files
_KINDS = (
    (stat.S_ISCHR, "character device"),
    (stat.S_ISBLK, "block device"),
    (stat.S_ISFIFO, "FIFO (named pipe)"),
    (stat.S_ISSOCK, "socket"),
)


def check_output_path(path: str | os.PathLike, *, force: bool = False, probe: bool = True) -> Path:
    """Validate an output path and return the regular file that writing it replaces or creates.

    The rules (docs/bad_input.md, "Command line, options and output files"):

    * only a regular file is replaced (with ``force``), or a new one created;
    * a symbolic link is followed: its final target is written (the link is kept);
    * a folder, a device, a FIFO or a socket is never replaced, whatever ``force`` says;
    * the folder of the file must exist and (``probe``: tested by creating and removing a
      temporary file in it) take new files.

    Raises
    ------
    OutputError
        Empty path, a folder, a special file, a symlink loop, a missing or unwritable folder.
    OutputExistsError
        The file exists and ``force`` is false.
    """
    force = check_bool(force, "force")
    text = os.fspath(check_path(path))
    if text == "":
        raise OutputError("the output path is empty", hint="give the path of the file to write")
    if text.endswith(("/", os.sep)) and not os.path.isdir(text):
        raise OutputError(f"output {text} ends with '/': it names a folder, not a file",
                          hint="name the file to write, without the trailing '/'")
    real = Path(os.path.realpath(text)) if os.path.islink(text) else Path(text)
    try:
        st = os.stat(real)
    except (FileNotFoundError, NotADirectoryError):
        st = None
    except OSError as exc:  # ELOOP and the like
        if os.path.islink(real):
            raise OutputError(f"output {text} is a symbolic link that does not resolve ({exc.strerror})",
                              hint="fix or remove the link, or name another file") from None
        raise OutputError(f"cannot use output {text}: {exc.strerror or exc}") from None
    if st is None and os.path.islink(real):
        raise OutputError(f"output {text} is a symbolic link that does not resolve (a loop)",
                          hint="fix or remove the link, or name another file")
    if st is not None:
        if stat.S_ISDIR(st.st_mode):
            raise OutputError(f"output {text} is a folder",
                              hint=f"name a file inside it, e.g. {Path(text) / 'out.json'}")
        if not stat.S_ISREG(st.st_mode):
            kind = next((k for test, k in _KINDS if test(st.st_mode)), "special file")
            where = f" (the link points to {real})" if real != Path(text) else ""
            raise OutputError(
                f"output {text} is a {kind}{where}, not a regular file: planecal never replaces one",
                hint="name a regular file",
            )
        if not force:
            raise OutputExistsError(f"output file {text} exists", hint="pass force=True to overwrite it")
    parent = real.parent
    if not parent.exists():
        raise OutputError(f"output folder {parent} does not exist", hint="create it first, or name another folder")
    if not parent.is_dir():
        raise OutputError(f"output folder {parent} is not a folder")
    if probe:
        fd, tmp = _mkstemp(real, ".probe")
        os.close(fd)
        with contextlib.suppress(OSError):
            os.unlink(tmp)
    return real


def _mkstemp(real: Path, suffix: str) -> tuple[int, str]:
    """A new temporary file beside ``real`` (``OutputError`` if the folder takes no new files)."""
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{real.name}.", suffix=suffix, dir=real.parent)
    except OSError as exc:
        raise OutputError(f"cannot create files in the output folder {real.parent} ({exc.strerror or exc})",
                          hint="name a file in a folder you can write to") from None
    return fd, tmp


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, *, force: bool = False, suffix: str = ".tmp"):
    """Yield a temporary path in the folder of the file to write; on success rename it over that file.

    The file written is ``path`` itself, or the final target of a symbolic link (the link is
    kept, and the temporary file lives in the target's folder so that the rename is atomic);
    see :func:`check_output_path` for what is refused. A reader never sees a half-written file,
    and a failure (or an exception in the block) leaves no partial output. A new file gets the
    permissions of the umask (not mkstemp's 0600); a replaced file keeps its permissions.

    Raises
    ------
    OutputExistsError
        If the file exists and ``force`` is false.
    OutputError
        A path that :func:`check_output_path` refuses, or a write that fails (no space, ...).
    """
    real = check_output_path(path, force=force, probe=False)
    fd, tmp = _mkstemp(real, suffix)
    os.close(fd)
    try:
        yield tmp
        try:
            mode = stat.S_IMODE(os.stat(real).st_mode)
        except FileNotFoundError:
            mode = 0o666 & ~_umask()
        os.chmod(tmp, mode)
        # the path may have changed since the check: never rename over anything but a regular file
        with contextlib.suppress(FileNotFoundError):
            if not stat.S_ISREG(os.lstat(real).st_mode):
                check_output_path(real, force=True)
        os.replace(tmp, real)
    except OSError as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise OutputError(f"cannot write {os.fspath(path)}: {exc.strerror or exc}") from None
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


_NUMBER = (int, float, type(None), np.number, np.bool_)  # (bool is an int)
_SCALAR = (str, *_NUMBER)


def _one_line(obj) -> str:
    return json.dumps(obj, default=json_default, allow_nan=False)


def json_text(obj, indent: str = "", *, one_line_keys: tuple[str, ...] = ()) -> str:
    """``obj`` as JSON, indented one space per level, with the numbers kept together.

    A list of scalars is written on one line and a list of such lists with one item per line
    (a point ``[u, v]``, a row of a matrix); dictionaries and other lists one entry per line.
    The items of a list under a key of ``one_line_keys`` take one line each, whatever they hold
    (the views of an observations block embedded in a result). Each line is encoded by the C
    encoder of :mod:`json` (``json.dumps`` with ``indent`` runs the pure-Python one: 0.04 s against
    0.02 s for the observations of 100 views of 54 points); the text parses back to the same values. NaN and
    infinity are refused (``ValueError``), as ``allow_nan=False`` does; numpy values are converted
    (:func:`json_default`).
    """
    if isinstance(obj, np.ndarray):
        obj = obj.tolist()
    inner = indent + " "
    if isinstance(obj, dict):
        if not obj:
            return "{}"
        items = []
        for k, v in obj.items():
            if k in one_line_keys and isinstance(v, list | tuple) and v:
                text = "[\n" + ",\n".join(inner + " " + _one_line(x) for x in v) + "\n" + inner + "]"
            else:
                text = json_text(v, inner, one_line_keys=one_line_keys)
            items.append(f"{inner}{_one_line({k: 0})[1:-4]}: {text}")  # (a key as json spells it, or refuses it)
        return "{\n" + ",\n".join(items) + "\n" + indent + "}"
    if isinstance(obj, list | tuple):
        if not obj or all(isinstance(x, _SCALAR) for x in obj):
            return _one_line(obj)
        if all(isinstance(x, list | tuple) and all(isinstance(y, _NUMBER) for y in x) for x in obj):
            # numbers only (no text that could hold "], ["): one call of the encoder, then a line per item
            body = _one_line(obj)[1:-1].replace("], [", "],\n" + inner + "[")
            return "[\n" + inner + body + "\n" + indent + "]"
        if all(isinstance(x, list | tuple) and all(isinstance(y, _SCALAR) for y in x) for x in obj):
            return "[\n" + ",\n".join(inner + _one_line(x) for x in obj) + "\n" + indent + "]"
        return "[\n" + ",\n".join(inner + json_text(x, inner, one_line_keys=one_line_keys) for x in obj) + \
            "\n" + indent + "]"
    return _one_line(obj)


def write_json(path: str | os.PathLike, payload: dict, *, force: bool = False) -> Path:
    """Serialise ``payload`` as indented JSON (:func:`json_text`) and write it atomically (see
    :func:`atomic_write_text`)."""
    return atomic_write_text(path, json_text(payload) + "\n", force=force)


_JSON_CONSTANTS = {"NaN": math.nan, "Infinity": math.inf, "-Infinity": -math.inf}


def check_input_file(path: str | os.PathLike, example: str | None = None) -> Path:
    """``path`` as a :class:`~pathlib.Path` if it names a regular file (a symlink to one counts), else
    :class:`FileFormatError` saying what is there: nothing, a folder, or a FIFO, device or socket
    (never opened: reading a FIFO would block, and planecal reads some files twice, which a pipe
    such as ``<(cat camera.json)`` cannot give; "no such file" was said of all of them). A folder's
    hint names up to three of its ``.json`` files, or ``example`` (a name in it) if it has none."""
    p = Path(check_path(path))
    try:
        st = p.stat()
    except FileNotFoundError:
        raise FileFormatError(f"{p}: no such file") from None
    except OSError as exc:  # a symlink loop, a name too long, a folder on the way without permission
        raise FileFormatError(f"{p}: cannot be read ({exc.strerror or exc})") from None
    if stat.S_ISDIR(st.st_mode):
        json_files = sorted(q.name for q in p.glob("*.json"))[:3] or ([str(p / example)] if example else [])
        raise FileFormatError(f"{p} is a folder, not a file",
                              hint=f"name a file inside it{', e.g. ' + ', '.join(json_files) if json_files else ''}")
    if not stat.S_ISREG(st.st_mode):
        kind = next((k for test, k in _KINDS if test(st.st_mode)), "special file")
        raise FileFormatError(f"{p} is a {kind}, not a regular file: planecal reads its inputs from files",
                              hint="write the data to a file first and give that file")
    return p


#: the first characters of a JSON document
_JSON_STARTS = frozenset('{["-0123456789tfnNI')
_TOML_TABLE = re.compile(r"\[\[?[A-Za-z_][\w.-]*\]")  # (a TOML table begins with "[" too)
_JSON_HINT = "give the file planecal wrote (an observations file, a result, an intrinsics file ...)"


#: what each planecal file format holds, for the messages that name a file of the wrong kind
FILE_KINDS = {
    "planecal-camera": "a camera calibration result",
    "planecal-rig": "a rig calibration result",
    "planecal-twoplane": "a two-plane camera model",
    "planecal-radial-correction": "a radial correction",
    "planecal-intrinsics": "an intrinsics file",
    "planecal-observations": "an observations file of one camera",
    "planecal-rig-observations": "a rig observations file",
    "planecal-image-points": "an image points file",
    "planecal-points3d": "a 3-D points file",
}


def wrong_format(path: str | os.PathLike, got: Any, expected: str, hint: str | None = None) -> FileFormatError:
    """The error for a file whose ``format`` is ``got`` where ``expected`` is read: ``obs.json is a camera
    calibration result (planecal-camera), not an observations file of one camera`` for a planecal format (it
    was ``format is 'planecal-camera', expected 'planecal-observations'``), else the format as found."""
    if isinstance(got, str) and got in FILE_KINDS and expected in FILE_KINDS:
        return FileFormatError(f"{path} is {FILE_KINDS[got]} ({got}), not {FILE_KINDS[expected]}", hint=hint)
    return FileFormatError(f"{path}: format is {got!r}, expected {expected!r}", hint=hint)


def format_mismatch(where: str, got: Any, expected: str, hint: str | None = None) -> FileFormatError:
    """:func:`wrong_format` for a ``from_dict`` whose ``where`` may be a label rather than a file (``rig result``):
    ``where: format is 'planecal-camera' (a camera calibration result), expected 'planecal-rig' (a rig
    calibration result)``."""
    def kind(f):
        return f" ({FILE_KINDS[f]})" if isinstance(f, str) and f in FILE_KINDS else ""

    return FileFormatError(f"{where}: format is {got!r}{kind(got)}, expected {expected!r}{kind(expected)}", hint=hint)


class _DuplicateKeyError(Exception):
    def __init__(self, key: str):
        self.key = key


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict:
    """``json.loads``'s object of ``pairs``, or :class:`_DuplicateKeyError` if a key appears twice."""
    d = dict(pairs)
    if len(d) != len(pairs):
        seen: set[str] = set()
        raise _DuplicateKeyError(next(k for k, _ in pairs if k in seen or seen.add(k)))
    return d


def _json_kind(value: Any) -> str:
    """``a list``, ``a number (5)``, ``null`` ...: what a JSON document that is no object holds."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return f"the boolean {str(value).lower()}"
    if isinstance(value, int | float):
        return f"a number ({value!r})"
    if isinstance(value, str):
        return f"a string ({value[:30]!r})"
    return f"a list of {len(value)} item(s)" if isinstance(value, list) else type(value).__name__


def read_text_file(p: Path, kind: str, hint: str | None = None) -> str:
    """The UTF-8 text of the regular file ``p`` (a byte-order mark some editors write is dropped), else
    :class:`FileFormatError`: a binary file (an image, a .npz, a compressed file: the codec's own text named no
    problem) is ``not a text file (byte ... at offset ...): KIND``, an unreadable one ``cannot be read (...)``."""
    try:
        return p.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as exc:
        raise FileFormatError(f"{p}: not a text file (byte {exc.object[exc.start]:#04x} at offset {exc.start} is "
                              f"not UTF-8): {kind}", hint=hint) from None
    except OSError as exc:
        raise FileFormatError(f"{p}: cannot be read ({exc.strerror or exc})") from None


def read_json(path: str | os.PathLike) -> dict:
    """Read a JSON object from a file; every failure is a :class:`FileFormatError` naming it.

    The literals ``NaN``, ``Infinity`` and ``-Infinity`` are read as the float values they name
    (so that validation can name them); a document nested too deeply for the parser is a
    :class:`FileFormatError` too.
    """
    p = check_input_file(path)
    text = read_text_file(p, "planecal's files are JSON text", hint=_JSON_HINT)
    if not text.strip():  # (was "not valid JSON (line 1: Expecting value)")
        raise FileFormatError(f"{p} is empty", hint="the program that wrote it stopped before writing anything, "
                              "or wrote elsewhere: write it again")
    try:
        d = json.loads(text, parse_constant=_JSON_CONSTANTS.__getitem__, object_pairs_hook=_unique_keys)
    except _DuplicateKeyError as exc:  # (the last one was taken silently: another JSON reader may take the first)
        raise FileFormatError(f"{p}: the key {exc.key!r} appears twice in one object",
                              hint="keep one of them (JSON readers differ in which one they take)") from None
    except json.JSONDecodeError as exc:
        head = text.lstrip()
        if head[:1] not in _JSON_STARTS or _TOML_TABLE.match(head):  # YAML, TOML, CSV ...: "line 1: Expecting value"
            first = head.splitlines()[0][:40]
            raise FileFormatError(f"{p}: not valid JSON: it begins {first!r}, and planecal's files are JSON "
                                  "objects ({...})", hint=_JSON_HINT) from None
        if exc.pos >= len(text.rstrip()):  # the document ends before its last value or bracket
            raise FileFormatError(f"{p}: not valid JSON (line {exc.lineno}: {exc.msg}): the file ends in the "
                                  "middle of the document (cut short?)",
                                  hint="a copy or a write was interrupted (a full disk?): write it again") from None
        raise FileFormatError(f"{p}: not valid JSON (line {exc.lineno}: {exc.msg})") from None
    except ValueError as exc:  # an integer of more digits than Python converts (sys.set_int_max_str_digits)
        raise FileFormatError(f"{p}: not a planecal file: a number in it is too long to read ({exc})",
                              hint="numbers in planecal files have at most 17 significant digits") from None
    except RecursionError:
        raise FileFormatError(f"{p}: nested too deeply to be a planecal file",
                              hint="planecal files nest a few levels (lists of points in views)") from None
    if not isinstance(d, dict):
        raise FileFormatError(f"{p}: expected a JSON object at the top level, got {_json_kind(d)}", hint=_JSON_HINT)
    return d
