"""Planar calibration targets: chessboards and circle grids, their board coordinates and lines.

A target is written ``KIND:COLSxROWS:SIZE[UNIT]``:

* ``chessboard:9x6:30mm`` — a chessboard with 9 x 6 **inner** corners (OpenCV's
  ``patternSize``; a board of 10 x 7 squares), squares 30 mm wide;
* ``circles:10x8:2.5cm`` — a symmetric circle grid of 10 circles per row and 8 rows, centres
  2.5 cm apart along rows and columns;
* ``acircles:4x11:20mm`` — an asymmetric (staggered) circle grid in OpenCV's convention, 4
  circles per row and 11 rows; row ``i`` is shifted by ``SIZE`` for odd ``i``.

``UNIT`` is one of ``mm``, ``cm``, ``m``, ``in`` or absent (unit-less board coordinates, taken as
millimetres for the range check: the spacing must be at least 1 micrometre, the board at most
1 km across, at most 1000 points per row and column). The
board coordinates (:meth:`Target.object_points`) are in that unit, on the plane ``Z = 0`` of
the board frame, in exactly the order in which :func:`planecal.targets.detect` returns the
image points (row by row, ``k = i * cols + j`` for row ``i``, column ``j``):

=============  ==========================================  ==========================================
kind           object point of row i, column j              meaning of SIZE
=============  ==========================================  ==========================================
chessboard     ``(j s, i s, 0)``                            side of one square = corner spacing
circles        ``(j s, i s, 0)``                            centre distance along a row or a column
acircles       ``((2 j + i mod 2) s, i s, 0)``              half the centre distance within a row:
                                                            rows are ``s`` apart, circles in one row
                                                            ``2 s`` apart, nearest (diagonal)
                                                            neighbours ``s sqrt(2)`` apart
=============  ==========================================  ==========================================

The asymmetric convention is OpenCV's (``calibration.cpp`` sample, ``findCirclesGrid`` with
``CALIB_CB_ASYMMETRIC_GRID``). BoofCV's "center distance" of an asymmetric grid is the distance
within a row, i.e. ``2 s``: BoofCV's "center distance = 6cm" target is ``acircles:...:3cm``.

Whether the point order is tied to the physical board (so that several cameras agree on which
point is which) depends on the pattern's symmetry, see :attr:`Target.has_unique_order`.
"""

from __future__ import annotations

import math
import os
import re
import sys
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .._errors import InputError
from ..observations import BOARD_UNITS
from .files import is_target_file, target_spec_from_file

if TYPE_CHECKING:
    from .aprilgrid import AprilGridTarget
    from .charuco import CharucoTarget

__all__ = ["Target", "parse_target", "KINDS", "UNITS"]

KINDS = ("chessboard", "circles", "acircles")
UNITS = BOARD_UNITS  # (planecal.observations: one list for targets and observations files)
MAX_GRID = 1000  # points per row or column
MIN_SPACING_M = 1e-6  # one micrometre
MAX_EXTENT_M = 1000.0  # a kilometre across
_METRES = {"mm": 1e-3, "cm": 1e-2, "m": 1.0, "in": 0.0254}

_SYNTAX = "KIND:COLSxROWS:SIZE[UNIT] with KIND in chessboard, circles, acircles and UNIT in mm, cm, m, in"
_EXAMPLES = "e.g. chessboard:9x6:30mm (9 x 6 inner corners, 30 mm squares) or acircles:4x11:2cm"
_SPEC_RE = re.compile(
    r"^\s*(?P<kind>[A-Za-z]+)\s*:\s*(?P<cols>[0-9]+)\s*[xX]\s*(?P<rows>[0-9]+)\s*:\s*"
    r"(?P<size>[0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)\s*(?P<unit>[A-Za-z]*)\s*$"
)


