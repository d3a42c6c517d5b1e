"""Targets as files: Kalibr's target YAML and planecal's own target JSON.

Wherever a target description is accepted (``--target``, :func:`planecal.targets.parse_target`)
the name of an existing ``.yaml`` / ``.yml`` / ``.json`` file may stand instead; the file is
turned into the canonical description (the string stored in every observations file).

Kalibr's target YAML (the keys of Kalibr's ``kalibr_calibrate_cameras --target``; lengths in
metres, converted to mm):

=================================  ==========================================================
``target_type: aprilgrid``         ``tagCols, tagRows, tagSize, tagSpacing`` ->
                                   ``aprilgrid:COLSxROWS:SIZEmm:SPACING``
``target_type: checkerboard``      ``targetCols, targetRows`` (inner corners),
                                   ``rowSpacingMeters, colSpacingMeters`` (must be equal) ->
                                   ``chessboard:COLSxROWS:SIZEmm``
``target_type: circlegrid``        ``targetCols, targetRows, spacingMeters, asymmetricGrid``
                                   -> ``circles:...`` or ``acircles:...`` (Kalibr's asymmetric
                                   layout ``((2c + r mod 2) s, r s)`` is planecal's)
=================================  ==========================================================

planecal's target JSON::

    {"format": "planecal-target", "version": 1, "target": "charuco:5x7:30mm:22mm:DICT_5X5_100"}

(``target`` is any description :func:`~planecal.targets.parse_target` reads; other fields are
ignored, so a file may carry notes.) A missing key, a wrong type or an unknown ``target_type``
is a one-line :class:`~planecal._errors.InputError` naming the file and the key.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

from .._errors import FileFormatError

__all__ = ["is_target_file", "target_spec_from_file", "read_simple_yaml", "TARGET_FORMAT"]

TARGET_FORMAT = "planecal-target"
_SUFFIXES = (".yaml", ".yml", ".json")


def is_target_file(spec: str) -> bool:
    """Whether ``spec`` names a target file (a ``.yaml``, ``.yml`` or ``.json`` path, existing or not)."""
    return isinstance(spec, str) and ":" not in spec.replace("\\", "/").split("/")[-1] and \
        spec.lower().endswith(_SUFFIXES)


def read_simple_yaml(text: str, where: str) -> dict[str, object]:
    """The ``key: value`` pairs of a flat YAML file (Kalibr's target files), values as int, float, bool or str."""
    out: dict[str, object] = {}
    for n, raw in enumerate(text.splitlines(), 1):
        line = raw.split("#", 1)[0].rstrip()
        if not line.strip() or line.strip() in ("---", "..."):
            continue
        if ":" not in line:
            raise FileFormatError(f"{where}, line {n}: expected 'key: value', got {raw.strip()!r}")
        key, val = (x.strip() for x in line.split(":", 1))
        if key in out:
            raise FileFormatError(f"{where}, line {n}: key {key!r} given twice",
                                  hint="give each key once (YAML keeps only the last value silently)")
        if val[:1] in "'\"" and val[-1:] == val[:1] and len(val) >= 2:
            out[key] = val[1:-1]
            continue
        low = val.lower()
        if low in ("true", "false"):
            out[key] = low == "true"
            continue
        try:
            out[key] = int(val)
        except ValueError:
            try:
                out[key] = float(val)
            except ValueError:
                out[key] = val
    return out


def _number(d: dict, key: str, where: str, *, integer: bool = False) -> float:
    if key not in d:
        raise FileFormatError(f"{where}: missing key {key!r}", hint=f"a Kalibr {d.get('target_type')} target "
                              f"needs {', '.join(_KALIBR_KEYS[str(d.get('target_type'))])}")
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, int | float) or (integer and not isinstance(v, int)):
        raise FileFormatError(f"{where}: {key} must be {'an integer' if integer else 'a number'}, got {v!r}")
    if not (math.isfinite(v) and v > 0):
        raise FileFormatError(f"{where}: {key} must be positive, got {v!r}")
    return v


def _mm(metres: float) -> str:
    return f"{metres * 1000.0:.12g}mm"


