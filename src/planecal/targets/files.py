"""Targets as files: Kalibr's target YAML and planecal's own target JSON.

Wherever a target description is accepted (``--target``, :func:`planecal.targets.parse_target`)
the name of an existing ``.yaml`` / ``.yml`` / ``.json`` file may stand instead; the file is
turned into the canonical description (the string stored in every observations file).

Kalibr's target YAML (the keys of Kalibr's ``kalibr_calibrate_cameras --target``; read as YAML,
as Kalibr reads it; lengths in metres, converted to mm):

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
is a one-line :class:`~planecal._errors.InputError` naming the file and the key. So is a length
that makes the board more than :data:`MAX_BOARD_METRES` across (``tagSize: 88``: mm typed where
Kalibr wants metres), a ``tagSpacing`` above 1 (the gap typed instead of the ratio gap / tag size),
and an AprilGrid ``codeOffset`` other than 0 (tags numbered from another id than 0, which neither
planecal's nor Kalibr's ``GridCalibrationTargetAprilgrid`` has).
"""

from __future__ import annotations

import json
import math
import os
import re
from pathlib import Path

from .._errors import FileFormatError
from .._util import check_input_file, read_json, read_text_file

__all__ = ["is_target_file", "target_spec_from_file", "read_simple_yaml", "TARGET_FORMAT", "MAX_BOARD_METRES"]

TARGET_FORMAT = "planecal-target"
_SUFFIXES = (".yaml", ".yml", ".json")


def is_target_file(spec: str) -> bool:
    """Whether ``spec`` names a target file (a ``.yaml``, ``.yml`` or ``.json`` path, existing or not)."""
    return isinstance(spec, str) and ":" not in spec.replace("\\", "/").split("/")[-1] and \
        spec.lower().endswith(_SUFFIXES)


def read_simple_yaml(text: str, where: str) -> dict[str, object]:
    """The top-level mapping of a YAML file (Kalibr's target files), read as YAML, as Kalibr reads it
    (``yaml.safe_load``): block or flow style, nested mappings kept nested, YAML's booleans
    (``True``, ``yes``, ``off``), quoted or plain scalars. A number YAML reads as text (``88e-3``:
    YAML 1.1 wants a dot) is taken as the number it is. A leading OpenCV ``%YAML:1.0`` line is skipped.

    Raises
    ------
    InputError (FileFormatError)
        Not YAML, not a mapping, or a key given twice (YAML would keep the last value silently).
    """
    import yaml

    class _Loader(yaml.SafeLoader):
        pass

    def mapping(loader, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            key = loader.construct_object(key_node, deep=deep)
            if not isinstance(key, str | int | float | bool):
                continue  # (a list or mapping as a key: construct_mapping names it)
            if key in seen:
                raise FileFormatError(f"{where}, line {key_node.start_mark.line + 1}: key {key!r} given twice",
                                      hint="give each key once (YAML keeps only the last value silently)")
            seen.add(key)
        return loader.construct_mapping(node, deep=deep)

    _Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, mapping)
    if text.startswith("%YAML:"):  # OpenCV FileStorage's header, which YAML parsers refuse
        text = "#" + text
    try:
        data = yaml.load(text, Loader=_Loader)  # noqa: S506  (a SafeLoader subclass)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f", line {mark.line + 1}" if mark is not None else ""
        what = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise FileFormatError(f"{where}{at}: not a YAML file planecal can read ({what})") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise FileFormatError(f"{where}: expected 'key: value' lines (a YAML mapping), got a {type(data).__name__}")
    out: dict[str, object] = {}
    for key, val in data.items():
        if isinstance(val, str):
            try:
                val = float(val) if re.fullmatch(r"\s*[-+]?[0-9.]+[eE][-+]?[0-9]+\s*", val) else val
            except ValueError:
                pass
        out[str(key)] = val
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


#: Largest side (metres) of a board read from a Kalibr file: Kalibr's lengths are in metres, and a
#: larger board is a length typed in mm or cm (``tagSize: 88`` for 88 mm: a board of 757 m).
MAX_BOARD_METRES = 5.0


def _check_metres(where: str, key: str, value: float, side: float, spec: str) -> None:
    """Refuse a length that makes the board more than :data:`MAX_BOARD_METRES` across (a unit slip)."""
    if side > MAX_BOARD_METRES:
        # (the readings of the number that give a board within the limit: mm, cm)
        fixes = [f"for {value:g} {unit} write {key}: {value / f:g}" for unit, f in (("mm", 1000), ("cm", 100))
                 if side / f <= MAX_BOARD_METRES]
        raise FileFormatError(
            f"{where}: {key} {value:g} makes a board {side:.4g} m across, but Kalibr target files give lengths in "
            f"metres (a length in mm or cm?)",
            hint="; ".join([*fixes, f"a board really this large: give the target description {spec} itself"]))