@dataclass(frozen=True)
class Target:
    """A planar calibration target (see the module docstring for the geometry).

    Attributes
    ----------
    kind
        ``"chessboard"``, ``"circles"`` or ``"acircles"``.
    cols, rows
        Points per row and number of rows (chessboard: inner corners; OpenCV's
        ``patternSize = (cols, rows)``).
    size
        Spacing ``s`` in ``unit`` (chessboard: square side; circles: centre distance;
        acircles: row spacing = half the centre distance within a row).
    unit
        ``"mm"``, ``"cm"``, ``"m"``, ``"in"`` or None.
    """

    kind: str
    cols: int
    rows: int
    size: float
    unit: str | None = None

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise InputError(
                f"unknown target kind {self.kind!r}; expected one of {', '.join(KINDS)}",
                hint=f"write the target as {_SYNTAX}, {_EXAMPLES}",
            )
        for name in ("cols", "rows"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or int(v) != v:
                raise InputError(f"target {name} must be an integer, got {v!r}")
            object.__setattr__(self, name, int(v))
        least = 3 if self.kind == "chessboard" else 2
        if self.cols < least or self.rows < least:
            what = "inner corners" if self.kind == "chessboard" else "circles"
            raise InputError(
                f"target {self.kind}:{self.cols}x{self.rows}: needs at least {least} {what} per row and column",
                hint=f"{_EXAMPLES}; chessboard sizes count inner corners: a board of 10x7 squares is 9x6",
            )
        try:
            size = float(self.size)
        except (TypeError, ValueError):
            raise InputError(f"target size must be a number, got {self.size!r}") from None
        if not math.isfinite(size) or size <= 0:
            raise InputError(f"target size must be positive and finite, got {self.size!r}", hint=_EXAMPLES)
        object.__setattr__(self, "size", size)
        if self.unit is not None and self.unit not in UNITS:
            raise InputError(
                f"unknown target unit {self.unit!r}; expected one of {', '.join(UNITS)} or none",
                hint=_EXAMPLES,
            )
        # physical limits (docs/bad_input.md): keep every board coordinate and its square far from
        # overflow and underflow, and the point count within what a detector can return
        if max(self.cols, self.rows) > MAX_GRID:
            raise InputError(
                f"target grid {self.cols}x{self.rows} is too large: at most {MAX_GRID} points per row and column",
                hint=_EXAMPLES)
        metres = size * _METRES.get(self.unit, 1e-3)  # a unit-less size is taken as millimetres here
        extent = metres * (2 * self.cols + self.rows)
        if metres < MIN_SPACING_M or extent > MAX_EXTENT_M:
            raise InputError(
                f"target size {size:g}{self.unit or ''} is outside the physical range: the spacing must be at least "
                f"1 micrometre and the board at most {MAX_EXTENT_M:g} m across",
                hint=f"{_EXAMPLES}; the size is one square (or the circle spacing), not the whole board",
            )

    # ------------------------------------------------------------------ description
    @property
    def spec(self) -> str:
        """Canonical description, e.g. ``chessboard:9x6:30mm``; ``parse_target(t.spec) == t``."""
        return f"{self.kind}:{self.cols}x{self.rows}:{self.size:.15g}{self.unit or ''}"

    def __str__(self) -> str:
        return self.spec

    @property
    def n_points(self) -> int:
        """Number of points the detector returns (``cols * rows``)."""
        return self.cols * self.rows

    @property
    def pattern_size(self) -> tuple[int, int]:
        """OpenCV's ``patternSize`` ``(cols, rows)``."""
        return (self.cols, self.rows)

    @property
    def has_unique_order(self) -> bool:
        """True if the physical board fixes the point order (no symmetry maps the pattern to itself).

        * chessboard: True iff ``cols + rows`` is odd, i.e. exactly one of the square counts
          ``cols + 1``, ``rows + 1`` is even. Then a 180-degree turn of the board exchanges the
          colours of the corner squares, and :func:`~planecal.targets.detect` orders the
          corners so that the board-corner square diagonally outside the first corner is the
          light one (OpenCV's ``findChessboardCornersSB`` order). With ``cols + rows`` even
          the pattern looks the same turned by 180 degrees and the order follows the image
          (for a square pattern, ``cols == rows``, OpenCV may also return it turned by 90
          degrees).
        * circles: always False (every symmetric grid looks the same turned by 180 degrees).
        * acircles: True iff ``rows`` is odd (then the first and last rows are both unshifted
          and no turn in the plane maps the pattern to itself; OpenCV's order is then
          physical). With ``rows`` even a 180-degree turn maps it to itself.
        """
        if self.kind == "chessboard":
            return (self.cols + self.rows) % 2 == 1
        if self.kind == "acircles":
            return self.rows % 2 == 1
        return False

    # ------------------------------------------------------------------ geometry
    def grid_indices(self) -> tuple[np.ndarray, np.ndarray]:
        """Row and column index ``(i, j)`` of every point, each (N,) int, in detector order."""
        i, j = np.divmod(np.arange(self.n_points), self.cols)
        return i, j

    def object_points(self) -> np.ndarray:
        """Board coordinates of the points, (N, 3) float64 in ``unit``, ``Z = 0``, detector order.

        Point ``k = i * cols + j`` (row ``i``, column ``j``) is at ``(j s, i s, 0)`` for chessboards
        and symmetric circle grids and at ``((2 j + i mod 2) s, i s, 0)`` for asymmetric grids.
        """
        i, j = self.grid_indices()
        x = (2 * j + i % 2) if self.kind == "acircles" else j
        return np.stack([x * self.size, i * self.size, np.zeros(self.n_points)], axis=1).astype(np.float64)

    def rows_and_columns(self, *, min_points: int = 3) -> list[np.ndarray]:
        """The collinear point sets of the target: every row, then every column.

        Each set is an int array of indices into :meth:`object_points`, sorted along the line
        (rows by increasing X, columns by increasing Y). For chessboards and symmetric grids these
        are the ``rows`` rows of ``cols`` points and the ``cols`` columns of ``rows`` points. For
        asymmetric grids the rows are straight (``cols`` points ``2 s`` apart), but a fixed column
        index ``j`` zig-zags; the straight vertical lines are those of equal X = ``m s``,
        ``m = 0 .. 2 cols - 1``, holding every other row (points ``2 s`` apart). Lines with fewer
        than ``min_points`` points are left out (two points are always collinear).

        Returns
        -------
        list of (n_line,) int64 arrays
        """
        if min_points < 2:
            raise InputError(f"min_points must be at least 2, got {min_points}")
        idx = np.arange(self.n_points).reshape(self.rows, self.cols)
        lines = [idx[i] for i in range(self.rows)]
        if self.kind == "acircles":
            i, j = self.grid_indices()
            m = 2 * j + i % 2
            lines += [np.flatnonzero(m == mm) for mm in range(2 * self.cols)]
        else:
            lines += [idx[:, j] for j in range(self.cols)]
        return [np.asarray(line, dtype=np.int64) for line in lines if len(line) >= min_points]


#: The modules and classes of the targets with identified markers: imported by :func:`parse_target`
#: when a description names them (with OpenCV's ArUco boards, ~10 ms a chessboard run does not need).
_BOARD_CLASSES = (("planecal.targets.charuco", "CharucoTarget"), ("planecal.targets.aprilgrid", "AprilGridTarget"))


def _loaded_board_classes() -> tuple[type, ...]:
    """The classes of :data:`_BOARD_CLASSES` whose module is loaded (an object of one needs its module)."""
    # (None while a module is still being imported, e.g. in another thread: no object of it exists yet)
    found = (getattr(sys.modules[m], c, None) for m, c in _BOARD_CLASSES if m in sys.modules)
    return tuple(k for k in found if k is not None)


def parse_target(spec: str) -> Target | CharucoTarget | AprilGridTarget:
    """Parse ``KIND:COLSxROWS:SIZE[UNIT]`` (e.g. ``chessboard:9x6:30mm``) into a :class:`Target`.

    ``charuco:...`` and ``aprilgrid:...`` give a :class:`~planecal.targets.charuco.CharucoTarget`
    or :class:`~planecal.targets.aprilgrid.AprilGridTarget`; the name of a target file (Kalibr
    target YAML, planecal target JSON, :mod:`planecal.targets.files`) gives the target it
    describes.

    ``KIND`` is ``chessboard`` (COLS x ROWS inner corners), ``circles`` or ``acircles``
    (COLS circles per row, ROWS rows); ``SIZE`` is a positive number with an optional unit
    ``mm``, ``cm``, ``m`` or ``in`` (see the module docstring for what SIZE means per kind).
    Kind and unit are case-insensitive; spaces around the separators are allowed.

    Raises
    ------
    InputError
        If the text does not follow that syntax; the message shows the syntax and an example.
    """
    if isinstance(spec, (Target, *_loaded_board_classes())):
        return spec
    if isinstance(spec, os.PathLike) or (isinstance(spec, str) and is_target_file(spec)):
        source = os.fspath(spec)
        spec = target_spec_from_file(spec)
        try:
            return parse_target(spec)
        except InputError as exc:  # (the board the file describes is refused: say which file described it)
            exc.message = f"{source}: {exc.message}"
            exc.args = (exc.message,)
            raise
    if not isinstance(spec, str):
        raise InputError(f"target description must be a string, got {type(spec).__name__}", hint=_EXAMPLES)
    head = spec.split(":", 1)[0].strip().lower()
    if head == "charuco":
        from .charuco import parse_charuco

        return _usable(parse_charuco(spec), spec)
    if head == "aprilgrid":
        from .aprilgrid import parse_aprilgrid

        return _usable(parse_aprilgrid(spec), spec)
    return _usable(_parse_grid(spec), spec)


#: Points a view needs to be calibrated from (``planecal.observations.MIN_VIEW_POINTS``; a test
#: checks that they agree): a board with fewer can never give a usable view.
MIN_BOARD_POINTS = 6


def _usable(target, spec: str):
    n = len(target.object_points())
    if n < MIN_BOARD_POINTS:
        raise InputError(f"target {spec!r} has {n} point(s); a view needs at least {MIN_BOARD_POINTS}, so no image "
                         "of this board could be used", hint="give the board's real size (count its points again)")
    return target


#: Every kind of target, for the message of an unknown one.
_ALL_KINDS = ("chessboard, circles, acircles (KIND:COLSxROWS:SIZE[UNIT]), charuco:SXxSY:SQUARE:MARKER:DICT, "
              "aprilgrid:COLSxROWS:TAGSIZE:SPACING, or a target file (a Kalibr target YAML .yaml/.yml, a planecal "
              "target JSON .json)")
#: Names other tools give the kinds (Kalibr's checkerboard and circlegrid, ...).
_KIND_NAMES = {"checkerboard": "chessboard", "checker": "chessboard", "chess": "chessboard",
               "checkerboards": "chessboard", "chessboards": "chessboard", "circle": "circles",
               "circlegrid": "circles", "circlesgrid": "circles", "acircle": "acircles", "asymmetric": "acircles",
               "acirclegrid": "acircles", "april": "aprilgrid", "apriltag": "aprilgrid", "apriltags": "aprilgrid",
               "aprilgrids": "aprilgrid", "aruco": "charuco", "charucoboard": "charuco"}


def _unknown_kind(spec: str, kind: str) -> InputError:
    """The refusal of a target whose first field is no kind (``checkerboard:9x6:30mm``, ``april:...``)."""
    import difflib

    low = kind.lower()
    near = _KIND_NAMES.get(low) or next(iter(difflib.get_close_matches(
        low, (*KINDS, "charuco", "aprilgrid"), n=1, cutoff=0.6)), None)
    rest = spec.split(":", 1)[1] if ":" in spec else ""
    if near in KINDS:
        hint = f"did you mean {near}:{rest.strip()}?"
    elif near is not None:
        hint = f"did you mean {near}:...? the syntax is {dict(charuco=_CHARUCO, aprilgrid=_APRILGRID)[near]}"
    else:
        hint = _EXAMPLES
    return InputError(f"target {spec!r}: unknown kind {kind!r}; the kinds are {_ALL_KINDS}", hint=hint)


_CHARUCO = "charuco:SXxSY:SQUARE:MARKER:DICT[:legacy], e.g. charuco:5x7:30mm:22mm:DICT_5X5_100"
_APRILGRID = "aprilgrid:COLSxROWS:TAGSIZE:SPACING, e.g. aprilgrid:6x6:88mm:0.3"


def _parse_grid(spec: str) -> Target:
    head = spec.split(":", 1)[0].strip()
    if os.path.isfile(spec.strip()) and not is_target_file(spec.strip()):
        raise InputError(f"target {spec!r} is a file, but a target file is a Kalibr target YAML (.yaml, .yml) or a "
                         "planecal target JSON (.json), by its suffix",
                         hint="rename it with its format's suffix, or give the target description, "
                              + _EXAMPLES[5:])
    if re.fullmatch(r"[A-Za-z_]+", head) and head.lower() not in KINDS:
        raise _unknown_kind(spec, head)
    m = _SPEC_RE.match(spec)
    if m is None:
        parts = spec.split(":")
        if re.fullmatch(r"\s*[0-9]+\s*[xX]\s*[0-9]+\s*", parts[0]):
            problem = "has no KIND (chessboard, circles, acircles, charuco or aprilgrid) before the grid size"
        elif len(parts) == 2:
            problem = "has no SIZE (square side or circle spacing)"
        elif len(parts) == 3 and parts[2].strip().startswith("-"):
            problem = f"has a negative SIZE {parts[2].strip()!r} (a length must be positive)"
        elif len(parts) >= 2 and not re.fullmatch(r"\s*[0-9]+\s*[xX]\s*[0-9]+\s*", parts[1]):
            problem = f"has a bad grid size {parts[1]!r} (expected COLSxROWS, e.g. 9x6)"
        else:
            problem = "does not follow the syntax"
        raise InputError(f"target {spec!r} {problem}; expected {_SYNTAX}", hint=_EXAMPLES)
    kind = m["kind"].lower()
    if kind not in KINDS:
        raise InputError(
            f"target {spec!r}: unknown kind {m['kind']!r}; expected {_SYNTAX}",
            hint=_EXAMPLES,
        )
    unit = m["unit"].lower() or None
    if unit is not None and unit not in UNITS:
        raise InputError(f"target {spec!r}: unknown unit {m['unit']!r}; expected {_SYNTAX}", hint=_EXAMPLES)
    try:
        return Target(kind, int(m["cols"]), int(m["rows"]), float(m["size"]), unit)
    except InputError as exc:
        raise InputError(f"target {spec!r}: {exc.message}", exc.hint or _EXAMPLES) from None
