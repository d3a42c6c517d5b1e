"""ChArUco boards (OpenCV): ``charuco:SXxSY:SQUARE:MARKER:DICT[:legacy]``.

``SX x SY`` squares (along the board's X and Y axes), square side ``SQUARE`` and marker side
``MARKER`` with a unit (``54mm``, ``4cm``, ...), markers of the OpenCV predefined dictionary
``DICT`` (``DICT_4X4_50`` ... ``DICT_APRILTAG_36h11``), e.g. ``charuco:4x5:54mm:40.5mm:DICT_4X4_1000``.
``:legacy`` selects OpenCV's layout before 4.6 for an even ``SY`` (the colours of the squares
turned over; ``CharucoBoard.setLegacyPattern(True)``).

Points, ids and board frame are OpenCV's (``CharucoBoard.getChessboardCorners()``): the
``(SX - 1) (SY - 1)`` inner corners, id ``k = r (SX - 1) + c`` at ``((c + 1) s, (r + 1) s, 0)``;
the board's X axis runs along its first row of squares, Y down the columns, both as in
``CharucoBoard.generateImage``; Z points into the board, away from a camera that sees its printed
side. Every corner has its own id, so any subset of corners is a view (a partly hidden or
cropped board) and every camera numbers the corners alike.

Detection (:meth:`CharucoTarget.detect`): ``cv2.aruco.CharucoDetector`` on the image and on
its negative (a board printed inverted, light markers on dark squares, is found with no option),
the detection with more corners kept; then every corner is refined by the edge-model fit of
:mod:`planecal.targets.refine` and checked to be an X-corner; then the board is *grown*: the
corners not yet found are predicted through a homography of the nearest found corners, refined
and kept if they are X-corners at their predicted place (this finds corners whose markers are
hidden or cut by the image border). See ``docs/targets.md``.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from functools import cached_property

import cv2
import numpy as np

from .._errors import InputError
from ..observations import BOARD_UNIT_MM
from .boards import detect_charuco
from .layout import CellGrid, Pattern

__all__ = ["CharucoTarget", "parse_charuco", "DICTIONARIES"]

#: OpenCV's predefined dictionaries, by name.
DICTIONARIES = tuple(sorted(n for n in dir(cv2.aruco)
                            if n.startswith("DICT_") and isinstance(getattr(cv2.aruco, n), int)))
_SYNTAX = "charuco:SXxSY:SQUARE:MARKER:DICT[:legacy], e.g. charuco:4x5:54mm:40.5mm:DICT_4X4_1000"
_TO_MM = BOARD_UNIT_MM
UNITS = tuple(_TO_MM)  # the units of planecal.targets.target.UNITS
_LEN_RE = re.compile(r"^\s*([0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)\s*([A-Za-z]*)\s*$")


def parse_length(text: str, what: str, spec: str) -> tuple[float, str | None]:
    """``"54mm"`` -> ``(54.0, "mm")``; a clear error naming ``what`` otherwise."""
    m = _LEN_RE.match(text)
    if m is None:
        raise InputError(f"target {spec!r}: {what} {text!r} is not a length", hint=f"write it like 54mm; {_SYNTAX}")
    unit = m[2].lower() or None
    if unit is not None and unit not in UNITS:
        raise InputError(f"target {spec!r}: unknown unit {m[2]!r} of the {what}; expected one of {', '.join(UNITS)}")
    value = float(m[1])
    if not (math.isfinite(value) and value > 0):
        raise InputError(f"target {spec!r}: the {what} must be positive, got {text!r}")
    return value, unit


@dataclass(frozen=True)
class CharucoTarget:
    """A ChArUco board (see the module docstring).

    Attributes
    ----------
    squares_x, squares_y
        Number of squares along the board's X and Y axes.
    square, marker
        Square and marker side in ``unit``.
    dictionary
        OpenCV dictionary name, e.g. ``"DICT_4X4_1000"``.
    legacy
        OpenCV's pre-4.6 layout.
    unit
        Length unit or None.
    """

    squares_x: int
    squares_y: int
    square: float
    marker: float
    dictionary: str
    legacy: bool = False
    unit: str | None = None

    kind = "charuco"
    has_unique_order = True

    def __post_init__(self) -> None:
        for name in ("squares_x", "squares_y"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 2:
                raise InputError(f"ChArUco board: {name} must be an integer of at least 2, got {v!r}",
                                 hint=_SYNTAX)
        if self.dictionary not in DICTIONARIES:
            close = [d for d in DICTIONARIES if d.lower().startswith(self.dictionary.lower()[:8])][:6]
            raise InputError(
                f"unknown ArUco dictionary {self.dictionary!r}",
                hint="use an OpenCV predefined dictionary, e.g. "
                + ", ".join(close or ["DICT_4X4_50", "DICT_5X5_1000", "DICT_6X6_250", "DICT_APRILTAG_36h11"]),
            )
        if not (math.isfinite(self.square) and self.square > 0 and math.isfinite(self.marker) and self.marker > 0):
            raise InputError(
                f"ChArUco board: square and marker sides must be positive, got {self.square}, {self.marker}")
        if not self.marker < self.square:
            raise InputError(
                f"ChArUco board: the marker ({self.marker:g}{self.unit or ''}) must be smaller than the square "
                f"({self.square:g}{self.unit or ''})",
                hint="MARKER is the side of the ArUco marker inside a light square, e.g. 0.75 of SQUARE",
            )
        n_markers = (self.squares_x * self.squares_y) // 2
        size = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary)).bytesList.shape[0]
        if n_markers > size:
            raise InputError(
                f"ChArUco board {self.squares_x}x{self.squares_y} needs {n_markers} markers but "
                f"{self.dictionary} has only {size}",
                hint="choose a larger dictionary of the same bit size, e.g. DICT_4X4_1000",
            )

    # ------------------------------------------------------------------ description
    @property
    def spec(self) -> str:
        """Canonical description; ``parse_target(t.spec) == t``."""
        u = self.unit or ""
        s = f"charuco:{self.squares_x}x{self.squares_y}:{self.square:.15g}{u}:{self.marker:.15g}{u}:{self.dictionary}"
        return s + (":legacy" if self.legacy else "")

    def __str__(self) -> str:
        return self.spec

    @property
    def size(self) -> float:
        """Corner spacing (the square side), as :attr:`Target.size`."""
        return self.square

    @property
    def cols(self) -> int:
        """Inner corners per row (``SX - 1``)."""
        return self.squares_x - 1

    @property
    def rows(self) -> int:
        """Rows of inner corners (``SY - 1``)."""
        return self.squares_y - 1

    @property
    def n_points(self) -> int:
        return self.cols * self.rows

    @cached_property
    def board(self) -> cv2.aruco.CharucoBoard:
        """The OpenCV board (lengths in ``unit``)."""
        d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        b = cv2.aruco.CharucoBoard((self.squares_x, self.squares_y), float(self.square), float(self.marker), d)
        b.setLegacyPattern(bool(self.legacy))
        return b

    def object_points(self) -> np.ndarray:
        """(N, 3) board coordinates of the corners, id order (``CharucoBoard.getChessboardCorners()``)."""
        return np.asarray(self.board.getChessboardCorners(), dtype=np.float64).reshape(-1, 3)

    def grid_indices(self) -> tuple[np.ndarray, np.ndarray]:
        """Row and column of every corner id."""
        return np.divmod(np.arange(self.n_points), self.cols)

    def rows_and_columns(self, *, min_points: int = 3) -> list[np.ndarray]:
        """Ids of the corners on each row, then each column (as :meth:`Target.rows_and_columns`)."""
        idx = np.arange(self.n_points).reshape(self.rows, self.cols)
        lines = [idx[i] for i in range(self.rows)] + [idx[:, j] for j in range(self.cols)]
        return [ln.astype(np.int64) for ln in lines if len(ln) >= min_points]

    # ------------------------------------------------------------------ printing
    def pattern(self) -> Pattern:
        """Squares and marker cells, exactly OpenCV's layout (margin: one square)."""
        b = self.board
        s, m = float(self.square), float(self.marker)
        obj = np.asarray(b.getObjPoints(), dtype=np.float64)  # (M, 4, 3) marker corners TL, TR, BR, BL
        ids = np.asarray(b.getIds()).ravel()
        light = np.zeros((self.squares_y, self.squares_x), dtype=bool)
        sq = np.floor(obj[:, 0, :2] / s).astype(int)
        light[sq[:, 1], sq[:, 0]] = True
        grids = [CellGrid((0.0, 0.0), (s, s), ~light)]
        dic = b.getDictionary()
        nb = int(dic.markerSize) + 2
        cell = m / nb
        for k, mid in enumerate(ids):
            bits = cv2.aruco.generateImageMarker(dic, int(mid), nb, borderBits=1)
            grids.append(CellGrid((obj[k, 0, 0], obj[k, 0, 1]), (cell, cell), bits < 128))
        sheet = (-s, -s, (self.squares_x + 1) * s, (self.squares_y + 1) * s)
        return Pattern(grids, sheet=sheet)

    # ------------------------------------------------------------------ detection
    def detect(self, gray: np.ndarray):
        """Find the board's corners in an 8-bit grey image: ``(points (M, 2), ids (M,), method)`` or None."""
        return detect_charuco(self, gray)

    @property
    def x_extent(self) -> float:
        """Half width (board units) of the clean X-junction around a corner: the light margin
        between a square's edge and its marker."""
        return 0.5 * (self.square - self.marker)


