"""Detection of chessboards and circle grids in images, with a physically fixed point order.

Pixel convention (CONVENTIONS.md §1): the centre of the top-left pixel is ``(0, 0)``. OpenCV's
corner and circle coordinates follow it; the tests check this twice: corners detected on
boards rendered in that convention (5 x 5 samples per pixel) have a mean error below 0.004 px
in ``u`` and ``v`` (RMS 0.03 px), and detecting on an image turned by 180 degrees and mapping
back with ``(u, v) -> (W - 1 - u, H - 1 - v)`` returns the same points to 1e-3 px (a half-pixel
offset of the convention would show there as a 1 px shift).

Chessboards (``chessboard:COLSxROWS``, inner corners) are tried in this order:

1. ``cv2.findChessboardCornersSB`` with ``CALIB_CB_ACCURACY | CALIB_CB_NORMALIZE_IMAGE``;
2. the same on the image reduced to half size by 2x2 averaging (corners mapped back by
   ``u = 2 u' + 1/2``, exact in the pixel-centre convention);
3. the classic ``cv2.findChessboardCorners`` (adaptive threshold, normalised image).

On the 26 OpenCV stereo images, SB finds all boards with these flags (0.15 s per image); with
no flags it misses 4, and adding ``CALIB_CB_EXHAUSTIVE`` misses 1 (right09) and doubles the
time spent on an image without the board (0.6 s instead of 0.3 s), so it is not used.

The corners are then refined with ``cv2.cornerSubPix`` (``refine=True``, the default; always
after 2 and 3) with a half window ``w = round(0.25 d)`` clipped to [2, 15], ``d`` the smallest
distance between neighbouring corners, so the ``(2w+1)``-pixel window reaches no other corner. A
corner that would move more than ``w`` keeps its unrefined position (and then usually fails
the corner check below). On the 13 left OpenCV images this refinement lowers the RMS of an
OpenCV calibration (5 distortion terms) from 0.256 to 0.184 px: SB's corners next to the
board's left and right edges, where the white margin is narrow, are off by up to 1.4 px. On
rendered boards (tests) the refined corners have an RMS error of 0.03 px, SB's own 0.09 px.

Circle grids use ``cv2.findCirclesGrid`` with ``CALIB_CB_SYMMETRIC_GRID`` (``circles``) or
``CALIB_CB_ASYMMETRIC_GRID`` (``acircles``), then with ``CALIB_CB_CLUSTERING``, then with a blob
detector accepting blob areas from 9 px to ``W H / N``, then on the inverted image (light
circles on a dark ground). The centres are the blob centres (not refined).

Every candidate grid must be the *whole* pattern: OpenCV returns a sub-grid of a larger board
when the pattern size is too small (``findChessboardCornersSB`` finds 8x5 or 3x3 corners on a
9x6 board, ``findCirclesGrid`` finds 9x8 or 5x5 circles on a 10x8 grid). The grid is extended
by one step on each side through the homography fitted to the detected points; if the pattern
continues there (chessboard: the squares beyond the border alternate in colour like the
board; circles: there are circles at the predicted places) the candidate is rejected.

Point order. OpenCV returns the points row by row in the order of
:meth:`Target.object_points`, but which end of the board comes first follows the image, and
for symmetric circle grids the order is sometimes mirrored. First the order is made
right-handed (:func:`_right_handed`: the board axes turn like the image axes, so the board
frame's Z axis points away from the camera in every view). Then, for chessboards with
``cols + rows`` odd (e.g. 9x6: 10 x 7 squares), where a 180-degree turn swaps the colours of the
board's corner squares, :func:`detect` reverses the order when needed so that the board-corner
square diagonally outside the first corner is the **light** one (the colour is measured on all
interior squares). This is the order ``findChessboardCornersSB`` itself returns (checked on
rendered 9x6, 8x5, 7x4, 6x9, 5x4 and 4x3 boards turned by 0, 69, 90 and 180 degrees, and on the
26 OpenCV images); the classic detector's order follows the image and is reversed when needed.
Every camera then numbers the corners alike. For asymmetric grids with an odd number of rows
OpenCV's order is physical already. For the other patterns (symmetric circle grids,
chessboards with ``cols + rows`` even, acircles with even ``rows``) the order cannot be tied
to the board from one image: ``Detection.canonical`` is False and the order (up to the
handedness fix) is OpenCV's, so two cameras of a rig may number the points differently.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from .._errors import DetectionError, InputError
from ..geometry.homography import apply_homography, estimate_homographies
from ..observations import Observations, View
from .refine import fit_xcorners
from .refine import sample as _sample
from .refine import x_corner_harmonics as _x_corner_harmonics
from .refine import x_corner_ok as _x_corner_ok
from .target import Target, parse_target

__all__ = ["Detection", "ImageScan", "detect", "scan_images", "detect_images"]

_SB_FLAGS = cv2.CALIB_CB_ACCURACY | cv2.CALIB_CB_NORMALIZE_IMAGE
_CLASSIC_FLAGS = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
_SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 40, 1e-3)
# side scores (1 = exactly like the pattern, 0 = plain ground) above which a pattern continues
_CIRCLES_CONTINUE = 0.7
_DETECTORS = ("auto", "sb", "classic")


@dataclass(frozen=True)
class Detection:
    """Result of :func:`detect` on one image.

    Attributes
    ----------
    points
        (N, 2) float64 pixels in the order of :meth:`Target.object_points`, or None if the
        target was not found.
    method
        The detector that found it, e.g. ``"findChessboardCornersSB"``, or None.
    reason
        Why the target was not found (None if found).
    canonical
        True if the order is tied to the physical board (the same in every image and camera).
    flipped
        True if OpenCV's order was turned by 180 degrees (reversed) to reach the canonical order.
    mirrored
        True if OpenCV's order was mirrored to make the board frame right-handed (see
        :func:`_right_handed`).
    subpix_window
        Half window ``w`` of the ``cornerSubPix`` refinement (chessboards), or None.
    ids
        (N,) point ids (indices into ``target.object_points()``) of the boards with identified
        points (ChArUco, AprilGrid: any subset of the board), or None: all points, in order.
    """

    points: np.ndarray | None
    method: str | None = None
    reason: str | None = None
    canonical: bool = False
    flipped: bool = False
    mirrored: bool = False
    subpix_window: int | None = None
    ids: np.ndarray | None = None

    @property
    def found(self) -> bool:
        return self.points is not None


# ----------------------------------------------------------------------------- images
def _as_gray(image: np.ndarray) -> np.ndarray:
    """8-bit single-channel image (BGR/BGRA converted to grey; other dtypes rescaled min..max)."""
    if not isinstance(image, np.ndarray):
        raise InputError(f"image must be a numpy array, got {type(image).__name__}")
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[:, :, 0]
    if image.ndim == 3 and image.shape[2] in (3, 4):
        if image.dtype != np.uint8:
            image = _to_uint8(image)
        code = cv2.COLOR_BGR2GRAY if image.shape[2] == 3 else cv2.COLOR_BGRA2GRAY
        image = cv2.cvtColor(image, code)
    if image.ndim != 2:
        raise InputError(f"image must be (H, W) grey or (H, W, 3) BGR, got shape {image.shape}")
    if min(image.shape) < 8:
        raise InputError(f"image of shape {image.shape} is too small")
    if image.dtype != np.uint8:
        image = _to_uint8(image)
    return np.ascontiguousarray(image)


def _to_uint8(image: np.ndarray) -> np.ndarray:
    if image.dtype == bool or not np.issubdtype(image.dtype, np.number):
        raise InputError(f"image must be numeric, got dtype {image.dtype}")
    a = image.astype(np.float64)
    if not np.isfinite(a).all():
        raise InputError("image has non-finite pixel values")
    lo, hi = float(a.min()), float(a.max())
    scale = 255.0 / (hi - lo) if hi > lo else 0.0
    return np.round((a - lo) * scale).astype(np.uint8)


def _patch_means(gray: np.ndarray, H: np.ndarray, centres: np.ndarray, radius: float) -> np.ndarray:
    """Mean grey value of small board-plane patches mapped into the image.

    ``centres (M, 2)`` board XY, ``radius`` board units; 9 samples per patch; NaN if a sample
    falls outside the image.
    """
    o = np.array([-1.0, 0.0, 1.0]) * radius
    off = np.stack(np.meshgrid(o, o), axis=-1).reshape(-1, 2)
    pts = centres[:, None, :] + off[None]
    uv = apply_homography(H, pts.reshape(-1, 2)).reshape(pts.shape)
    return _sample(gray, uv).mean(axis=1)


# ----------------------------------------------------------------------------- whole-pattern check
def _fit_board_homography(target: Target, pts: np.ndarray) -> np.ndarray:
    fit = estimate_homographies(target.object_points()[:, :2], pts, refine=False)
    return fit.H[0] if fit.H.ndim == 3 else fit.H


def _right_handed(pts: np.ndarray, target: Target) -> tuple[np.ndarray, bool]:
    """Points reordered, if needed, so that the board axes turn like the image axes.

    A printed target is always seen from its printed side, so in every image the board X axis
    (along a row) turns to the Y axis (down the columns) in the same sense as ``u`` turns to
    ``v``: ``ex_u ey_v - ex_v ey_u > 0``. Then the board frame's Z axis points away from the
    camera, as the camera's own z axis does. OpenCV returns mirrored orders for symmetric circle
    grids at some rotations; a mirror is undone by reversing every row (chessboards, symmetric
    grids) or the order of the rows (asymmetric grids, whose only mirror symmetry, for an odd
    number of rows, maps row ``i`` to ``rows - 1 - i``). Returns ``(points, mirrored)``.
    """
    q = pts.reshape(target.rows, target.cols, 2)
    ex = q[:-1, 1:] - q[:-1, :-1]
    ey = q[1:, :-1] - q[:-1, :-1]
    if np.sum(ex[..., 0] * ey[..., 1] - ex[..., 1] * ey[..., 0]) > 0:
        return pts, False
    if target.kind == "acircles":
        if target.rows % 2 == 0:
            return pts, False  # no mirror symmetry: cannot occur for a consistent detection
        return q[::-1].reshape(-1, 2).copy(), True
    return q[:, ::-1].reshape(-1, 2).copy(), True


def _irregular(pts: np.ndarray, target: Target) -> str | None:
    """Why the points do not form the target's grid in the image (None if they do).

    Every grid cell (points ``(i, j), (i, j+1), (i+1, j)``) must turn the same way, and the
    second difference of consecutive points along every straight row and column must stay
    below half their mean spacing (that allows consecutive spacings to differ by a factor 1.6
    through perspective; OpenCV's SB detector sometimes returns scattered corners for small
    pattern sizes).
    """
    q = pts.reshape(target.rows, target.cols, 2)
    ex = q[:-1, 1:] - q[:-1, :-1]
    ey = q[1:, :-1] - q[:-1, :-1]
    turn = ex[..., 0] * ey[..., 1] - ex[..., 1] * ey[..., 0]
    if not (np.all(turn > 0) or np.all(turn < 0)):
        return "the points do not form a grid (cells folded over)"
    # straight lines: rows, and columns (acircles: every other row, the columns zig-zag)
    lines = [(q, 1)] + ([(q[0::2], 0), (q[1::2], 0)] if target.kind == "acircles" else [(q, 0)])
    for g, axis in lines:
        if g.shape[axis] < 3:
            continue
        a = np.take(g, np.arange(g.shape[axis] - 2), axis=axis)
        b = np.take(g, np.arange(1, g.shape[axis] - 1), axis=axis)
        c = np.take(g, np.arange(2, g.shape[axis]), axis=axis)
        second = np.linalg.norm(a - 2 * b + c, axis=-1)
        half_span = 0.5 * np.linalg.norm(c - a, axis=-1)
        if np.any(second > 0.5 * half_span):
            return "the points do not form a grid (uneven spacing)"
    return None


def _ring(target: Target) -> dict[str, np.ndarray]:
    """Board XY of the points one grid step beyond each side (the next row or column)."""
    c, r, s = target.cols, target.rows, target.size

    def at(ii, jj):
        x = (2 * jj + ii % 2) if target.kind == "acircles" else jj
        return np.stack([x * s, ii * s], axis=1).astype(np.float64)

    return {
        "top": at(np.full(c, -1), np.arange(c)),
        "bottom": at(np.full(c, r), np.arange(c)),
        "left": at(np.arange(r), np.full(r, -1)),
        "right": at(np.arange(r), np.full(r, c)),
    }


def _board_axes(H: np.ndarray, s: float):
    """``axes(xy) -> (ex, ey)``: image vectors of one square along board X and Y at board points ``xy``."""

    def axes(xy):
        ex = apply_homography(H, xy + [0.5 * s, 0]) - apply_homography(H, xy - [0.5 * s, 0])
        ey = apply_homography(H, xy + [0, 0.5 * s]) - apply_homography(H, xy - [0, 0.5 * s])
        return ex, ey

    return axes


def _x_corners(gray: np.ndarray, target: Target, pts: np.ndarray) -> np.ndarray:
    """Per point: an X-corner by the test of :func:`_check_chessboard` (False where unmeasurable)."""
    H = _fit_board_homography(target, pts)
    hh = _x_corner_harmonics(gray, pts, *_board_axes(H, target.size)(target.object_points()[:, :2]))
    ok = np.isfinite(hh).all(axis=1)
    out = np.zeros(len(pts), bool)
    if ok.any():
        local = _local_reference(hh[:, 1], target)
        out[ok] = _x_corner_ok(hh[ok], local[ok])
    return out


def _local_reference(h2: np.ndarray, target: Target, half: int = 2) -> np.ndarray:
    """Median second harmonic over each corner's ``(2 half + 1)^2`` grid neighbourhood.

    The harmonics are sampled at a fixed fraction of the local square, so where the squares are
    only a few pixels wide (a board turned far away, the image border under barrel distortion)
    blur lowers them: on rendered boards ``|h2|`` follows the local square size with a
    correlation of 0.99. Compared with its neighbours, of about the same size and blur, a
    corner's strength test scales with the local square size.
    """
    g = np.pad(h2.reshape(target.rows, target.cols), half, constant_values=np.nan)
    win = np.stack([g[i : i + target.rows, j : j + target.cols] for i in range(2 * half + 1)
                    for j in range(2 * half + 1)])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmedian(win, axis=0).ravel()


def _check_chessboard(gray: np.ndarray, target: Target, pts: np.ndarray, window: int) -> str | None:
    """Why ``pts`` are not the whole chessboard (None if they are).

    1. the points form a grid (:func:`_irregular`);
    2. every point is an X-corner (:func:`_x_corner_harmonics`, strength measured against the
       corner's grid neighbours, :func:`_local_reference`, so that the test scales with the
       local square size): OpenCV's SB detector sometimes returns grids that take in board edges
       or stripes on clothing;
    3. the grid is not part of a larger board: the next row of corners beyond each side is
       predicted through the homography of the detected corners, refined with
       ``cornerSubPix``, and must not be X-corners (on a whole board those places lie on the
       board's edge).
    """
    bad = _irregular(pts, target)
    if bad is not None:
        return bad
    H = _fit_board_homography(target, pts)
    axes = _board_axes(H, target.size)
    hh = _x_corner_harmonics(gray, pts, *axes(target.object_points()[:, :2]))
    ok = np.isfinite(hh).all(axis=1)
    ref = float(np.median(hh[ok, 1])) if ok.any() else 0.0
    if ref <= 0:
        return "no contrast at the corners"
    local = _local_reference(hh[:, 1], target)
    n_bad = int((~_x_corner_ok(hh[ok], local[ok])).sum())
    if n_bad:
        return f"{n_bad} of the points are not chessboard corners"
    h, w = gray.shape
    for name, xy in _ring(target).items():
        uv = apply_homography(H, xy)
        inside = np.all((uv >= window + 1) & (uv <= np.array([w, h]) - window - 2), axis=1)
        if inside.sum() < 2:
            continue
        start = np.ascontiguousarray(uv[inside].reshape(-1, 1, 2), dtype=np.float32)
        ref_uv = cv2.cornerSubPix(gray, start, (window, window), (-1, -1), _SUBPIX_CRITERIA).reshape(-1, 2)
        ref_uv = ref_uv.astype(np.float64)
        far = np.linalg.norm(ref_uv - uv[inside], axis=1) > window
        ref_uv[far] = uv[inside][far]
        ex, ey = axes(xy[inside])
        hh = _x_corner_harmonics(gray, ref_uv, ex, ey)
        ok = np.isfinite(hh).all(axis=1)
        if ok.sum() >= 2 and _x_corner_ok(hh[ok], ref).mean() >= 0.5:
            return f"found {target.cols}x{target.rows} corners of a larger board (it continues beyond the {name} side)"
    return None


def _circles_continue(gray: np.ndarray, target: Target, pts: np.ndarray) -> str | None:
    """Side beyond which there are more circles (a sub-grid was found), else None."""
    H = _fit_board_homography(target, pts)
    s = target.size
    # circle grids: a circle is dark at its centre and has light ground at the empty places
    # of the lattice next to it (symmetric: the 4 cell centres at (+-s/2, +-s/2); asymmetric:
    # the 4 places at (+-s, 0), (0, +-s)); the darkest of the 4 counts, so that dark background
    # beyond the sheet is not taken for circles.
    if target.kind == "circles":
        around = np.array([[0.5, 0.5], [0.5, -0.5], [-0.5, 0.5], [-0.5, -0.5]]) * s
    else:
        around = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]]) * s

    def levels(xy):
        centre = _patch_means(gray, H, xy, 0.1 * s)
        ring_ = (xy[:, None, :] + around[None]).reshape(-1, 2)
        g4 = _patch_means(gray, H, ring_, 0.1 * s).reshape(len(xy), 4)
        seen = np.isfinite(g4)
        ground = np.where(seen.any(axis=1), np.where(seen, g4, np.inf).min(axis=1), np.nan)
        return centre, ground

    obj = target.object_points()[:, :2]
    centre0, ground0 = (np.nanmedian(x) for x in levels(obj))
    depth = ground0 - centre0
    if not np.isfinite(depth) or abs(depth) < 1.0:
        return None

    for name, pos in _ring(target).items():
        centre, ground = levels(pos)
        dark = (ground0 - centre) / depth
        light = (ground - centre0) / depth
        score = np.where(np.isfinite(light), np.minimum(dark, light), dark)  # ground outside the image
        ok = np.isfinite(score)
        if ok.sum() >= 2 and np.median(score[ok]) > _CIRCLES_CONTINUE:
            return name
    return None


# ----------------------------------------------------------------------------- chessboards
def _min_spacing(pts: np.ndarray, target: Target) -> float:
    q = pts.reshape(target.rows, target.cols, 2)
    d1 = np.linalg.norm(np.diff(q, axis=0), axis=2).min()
    d2 = np.linalg.norm(np.diff(q, axis=1), axis=2).min()
    return float(min(d1, d2))


def _window(pts: np.ndarray, target: Target) -> int:
    """Half window of ``cornerSubPix``: a quarter of the smallest corner spacing, in [2, 15]."""
    return int(np.clip(round(0.25 * _min_spacing(pts, target)), 2, 15))


def _subpix(gray: np.ndarray, pts: np.ndarray, target: Target) -> tuple[np.ndarray, int]:
    """``cornerSubPix`` (half window ``w``), then the edge-model fit of :mod:`planecal.targets.refine`.

    The local square (image vectors along the board's X and Y) of every corner comes from its
    grid neighbours; the fit's window is 0.4 of it (at most 12 px). A corner whose fit from the
    ``cornerSubPix`` position fails is fitted from the detector's position; if that fails too it
    keeps its ``cornerSubPix`` position.
    """
    w = _window(pts, target)
    start = np.ascontiguousarray(pts.reshape(-1, 1, 2), dtype=np.float32)
    ref = cv2.cornerSubPix(gray, start.copy(), (w, w), (-1, -1), _SUBPIX_CRITERIA).reshape(-1, 2)
    ref = ref.astype(np.float64)
    moved = np.linalg.norm(ref - pts, axis=1) > w  # left its window: keep the start (then checked)
    ref[moved] = pts[moved]
    q = ref.reshape(target.rows, target.cols, 2)
    ex = np.gradient(q, axis=1).reshape(-1, 2)
    ey = np.gradient(q, axis=0).reshape(-1, 2)
    fit, ok, _ = fit_xcorners(gray, ref, ex, ey)
    if not ok.all():
        # cornerSubPix can leave a small, blurred junction (its window holds the neighbouring
        # edges); fit those from the detector's own position instead
        bad = np.flatnonzero(~ok)
        fit2, ok2, _ = fit_xcorners(gray, pts[bad], ex[bad], ey[bad])
        fit[bad[ok2]] = fit2[ok2]
        ok[bad[ok2]] = True
    ref[ok] = fit[ok]
    return ref, w


def _dark_first(gray: np.ndarray, pts: np.ndarray, target: Target) -> bool | None:
    """Whether the squares of corner 0's colour class are the dark ones (None: undecided).

    Interior square with top-left corner ``(i, j)`` has class ``(i + j) mod 2``; class 0 holds
    the square diagonally inside corner 0, which has the colour of the board-corner square
    diagonally outside it. Each square is sampled at 9 points bilinear in its four corners.
    """
    q = pts.reshape(target.rows, target.cols, 2)
    c00, c01, c10, c11 = q[:-1, :-1], q[:-1, 1:], q[1:, :-1], q[1:, 1:]
    t = np.array([0.3, 0.5, 0.7])
    su, sv = (x.ravel()[:, None] for x in np.meshgrid(t, t))  # (9, 1) bilinear weights
    uv = (
        (1 - su) * (1 - sv) * c00[..., None, :]
        + su * (1 - sv) * c01[..., None, :]
        + (1 - su) * sv * c10[..., None, :]
        + su * sv * c11[..., None, :]
    )  # (rows-1, cols-1, 9, 2)
    m = np.nanmean(_sample(gray, uv), axis=-1)
    ii, jj = np.meshgrid(np.arange(target.rows - 1), np.arange(target.cols - 1), indexing="ij")
    cls = (ii + jj) % 2
    m0, m1 = m[cls == 0], m[cls == 1]
    med0, med1 = np.nanmedian(m0), np.nanmedian(m1)
    if not (np.isfinite(med0) and np.isfinite(med1)) or abs(med0 - med1) < 5.0:
        return None
    thr = 0.5 * (med0 + med1)
    dark0 = med0 < med1
    right = np.concatenate([(m0 < thr) == dark0, (m1 > thr) == dark0])
    if right.mean() < 0.9:
        return None
    return bool(dark0)


def _sb(gray: np.ndarray, target: Target) -> np.ndarray | None:
    ok, c = cv2.findChessboardCornersSB(gray, target.pattern_size, flags=_SB_FLAGS)
    return c.reshape(-1, 2).astype(np.float64) if ok else None


def _half_scale_sb(gray: np.ndarray, target: Target) -> np.ndarray | None:
    """SB on the image reduced by 2x2 averaging; pixel centre ``u'`` of the small image is ``2 u' + 1/2``."""
    h2, w2 = gray.shape[0] // 2, gray.shape[1] // 2
    half = cv2.resize(gray[: 2 * h2, : 2 * w2], (w2, h2), interpolation=cv2.INTER_AREA)
    p = _sb(half, target)
    return None if p is None else 2.0 * p + 0.5


def _classic(gray: np.ndarray, target: Target) -> np.ndarray | None:
    ok, c = cv2.findChessboardCorners(gray, target.pattern_size, flags=_CLASSIC_FLAGS)
    return c.reshape(-1, 2).astype(np.float64) if ok else None


def _chessboard_attempts(detector: str):
    """``(name, find(gray, target) -> corners or None, needs_refinement)`` in the order tried."""
    sb = [("findChessboardCornersSB", _sb, False), ("findChessboardCornersSB (half scale)", _half_scale_sb, True)]
    classic = [("findChessboardCorners", _classic, True)]
    return {"auto": sb + classic, "sb": sb, "classic": classic}[detector]


def _detect_chessboard(gray: np.ndarray, target: Target, refine: bool, detector: str) -> Detection:
    tried, rejected = [], []
    for name, find, must_refine in _chessboard_attempts(detector):
        tried.append(name)
        pts = find(gray, target)
        if pts is None:
            continue
        window = None
        if refine or must_refine:
            raw = pts
            pts, window = _subpix(gray, pts, target)
            if _irregular(pts, target) is None and _irregular(raw, target) is None:
                # a refinement that spoils a junction (a few pixels wide, blurred) is undone there
                undo = ~_x_corners(gray, target, pts) & _x_corners(gray, target, raw)
                pts[undo] = raw[undo]
        bad = _check_chessboard(gray, target, pts, window or _window(pts, target))
        if bad is not None:
            rejected.append(f"{name}: {bad}")
            continue
        pts, mirrored = _right_handed(pts, target)
        canonical, flipped = False, False
        if target.has_unique_order:
            dark0 = _dark_first(gray, pts, target)
            if dark0 is not None:
                canonical, flipped = True, dark0
                if flipped:
                    pts = pts[::-1].copy()
        return Detection(pts, name, None, canonical, flipped, mirrored, window)
    reason = f"chessboard of {target.cols}x{target.rows} inner corners not found (tried {', '.join(tried)})"
    if rejected:
        reason += "; " + "; ".join(rejected)
    return Detection(None, None, reason)


# ----------------------------------------------------------------------------- circle grids
def _wide_blob_detector(gray: np.ndarray, target: Target):
    p = cv2.SimpleBlobDetector_Params()
    p.minArea = 9.0
    p.maxArea = float(gray.shape[0] * gray.shape[1]) / target.n_points
    return cv2.SimpleBlobDetector_create(p)


def _circle_attempts(gray: np.ndarray, target: Target):
    grid = cv2.CALIB_CB_SYMMETRIC_GRID if target.kind == "circles" else cv2.CALIB_CB_ASYMMETRIC_GRID
    size = target.pattern_size

    def run(img, flags, blob=None):
        if blob is None:
            ok, c = cv2.findCirclesGrid(img, size, flags=flags)
        else:
            ok, c = cv2.findCirclesGrid(img, size, flags=flags, blobDetector=blob)
        return c.reshape(-1, 2).astype(np.float64) if ok else None

    yield "findCirclesGrid", gray, run(gray, grid)
    yield "findCirclesGrid (clustering)", gray, run(gray, grid | cv2.CALIB_CB_CLUSTERING)
    wide = _wide_blob_detector(gray, target)
    yield "findCirclesGrid (wide blob sizes)", gray, run(gray, grid, wide)
    inv = 255 - gray
    yield "findCirclesGrid (inverted image)", inv, run(inv, grid)
    yield "findCirclesGrid (inverted image, clustering)", inv, run(inv, grid | cv2.CALIB_CB_CLUSTERING)


def _detect_circles(gray: np.ndarray, target: Target) -> Detection:
    tried, rejected = [], []
    for name, img, pts in _circle_attempts(gray, target):
        tried.append(name)
        if pts is None:
            continue
        bad = _irregular(pts, target)
        if bad is not None:
            rejected.append(f"{name}: {bad}")
            continue
        side = _circles_continue(img, target, pts)
        if side is not None:
            rejected.append(f"{name} found {target.cols}x{target.rows} circles of a larger grid (it continues "
                            f"beyond the {side} side)")
            continue
        pts, mirrored = _right_handed(pts, target)
        return Detection(pts, name, None, target.has_unique_order, False, mirrored, None)
    what = "symmetric" if target.kind == "circles" else "asymmetric"
    reason = f"{what} circle grid of {target.cols}x{target.rows} not found (tried {', '.join(tried)})"
    if rejected:
        reason += "; " + "; ".join(rejected)
    return Detection(None, None, reason)


# ----------------------------------------------------------------------------- public API
def detect(image: np.ndarray, target: Target | str, *, refine: bool = True, detector: str = "auto") -> Detection:
    """Find ``target`` in one image.

    Parameters
    ----------
    image
        (H, W) grey or (H, W, 3) BGR image; 8-bit (other numeric types are rescaled from their
        min..max to 0..255).
    target
        A :class:`Target` or its description (``chessboard:9x6:30mm``).
    refine
        Refine chessboard corners with ``cv2.cornerSubPix`` (see the module docstring).
    detector
        Chessboards: ``"auto"`` (SB, then the classic detector), ``"sb"`` (only
        ``findChessboardCornersSB``, full and half scale) or ``"classic"`` (only
        ``findChessboardCorners``, always refined). Ignored for circle grids.

    Returns
    -------
    Detection
        ``points`` (N, 2) float64 pixels, (0, 0) = centre of the top-left pixel, in the order of
        ``target.object_points()``; or ``points=None`` with the ``reason``.
    """
    target = parse_target(target)
    if detector not in _DETECTORS:
        raise InputError(f"detector must be one of {', '.join(_DETECTORS)}, got {detector!r}")
    gray = _as_gray(image)
    if target.kind == "chessboard":
        return _detect_chessboard(gray, target, refine, detector)
    if target.kind in ("charuco", "aprilgrid"):
        return _detect_identified(gray, target)
    return _detect_circles(gray, target)


def _detect_identified(gray: np.ndarray, target) -> Detection:
    """ChArUco and AprilGrid (:mod:`planecal.targets.boards`): any subset of identified points."""
    pts, ids, what = target.detect(gray)
    if pts is None:
        return Detection(None, None, what)
    return Detection(pts, what, None, True, False, False, None, ids)


@dataclass
class ImageScan:
    """Detections in a list of image files (:func:`scan_images`).

    Attributes
    ----------
    target
        The target looked for.
    image_size
        ``(width, height)`` of the images (all equal), or None if none could be read.
    detections
        View name (file base name) -> :class:`Detection`, in input order. Unreadable files
        have ``points=None`` and the read error as ``reason``.
    paths
        View name -> file path.
    """

    target: Target
    image_size: tuple[int, int] | None
    detections: dict[str, Detection] = field(default_factory=dict)
    paths: dict[str, Path] = field(default_factory=dict)

    @property
    def found(self) -> list[str]:
        return [n for n, d in self.detections.items() if d.found]

    @property
    def skipped(self) -> dict[str, str]:
        """Name -> reason for every image without a detection."""
        return {n: d.reason or "not found" for n, d in self.detections.items() if not d.found}

    def observations(self, *, min_views: int = 3) -> Observations:
        """The detections as :class:`Observations` (float64 points, ``ids`` = point index).

        Raises
        ------
        DetectionError
            If the target was found in fewer than ``min_views`` images.
        """
        min_views = _check_min_views(min_views)
        if len(self.found) < min_views:
            raise _too_few(self, min_views)
        from ..solvers.single import view_problem

        obj = self.target.object_points()
        ids = np.arange(self.target.n_points, dtype=np.int64)
        views, degenerate = [], {}
        for n in self.found:
            d = self.detections[n]
            k = ids if d.ids is None else np.asarray(d.ids, dtype=np.int64)
            v = View(n, obj[k].copy(), d.points.copy(), k.copy())
            problem = view_problem(v)
            if problem is None:
                views.append(v)
            else:
                degenerate[n] = f"left out: {problem}"
        return Observations(
            self.image_size,
            views,
            target=self.target.spec,
            units=self.target.unit,
            skipped=list(self.skipped) + list(degenerate),
            skipped_reasons={**self.skipped, **degenerate},
        )


def _check_min_views(min_views) -> int:
    if isinstance(min_views, bool) or not isinstance(min_views, int | np.integer) or min_views < 1:
        raise InputError(f"min_views must be a positive integer, got {min_views!r}")
    return int(min_views)


def _read_gray(path: Path) -> tuple[np.ndarray | None, str | None]:
    """Grey 8-bit image as stored (EXIF orientation ignored), or None and the problem."""
    try:
        data = np.fromfile(path, dtype=np.uint8)
    except OSError as exc:
        return None, f"cannot be read ({exc.strerror or exc})"
    if data.size == 0:
        return None, "is an empty file"
    img = cv2.imdecode(data, cv2.IMREAD_GRAYSCALE | cv2.IMREAD_IGNORE_ORIENTATION)
    if img is None or img.size == 0:
        return None, "is not a readable image (corrupt or unsupported format)"
    return img, None


def _normalise_paths(paths) -> list[Path]:
    if isinstance(paths, str | os.PathLike):
        paths = [paths]
    out = [Path(p) for p in paths]
    if not out:
        raise InputError("no image files given", hint="pass the images, e.g. images/*.jpg")
    for p in out:
        if p.is_dir():
            raise InputError(f"{p} is a folder, not an image", hint=f"pass the image files, e.g. {p}/*.jpg")
        if not p.exists():
            raise InputError(f"image file {p} does not exist")
    seen: dict[str, Path] = {}
    for p in out:
        if p.name in seen:
            raise InputError(
                f"two images have the same file name {p.name!r}: {seen[p.name]} and {p}",
                hint="views are named by file name; rename one of them",
            )
        seen[p.name] = p
    return out


def scan_images(
    paths: Sequence[str | os.PathLike] | str | os.PathLike,
    target: Target | str,
    *,
    progress: Callable[[int, int, str, bool], None] | None = None,
    warn: Callable[[str], None] | None = None,
    refine: bool = True,
    detector: str = "auto",
) -> ImageScan:
    """Detect ``target`` in every image file; see :func:`detect_images` for the arguments.

    Returns every per-image :class:`Detection` (with the reasons of the failures), without
    requiring a minimum number of views.
    """
    target = parse_target(target)
    if detector not in _DETECTORS:
        raise InputError(f"detector must be one of {', '.join(_DETECTORS)}, got {detector!r}")
    files = _normalise_paths(paths)
    warn = warn if warn is not None else (lambda msg: warnings.warn(msg, UserWarning, stacklevel=3))
    scan = ImageScan(target, None)
    first: Path | None = None
    n = len(files)
    for k, path in enumerate(files):
        name = path.name
        scan.paths[name] = path
        gray, problem = _read_gray(path)
        if gray is None:
            warn(f"{path} {problem}; skipped")
            scan.detections[name] = Detection(None, None, f"unreadable: {problem}")
        else:
            size = (int(gray.shape[1]), int(gray.shape[0]))
            if scan.image_size is None:
                scan.image_size, first = size, path
            elif size != scan.image_size:
                raise InputError(
                    f"image {path} is {size[0]}x{size[1]} pixels but {first} is "
                    f"{scan.image_size[0]}x{scan.image_size[1]}",
                    hint="all images of one camera must have the same size; remove the odd file or "
                    "calibrate it separately",
                )
            scan.detections[name] = detect(gray, target, refine=refine, detector=detector)
        if progress is not None:
            progress(k, n, name, scan.detections[name].found)
    return scan


def detect_images(
    paths: Sequence[str | os.PathLike] | str | os.PathLike,
    target: Target | str,
    *,
    progress: Callable[[int, int, str, bool], None] | None = None,
    min_views: int = 3,
    warn: Callable[[str], None] | None = None,
    refine: bool = True,
    detector: str = "auto",
) -> Observations:
    """Detect ``target`` in image files and collect the views as :class:`Observations`.

    Parameters
    ----------
    paths
        Image files (any format OpenCV reads; read as 8-bit grey, EXIF orientation ignored so
        that the pixel grid is the sensor's). Views are named by file base name, which must be
        unique.
    target
        A :class:`Target` or its description.
    progress
        ``progress(i, n, name, found)``, called after image ``i`` (0-based) of ``n``.
    min_views
        Minimum number of images in which the target must be found.
    warn
        ``warn(message)`` for files that cannot be read (default: :func:`warnings.warn`).
    refine, detector
        Chessboard options of :func:`detect`.

    Returns
    -------
    Observations
        One view per image in which the target was found (input order); ``skipped`` names the
        other images (not found or unreadable); ``target`` is the canonical description and
        ``units`` the target's unit.

    Raises
    ------
    InputError
        No files, a missing file or a folder, duplicate file names, or images of different
        sizes (the message names the odd file).
    DetectionError
        The target was found in fewer than ``min_views`` images; the message lists every image
        and why it failed, the hint says how to count the pattern (and suggests a pattern
        size that is found, if a neighbouring one is).
    """
    min_views = _check_min_views(min_views)
    scan = scan_images(paths, target, progress=progress, warn=warn, refine=refine, detector=detector)
    return scan.observations(min_views=min_views)


# ----------------------------------------------------------------------------- failure help
def _neighbour_sizes(target: Target) -> list[Target]:
    least = 3 if target.kind == "chessboard" else 2
    out = []
    for dc, dr in ((-1, -1), (1, 1), (-1, 0), (0, -1), (1, 0), (0, 1)):
        c, r = target.cols + dc, target.rows + dr
        if c >= least and r >= least:
            out.append(Target(target.kind, c, r, target.size, target.unit))
    return out


def _suggest(scan: ImageScan, tries: int = 3) -> str | None:
    """A neighbouring pattern size found (whole) in one of the first failed images, if any."""
    failed = [n for n, d in scan.detections.items() if not d.found and not (d.reason or "").startswith("unreadable")]
    for name in failed[:tries]:
        gray, _ = _read_gray(scan.paths[name])
        if gray is None:
            continue
        for cand in _neighbour_sizes(scan.target):
            if cand.kind == "chessboard":
                ok, c = cv2.findChessboardCorners(
                    gray, cand.pattern_size, flags=_CLASSIC_FLAGS | cv2.CALIB_CB_FAST_CHECK
                )
                if ok:
                    pts, w = _subpix(gray, c.reshape(-1, 2).astype(np.float64), cand)
                    if _check_chessboard(gray, cand, pts, w) is None:
                        return f"{cand.spec} is found in {name}"
            else:
                d = _detect_circles(gray, cand)
                if d.found:
                    return f"{cand.spec} is found in {name}"
    return None


def _too_few(scan: ImageScan, min_views: int) -> DetectionError:
    t = scan.target
    n, k = len(scan.detections), len(scan.found)
    lines = [f"  {name}: {reason}" for name, reason in scan.skipped.items()]
    if len(lines) > 20:
        lines = lines[:20] + [f"  ... and {len(lines) - 20} more"]
    msg = (
        f"target {t.spec} found in {k} of {n} image(s), at least {min_views} needed; "
        f"images without a detection:\n" + "\n".join(lines)
    )
    if t.kind == "chessboard":
        hint = (
            "chessboard sizes count inner corners: a board of 10x7 squares is 9x6; check COLSxROWS "
            "against an image"
        )
    elif t.kind == "circles":
        hint = "circle grids count circles: COLS circles per row, ROWS rows; check COLSxROWS against an image"
    else:
        hint = (
            "asymmetric grids (OpenCV convention) count the circles of one row (COLS) and the rows (ROWS), "
            "e.g. OpenCV's acircles_pattern.png is acircles:4x11; check COLSxROWS against an image"
        )
    if t.kind in ("charuco", "aprilgrid"):
        hint = (f"check the {t.kind} description ({t.spec}): board size, dictionary"
                f"{' and legacy layout' if t.kind == 'charuco' else ''}; at least 4 corners must be seen")
    suggestion = None if t.kind in ("charuco", "aprilgrid") else _suggest(scan)
    if suggestion:
        hint += f"; {suggestion}"
    if k:
        hint += f"; or lower the required number of views (found in: {', '.join(scan.found)})"
    return DetectionError(msg, hint)
