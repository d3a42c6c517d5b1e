"""Kalibr's AprilGrid: ``aprilgrid:COLSxROWS:TAGSIZE:SPACING``, e.g. ``aprilgrid:6x6:88mm:0.3``.

``COLS x ROWS`` AprilTags of the family 36h11 (ids ``0 .. COLS ROWS - 1``, each with a black
border two bits wide: 10 x 10 cells edge to edge), tag side ``TAGSIZE`` (with a unit), gap
between tags ``SPACING x TAGSIZE`` (Kalibr's ``tagSpacing``), and a black square of side
``SPACING x TAGSIZE`` touching each tag corner diagonally, so that every tag corner is an
X-junction.

Points, ids and board frame are Kalibr's, as ``GridCalibrationTargetAprilgrid``
(``aslam_cv/aslam_cameras_april/src/GridCalibrationTargetAprilgrid.cpp`` in ethz-asl/kalibr)
defines them: a grid of ``2 ROWS x 2 COLS`` points, point ``k = r (2 COLS) + c`` at

    X = (c // 2) (1 + SPACING) TAGSIZE + (c % 2) TAGSIZE,   Y = (r // 2) (1 + SPACING) TAGSIZE + (r % 2) TAGSIZE,

tag ``t`` in column ``t % COLS`` and row ``t // COLS``, its corners ``(0, 0), (s, 0), (s, s),
(0, s)`` at ids ``b, b + 1, b + 2 COLS + 1, b + 2 COLS`` with
``b = (t // COLS) 4 COLS + (t % COLS) 2``. As Kalibr prints it (``kalibr_create_target_pdf``:
tag ``n_cols y + x`` at ``(x, y) (1 + SPACING) TAGSIZE``, y up the page) tag 0 is at the
bottom left of the sheet, X to the right and Y up: the board's Z axis points out of the
printed side, towards the camera (the other way round from the chessboards and ChArUco boards
of planecal, whose Z points into the board). On the sheet each tag is OpenCV's
``DICT_APRILTAG_36h11`` marker turned by 180 degrees (Kalibr's ``rotation=2``): OpenCV's tag
corners 0, 1, 2, 3 are Kalibr's ``(s, 0), (0, 0), (0, s), (s, s)``.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from functools import cached_property

import cv2
import numpy as np

from .._errors import InputError
from .boards import detect_aprilgrid
from .charuco import parse_length
from .layout import CellGrid, Pattern
from .refine import sample

__all__ = ["AprilGridTarget", "parse_aprilgrid"]

_SYNTAX = "aprilgrid:COLSxROWS:TAGSIZE:SPACING, e.g. aprilgrid:6x6:88mm:0.3"
_N_36H11 = 587


@dataclass(frozen=True)
class AprilGridTarget:
    """Kalibr's AprilGrid (see the module docstring).

    Attributes
    ----------
    tag_cols, tag_rows
        Tags along X and Y.
    tag_size
        Tag side (outer edge of the black border) in ``unit``.
    spacing
        Gap between tags / tag side (Kalibr's ``tagSpacing``).
    unit
        Length unit or None.
    """

    tag_cols: int
    tag_rows: int
    tag_size: float
    spacing: float
    unit: str | None = None

    kind = "aprilgrid"
    has_unique_order = True
    #: the board's Z axis points out of the printed side (Kalibr's frame)
    printed_side = 1

    def __post_init__(self) -> None:
        for name in ("tag_cols", "tag_rows"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 1:
                raise InputError(f"AprilGrid: {name} must be a positive integer, got {v!r}", hint=_SYNTAX)
        if self.tag_cols * self.tag_rows < 2:
            raise InputError("AprilGrid: needs at least 2 tags", hint=_SYNTAX)
        if self.tag_cols * self.tag_rows > _N_36H11:
            raise InputError(f"AprilGrid: {self.tag_cols * self.tag_rows} tags, but the family 36h11 has {_N_36H11}")
        if not (math.isfinite(self.tag_size) and self.tag_size > 0):
            raise InputError(f"AprilGrid: tag size must be positive, got {self.tag_size!r}", hint=_SYNTAX)
        if not (math.isfinite(self.spacing) and 0 < self.spacing <= 1):
            raise InputError(f"AprilGrid: spacing (gap / tag size) must be in (0, 1], got {self.spacing!r}",
                             hint="Kalibr's tagSpacing, e.g. 0.3 for a 26.4 mm gap between 88 mm tags")

    # ------------------------------------------------------------------ description
    @property
    def spec(self) -> str:
        return f"aprilgrid:{self.tag_cols}x{self.tag_rows}:{self.tag_size:.15g}{self.unit or ''}:{self.spacing:.15g}"

    def __str__(self) -> str:
        return self.spec

    @property
    def size(self) -> float:
        """Tag side (as :attr:`Target.size`)."""
        return self.tag_size

    @property
    def cols(self) -> int:
        """Points per row of Kalibr's grid (``2 COLS``)."""
        return 2 * self.tag_cols

    @property
    def rows(self) -> int:
        """Rows of Kalibr's grid (``2 ROWS``)."""
        return 2 * self.tag_rows

    @property
    def n_tags(self) -> int:
        return self.tag_cols * self.tag_rows

    @property
    def n_points(self) -> int:
        return 4 * self.n_tags

    @property
    def x_extent(self) -> float:
        """Half width of the clean X-junction at a tag corner: the smaller of the 2-bit tag border
        and the corner square."""
        return min(0.2, self.spacing) * self.tag_size

    def object_points(self) -> np.ndarray:
        """(N, 3) Kalibr's ``createGridPoints``: point ``r (2 COLS) + c`` (module docstring)."""
        r, c = np.divmod(np.arange(self.n_points), self.cols)
        pitch = (1 + self.spacing) * self.tag_size
        x = (c // 2) * pitch + (c % 2) * self.tag_size
        y = (r // 2) * pitch + (r % 2) * self.tag_size
        return np.stack([x, y, np.zeros_like(x, dtype=np.float64)], 1).astype(np.float64)

    def tag_corner_ids(self) -> np.ndarray:
        """(T, 4) Kalibr point ids of OpenCV's tag corners 0, 1, 2, 3 (at ``(s,0), (0,0), (0,s), (s,s)``)."""
        t = np.arange(self.n_tags)
        b = (t // self.tag_cols) * self.cols * 2 + (t % self.tag_cols) * 2
        return np.stack([b + 1, b, b + self.cols, b + self.cols + 1], axis=1)

    def rows_and_columns(self, *, min_points: int = 3) -> list[np.ndarray]:
        """Point ids on each straight row, then each column of Kalibr's grid."""
        idx = np.arange(self.n_points).reshape(self.rows, self.cols)
        lines = [idx[i] for i in range(self.rows)] + [idx[:, j] for j in range(self.cols)]
        return [ln.astype(np.int64) for ln in lines if len(ln) >= min_points]

    # ------------------------------------------------------------------ tags
    @cached_property
    def _bits(self) -> np.ndarray:
        """(T, 10, 10) dark cells of every tag in board orientation (row along +Y, column along +X)."""
        dic = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
        out = np.zeros((self.n_tags, 10, 10), dtype=bool)
        for t in range(self.n_tags):
            img = cv2.aruco.generateImageMarker(dic, t, 10, borderBits=2)
            out[t] = (img < 128)[:, ::-1]  # marker column mx -> board X = x0 + s (1 - mx)
        return out

    def tag_origins(self) -> np.ndarray:
        """(T, 2) board XY of every tag's corner ``(0, 0)``."""
        t = np.arange(self.n_tags)
        pitch = (1 + self.spacing) * self.tag_size
        return np.stack([(t % self.tag_cols) * pitch, (t // self.tag_cols) * pitch], 1).astype(np.float64)

    def pattern(self) -> Pattern:
        """Tags and corner squares (margin: one corner square beyond the outer corner squares)."""
        s, g = float(self.tag_size), float(self.spacing * self.tag_size)
        org = self.tag_origins()
        grids = [CellGrid((x, y), (s / 10, s / 10), self._bits[t]) for t, (x, y) in enumerate(org)]
        cx = np.unique(np.r_[org[:, 0] - g, org[:, 0] + s])
        cy = np.unique(np.r_[org[:, 1] - g, org[:, 1] + s])
        for x in cx:
            for y in cy:
                grids.append(CellGrid((float(x), float(y)), (g, g), np.ones((1, 1), bool)))
        x1 = org[:, 0].max() + s + g
        y1 = org[:, 1].max() + s + g
        return Pattern(grids, sheet=(-2 * g, -2 * g, x1 + g, y1 + g))

    def decodes(self, gray: np.ndarray, tag: int, quad_uv: np.ndarray) -> bool:
        """Whether the image inside the quad ``quad_uv (4, 2)`` (OpenCV corner order) shows tag ``tag``.

        The 10 x 10 cells are sampled at their centres through the quad's homography and
        thresholded half-way between the border's and the gap's grey levels; at most 8 of the
        36 data bits and 10 of the 64 border cells may differ. The id is not decoded here: the
        place of the tag is predicted by its neighbours; this checks that the tag is there
        (a random pattern matches 36 bits with at most 8 errors with probability 5e-4; an
        occluded or cut tag does not match).
        """
        s = float(self.tag_size)
        obj = self.object_points()[self.tag_corner_ids()[tag], :2]
        H = cv2.getPerspectiveTransform(obj.astype(np.float32), np.asarray(quad_uv, np.float32)).astype(np.float64)
        o = self.tag_origins()[tag]
        c = (np.arange(10) + 0.5) / 10 * s
        X, Y = np.meshgrid(o[0] + c, o[1] + c)  # rows along +Y, columns along +X
        gap = 0.5 * self.spacing * s
        mid = o + 0.5 * s
        ring = np.array([[mid[0], o[1] - gap], [mid[0], o[1] + s + gap],
                         [o[0] - gap, mid[1]], [o[0] + s + gap, mid[1]]])
        pts = np.concatenate([np.stack([X.ravel(), Y.ravel()], 1), ring])
        h = np.concatenate([pts, np.ones((len(pts), 1))], 1) @ H.T
        uv = h[:, :2] / h[:, 2:3]
        val = sample(gray.astype(np.float64), uv)
        cells, white = val[:100].reshape(10, 10), val[100:]
        if not np.isfinite(cells).all():
            return False
        bits = self._bits[tag]
        border = np.ones((10, 10), bool)
        border[2:8, 2:8] = False
        black = float(np.median(cells[border]))
        wl = float(np.nanmedian(white)) if np.isfinite(white).any() else float(cells[~bits].mean())
        if not wl - black > 10:
            return False
        dark = cells < 0.5 * (black + wl)
        wrong = dark != bits
        return bool(wrong[~border].sum() <= 8 and wrong[border].sum() <= 10)

    # ------------------------------------------------------------------ detection
    def detect(self, gray: np.ndarray):
        """Find the grid's corners in an 8-bit grey image: ``(points, ids, method)`` or ``(None, None, reason)``."""
        return detect_aprilgrid(self, gray)


def parse_aprilgrid(spec: str) -> AprilGridTarget:
    """Parse ``aprilgrid:COLSxROWS:TAGSIZE:SPACING`` (see the module docstring)."""
    parts = [p.strip() for p in spec.split(":")]
    if len(parts) != 4 or parts[0].lower() != "aprilgrid":
        raise InputError(f"target {spec!r} does not follow the syntax {_SYNTAX}",
                         hint="give the tag counts, the tag size and the spacing ratio")
    m = re.fullmatch(r"([0-9]+)\s*[xX]\s*([0-9]+)", parts[1])
    if m is None:
        raise InputError(f"target {spec!r}: bad grid size {parts[1]!r} (expected COLSxROWS tags, e.g. 6x6)",
                         hint=_SYNTAX)
    size, unit = parse_length(parts[2], "tag size", spec)
    try:
        spacing = float(parts[3])
    except ValueError:
        raise InputError(f"target {spec!r}: spacing {parts[3]!r} is not a number (gap / tag size, e.g. 0.3)",
                         hint=_SYNTAX) from None
    try:
        return AprilGridTarget(int(m[1]), int(m[2]), size, spacing, unit)
    except InputError as exc:
        raise InputError(f"target {spec!r}: {exc.message}", exc.hint) from None