def parse_charuco(spec: str) -> CharucoTarget:
    """Parse ``charuco:SXxSY:SQUARE:MARKER:DICT[:legacy]`` (see the module docstring)."""
    parts = [p.strip() for p in spec.split(":")]
    legacy = False
    if len(parts) == 6 and parts[5].lower() == "legacy":
        legacy = True
        parts = parts[:5]
    if len(parts) != 5 or parts[0].lower() != "charuco":
        raise InputError(f"target {spec!r} does not follow the syntax {_SYNTAX}",
                         hint="give squares, square side, marker side and the dictionary name")
    m = re.fullmatch(r"([0-9]+)\s*[xX]\s*([0-9]+)", parts[1])
    if m is None:
        raise InputError(f"target {spec!r}: bad board size {parts[1]!r} (expected SXxSY squares, e.g. 5x7)",
                         hint=_SYNTAX)
    sq, su = parse_length(parts[2], "square side", spec)
    mk, mu = parse_length(parts[3], "marker side", spec)
    unit = su or mu
    if su and mu and su != mu:
        mk = mk * _TO_MM[mu] / _TO_MM[su]
    dic = parts[4]
    up = dic.upper()
    match = [d for d in DICTIONARIES if d.upper() == up or d.upper() == "DICT_" + up]
    dic = match[0] if match else dic
    try:
        return CharucoTarget(int(m[1]), int(m[2]), sq, mk, dic, legacy, unit)
    except InputError as exc:
        raise InputError(f"target {spec!r}: {exc.message}", exc.hint) from None