_KALIBR_KEYS = {
    "aprilgrid": ("tagCols", "tagRows", "tagSize", "tagSpacing"),
    "checkerboard": ("targetCols", "targetRows", "rowSpacingMeters", "colSpacingMeters"),
    "circlegrid": ("targetCols", "targetRows", "spacingMeters", "asymmetricGrid"),
}


def _from_kalibr(d: dict, where: str) -> str:
    kind = d.get("target_type")
    if kind is None:
        raise FileFormatError(f"{where}: missing key 'target_type'",
                              hint="Kalibr target files say target_type: aprilgrid, checkerboard or circlegrid")
    if kind not in _KALIBR_KEYS:
        raise FileFormatError(f"{where}: unknown target_type {kind!r}",
                              hint="expected aprilgrid, checkerboard or circlegrid")
    if kind == "aprilgrid":
        c = _number(d, "tagCols", where, integer=True)
        r = _number(d, "tagRows", where, integer=True)
        size = _number(d, "tagSize", where)
        sp = _number(d, "tagSpacing", where)
        return f"aprilgrid:{c}x{r}:{_mm(size)}:{sp:.12g}"
    if kind == "checkerboard":
        c = _number(d, "targetCols", where, integer=True)
        r = _number(d, "targetRows", where, integer=True)
        rs = _number(d, "rowSpacingMeters", where)
        cs = _number(d, "colSpacingMeters", where)
        if abs(rs - cs) > 1e-9 * max(rs, cs):
            raise FileFormatError(f"{where}: rowSpacingMeters {rs} differs from colSpacingMeters {cs}",
                                  hint="planecal's chessboards have square squares")
        return f"chessboard:{c}x{r}:{_mm(rs)}"
    c = _number(d, "targetCols", where, integer=True)
    r = _number(d, "targetRows", where, integer=True)
    s = _number(d, "spacingMeters", where)
    asym = d.get("asymmetricGrid", False)
    if not isinstance(asym, bool):
        raise FileFormatError(f"{where}: asymmetricGrid must be true or false, got {asym!r}")
    return f"{'acircles' if asym else 'circles'}:{c}x{r}:{_mm(s)}"


def target_spec_from_file(path: str | os.PathLike) -> str:
    """The target description held by a Kalibr target YAML or a planecal target JSON.

    Raises
    ------
    InputError (FileFormatError)
        The file does not exist or cannot be read, or a key is missing or wrong.
    """
    p = Path(path)
    if not p.is_file():
        raise FileFormatError(f"target file {p} does not exist",
                              hint="give a target description such as chessboard:9x6:30mm, or an existing file")
    try:
        text = p.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise FileFormatError(f"target file {p} cannot be read: {exc}") from None
    if p.suffix.lower() == ".json":
        try:
            d = json.loads(text)
        except json.JSONDecodeError as exc:
            raise FileFormatError(f"target file {p} is not valid JSON: {exc.msg} (line {exc.lineno})") from None
        except (ValueError, RecursionError) as exc:
            raise FileFormatError(f"target file {p} is not a target file ({type(exc).__name__}: {exc})") from None
        if not isinstance(d, dict):
            raise FileFormatError(f"target file {p}: expected a JSON object")
        if d.get("format") != TARGET_FORMAT:
            if "target_type" in d:
                return _from_kalibr(d, str(p))
            raise FileFormatError(f"target file {p}: format is {d.get('format')!r}, expected {TARGET_FORMAT!r}")
        if d.get("version", 1) != 1:
            raise FileFormatError(f"target file {p}: unsupported version {d.get('version')!r}")
        t = d.get("target")
        example = 'e.g. {"format": "planecal-target", "version": 1, "target": "chessboard:9x6:30mm"}'
        if "target" not in d:
            raise FileFormatError(f"target file {p}: missing key 'target' (the target description)", hint=example)
        if not isinstance(t, str):
            raise FileFormatError(f"target file {p}: 'target' must be a text (the target description), got "
                                  f"{json.dumps(t)[:40]}", hint=example)
        if not t.strip():
            raise FileFormatError(f"target file {p}: 'target' is empty (the target description)", hint=example)
        return t
    return _from_kalibr(read_simple_yaml(text, str(p)), str(p))