def _from_kalibr(d: dict, where: str) -> str:
    kind = d.get("target_type")
    if kind is None:
        nested = [k for k, v in d.items() if isinstance(v, dict) and "target_type" in v]
        if nested:  # (a tool's configuration holding a target section, e.g. yac's calib_target:)
            inner = d[nested[0]]
            raise FileFormatError(
                f"{where}: missing key 'target_type' at the top level; the section {nested[0]!r} holds one "
                f"(keys {', '.join(map(str, list(inner)[:5]))}): this is a configuration file holding a target, "
                "not a Kalibr target file",
                hint="give a Kalibr target YAML (target_type with Kalibr's keys, e.g. tagCols, tagRows, tagSize, "
                     "tagSpacing) or the target description, e.g. aprilgrid:6x6:88mm:0.3")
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
        if sp > 1:  # (Kalibr's tagSpacing is the ratio gap / tag size; a gap in mm is the usual slip)
            ratio = f"; a gap of {sp:g} mm between tags of {size * 1000:g} mm is tagSpacing: {sp / (size * 1000):.4g}" \
                if sp / (size * 1000) <= 1 else ""
            raise FileFormatError(
                f"{where}: tagSpacing {sp:g} must be the ratio of the gap between tags to the tag size, in (0, 1]",
                hint=f"tagSpacing is gap / tagSize, 0.3 on Kalibr's printed grids{ratio}")
        offset = d.get("codeOffset", 0)
        if isinstance(offset, bool) or offset != 0:
            # (Kalibr's tutorials write codeOffset: 0; a board whose tags start at another id would have
            # every tag dropped as outside the grid, and Kalibr's own AprilGrid has no offset either)
            raise FileFormatError(
                f"{where}: codeOffset {offset!r}: an AprilGrid whose tag ids start at {offset!r} is not supported: "
                f"planecal's AprilGrid, like Kalibr's GridCalibrationTargetAprilgrid, has the tags 0 .. {c * r - 1}",
                hint="print the board with its tags numbered from 0 (planecal target aprilgrid:... or "
                     "kalibr_create_target_pdf), or drop codeOffset if the board's first tag is 0")
        spec = f"aprilgrid:{c}x{r}:{_mm(size)}:{sp:.12g}"
        _check_metres(where, "tagSize", size, max(c, r) * size * (1 + sp) + sp * size, spec)
        return spec
    if kind == "checkerboard":
        c = _number(d, "targetCols", where, integer=True)
        r = _number(d, "targetRows", where, integer=True)
        rs = _number(d, "rowSpacingMeters", where)
        cs = _number(d, "colSpacingMeters", where)
        if abs(rs - cs) > 1e-9 * max(rs, cs):
            raise FileFormatError(f"{where}: rowSpacingMeters {rs} differs from colSpacingMeters {cs}",
                                  hint="planecal's chessboards have square squares")
        spec = f"chessboard:{c}x{r}:{_mm(rs)}"
        _check_metres(where, "rowSpacingMeters", rs, (max(c, r) + 1) * rs, spec)
        return spec
    c = _number(d, "targetCols", where, integer=True)
    r = _number(d, "targetRows", where, integer=True)
    s = _number(d, "spacingMeters", where)
    asym = d.get("asymmetricGrid", False)
    if not isinstance(asym, bool):
        raise FileFormatError(f"{where}: asymmetricGrid must be true or false, got {asym!r}")
    spec = f"{'acircles' if asym else 'circles'}:{c}x{r}:{_mm(s)}"
    _check_metres(where, "spacingMeters", s, max(2 * c if asym else c, r) * s, spec)
    return spec


def target_spec_from_file(path: str | os.PathLike) -> str:
    """The target description held by a Kalibr target YAML or a planecal target JSON.

    Raises
    ------
    InputError (FileFormatError)
        The file does not exist or cannot be read, or a key is missing or wrong.
    """
    p = Path(path)
    if not os.path.lexists(p):
        raise FileFormatError(f"target file {p} does not exist",
                              hint="give a target description such as chessboard:9x6:30mm, or an existing file")
    try:  # a folder, a FIFO or device (never opened), and for JSON an empty, binary or cut file, a key twice: named
        check_input_file(p)
        if p.suffix.lower() == ".json":
            d = read_json(p)
        else:
            text = read_text_file(p, "a Kalibr target file is YAML text")
    except FileFormatError as exc:
        raise FileFormatError(f"target file {exc.message}", exc.hint) from None
    if p.suffix.lower() == ".json":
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
        if is_target_file(t.strip()) or os.path.isfile(t.strip()):
            raise FileFormatError(f"target file {p}: 'target' names the file {t.strip()!r}; it holds the target "
                                  "description itself, not another file", hint=example)
        return t
    return _from_kalibr(read_simple_yaml(text, str(p)), str(p))
