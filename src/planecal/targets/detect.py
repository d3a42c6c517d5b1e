"""Detection of chessboards and circle grids in images, with a physically fixed point order.

Pixel convention (docs/conventions.md §1): the centre of the top-left pixel is ``(0, 0)``. OpenCV's
corner and circle coordinates follow it; the tests check this twice: corners detected on
boards rendered in that convention (5 x 5 samples per pixel) have a mean error below 0.004 px
in ``u`` and ``v`` (RMS 0.03 px), and detecting on an image turned by 180 degrees and mapping
back with ``(u, v) -> (W - 1 - u, H - 1 - v)`` returns the same points to 1e-3 px (a half-pixel
offset of the convention would show there as a 1 px shift).

Bounded work, any image size. Every OpenCV detector runs on an image of bounded size: the image
reduced by an integer factor ``k`` (``k x k`` pixel blocks averaged; the centre ``u'`` of a
reduced pixel is ``u = k u' + (k - 1) / 2`` in the full image, exact in the pixel-centre
convention), ``k`` the smallest factor that brings the image within the detector's pixel budget.
The points found there are refined on the full image (coarse to fine, see below), so a 48 MP
image is answered in seconds and its corners are as accurate as those of a full-resolution
detection. The budgets follow from the detectors' cost on images without a board (one core,
uniform noise, the worst case measured): ``findChessboardCorners`` 0.2 s at 640 x 480, 3.6 s at
1280 x 960, 23 s at 2000 x 1500, more than 15 CPU-minutes at 8000 x 6000 (it grows faster than
the pixel count); ``findChessboardCornersSB`` 0.1 s, 0.4 s, 0.6 s; ``findCirclesGrid`` 0.3 s,
1.3 s, 2.8 s and 12 s at 4000 x 3000.

Chessboards (``chessboard:COLSxROWS``, inner corners) are tried in this order:

1. ``cv2.findChessboardCorners`` (adaptive threshold, normalised image, ``CALIB_CB_FAST_CHECK``)
   on the image reduced to at most :data:`CLASSIC_PIXELS` (1280 x 1024): 4 - 7 ms on the OpenCV
   sample images (640 x 480), where it finds every board, 6 - 15 ms at 1280 x 960; on an image
   without a board ``CALIB_CB_FAST_CHECK`` cuts its time from 79 to 16 ms (mean of the 15 BoofCV
   circle-grid photos, 640 x 480), and the budget bounds its worst case (uniform noise) to 4 s;
   a smaller budget would save little there but miss boards with small squares (15 - 20 px at
   1280 x 960: not found at half size, then found by SB at 20 times the cost);
2. ``cv2.findChessboardCornersSB`` with ``CALIB_CB_NORMALIZE_IMAGE`` on the image reduced to at
   most :data:`SB_PIXELS` (2048 x 1536), for the boards the first misses (blur, strong
   distortion, small squares); 35 ms at 640 x 480;
3. the same with twice the reduction factor (for large squares or blur);
4. on an image of at most :data:`SB_PIXELS` (not reduced), SB with ``CALIB_CB_ACCURACY`` too,
   which up-samples the image and so finds boards of small, strongly foreshortened squares that
   the plain SB misses (steeply tilted boards: ``tests/targets/test_tilted.py``);
5. ``cv2.findChessboardCorners`` without ``CALIB_CB_FAST_CHECK``, on the image reduced by twice
   the factor of attempt 1. The fast check rejects 52 of the 68 views of OpenCV's own fisheye
   test set, which the detector itself finds; SB finds all but one of those (``right/010``), and
   this attempt finds that one. It runs only when every other attempt failed, so only on images
   without a (whole) board, where it adds 26 ms to the 320 ms of the cascade (mean of the 15
   BoofCV circle-grid photos, 640 x 480), 70 ms to 1.3 s (1280 x 800 fisheye views looked at for
   a 9x6 board), and on uniform noise 80 ms to 0.5 s (640 x 480), 0.7 s to 5 s (1280 x 1024) and
   0.7 s to 1.5 s (2560 x 2048, the worst case), 0.35 s to 0.9 s of detection on the 48 MP noise
   image of the acceptance check ``check_big_image.py`` (CPU of one core, on a loaded machine).

``CALIB_CB_ACCURACY`` (4 times the cost of SB) is otherwise used only when the corners are not
refined (``refine=False``), as the refinement below replaces SB's own. ``CALIB_CB_EXHAUSTIVE`` is not
used: on the 26 OpenCV stereo images it finds no board the cascade misses and it doubles the
time spent on an image without a board.

Refinement (``refine=True``, the default; always when the board was found on a reduced image or by
the classic detector): ``cv2.cornerSubPix`` with a half window ``w = round(0.25 d)`` clipped to
[2, 128], ``d`` the smallest distance between neighbouring corners, so the ``(2w+1)``-pixel
window reaches no other corner and covers the same part of a square at any resolution; from a
reduced image it runs coarse to fine, on images reduced by ``k // 4``, ``k // 16``, ... and last
on the full image. A window fixed in pixels is not scale-invariant: with the former upper limit
of 15 px, corners of left01 scaled up 12.5 times (8000 x 6000) were off by up to 15 px; with the
window scaling with the squares they agree with the scaled corners of the original (see the
tests). A corner that would move more than ``w`` keeps its start (and then usually fails the
corner check below). The refined corners do not depend on the detector that found the board:
classic and SB starts give the same corners to 0.001 px on the 13 left OpenCV images (0.08 px
at most on the right ones). On those 13 images this refinement lowers the RMS of an OpenCV
calibration (5 distortion terms) from 0.256 px (SB's own ``CALIB_CB_ACCURACY`` corners) to 0.184
px: SB's corners next to the board's left and right edges, where the white margin is narrow,
are off by up to 1.4 px. On rendered boards (tests) the refined corners have an RMS error of
0.03 px, SB's own 0.09 px.

Circle grids use ``cv2.findCirclesGrid`` with ``CALIB_CB_SYMMETRIC_GRID`` (``circles``) or
``CALIB_CB_ASYMMETRIC_GRID`` (``acircles``), then with ``CALIB_CB_CLUSTERING``, then with a blob
detector accepting blob areas from 9 px to ``W H / N`` (from 25 px, OpenCV's default, where that gives
more than ``400 + 2 N`` blobs, and left out where those are still too many: the grid search grows about
with the square of the blobs, two CPU-minutes for the 3915 specks of uniform noise at 1280 x 960,
5 s for the whole cascade now), then on the inverted image (light
circles on a dark ground), on the image reduced to at most :data:`CIRCLES_PIXELS` (1280 x 1024).
The centres are the blob centres; from a reduced image they are refined on the full image as the
grey-value-weighted centroid of each circle (:func:`_refine_centres`).

Every candidate grid must be the *whole* pattern: OpenCV returns a sub-grid of a larger board
when the pattern size is too small (``findChessboardCornersSB`` finds 8x5 or 3x3 corners on a
9x6 board, ``findCirclesGrid`` finds 9x8 or 5x5 circles on a 10x8 grid). The grid is extended
by one step on each side and the candidate is rejected if the pattern continues there. Circle
grids: through the homography fitted to the detected points, there are circles at the predicted
places. Chessboards (on the full image, with the refined corners): the next row of corners is
predicted through the homography plus its residual at the three rows nearest to the side,
extrapolated by a parabola (:func:`_beyond`: exact under perspective, and following the
curvature of lens distortion, which the homography alone misses by up to 0.4 of a square near
the border of a fisheye image), and the side continues if at least half of those places are
X-corners *and* the squares beyond them alternate in colour against the board's outer squares
(:func:`_squares_continue`; where they cannot be seen, the X-corners decide alone). A board whose
printed margin is a few pixels wide, with dark background right beyond it, has corner-like
junctions all along its edge, but nothing alternates beyond them.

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

Many images: :func:`scan_images` / :func:`detect_images` read their inputs (image files,
folders, videos) through :mod:`planecal.sources` and detect in its worker pool, one image per
worker process at a time, results in input order.
"""

from __future__ import annotations

import functools
import os
import warnings
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import numpy.ma  # noqa: F401  (np.median imports it on first use: here, before the workers fork, not in each)

from .._errors import DetectionError, InputError
from .._util import check_bool
from ..geometry.homography import apply_homography, estimate_homographies
from ..observations import Observations, View, view_problem
from ..sources import FrameSource, WorkerDied, WorkerPool, as_gray8, read_image
from .refine import fit_xcorners
from .refine import sample as _sample
from .refine import x_corner_harmonics as _x_corner_harmonics
from .refine import x_corner_ok as _x_corner_ok
from .target import MIN_BOARD_POINTS, Target, parse_target

__all__ = ["CIRCLES_PIXELS", "CLASSIC_PIXELS", "SB_PIXELS", "Detection", "ImageScan", "detect", "detect_images",
           "scan_images"]

_SB_FLAGS = cv2.CALIB_CB_NORMALIZE_IMAGE
_SB_RAW_FLAGS = cv2.CALIB_CB_ACCURACY | cv2.CALIB_CB_NORMALIZE_IMAGE
_CLASSIC_FLAGS = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_FAST_CHECK
_SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 40, 1e-3)
# side scores (1 = exactly like the pattern, 0 = plain ground) above which a pattern continues
_CIRCLES_CONTINUE = 0.7
# chessboards: the squares beyond a side continue the board's alternation above this score
# (:func:`_squares_continue`; 1 = like the board, 0 = plain margin or background)
_SQUARES_CONTINUE = 0.5
_DETECTORS = ("auto", "sb", "classic")
# largest half window of cornerSubPix: the window scales with the squares (see the module docstring)
_MAX_WINDOW = 128
#: Pixel budget of ``cv2.findChessboardCorners`` (the image is reduced to at most this many pixels).
CLASSIC_PIXELS = 1280 * 1024
#: Pixel budget of ``cv2.findChessboardCornersSB``.
SB_PIXELS = 2048 * 1536
#: Pixel budget of ``cv2.findCirclesGrid``.
CIRCLES_PIXELS = 1280 * 1024
# size of the copies of failed images kept for the pattern-size suggestion (bounds its work)
_SUGGEST_PIXELS = 640 * 512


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
        """True if the target was found (``points`` holds its (N, 2) pixels); else ``reason`` says why not."""
        return self.points is not None



# ----------------------------------------------------------------------------- images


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


def _beyond(target: Target, pts: np.ndarray, H: np.ndarray):
    """``at(side, t, s) -> uv (n, 2)``: image points ``t`` grid steps beyond a chessboard's side.

    ``s (n,)`` are positions along the side in grid steps (0 = the first corner of the side's
    row or column, in the order of :func:`_ring`; fractions interpolate), ``t`` the distance
    outward in grid steps (1: the next row of corners, 0.5 and 1.5: the centres of the board's
    outer squares and of the squares beyond them). The prediction is the board homography ``H``
    of ``pts`` plus its residual at the three rows (columns) nearest to the side, extrapolated
    by the parabola through them (at ``t = 1``: ``3 r_0 - 3 r_1 + r_2``): exact under
    perspective (the residuals vanish) and following the curvature of lens distortion, which
    bends the grid away from any homography. Through ``H`` alone the next row of a board near
    the edge of a fisheye image (OpenCV's ``calib-3_stereo_from_JY`` set) lands up to 25 px
    (0.4 of a square) off, on the board's outer squares. Predicting each border row of the 68
    views of that set from the three rows behind it this way, the prediction is 0.05 of a square
    off (95th percentile; 0.12 at most); with the residual extrapolated linearly 0.07 (0.12).
    """
    q = pts.reshape(target.rows, target.cols, 2)
    res = q - apply_homography(H, target.object_points()[:, :2]).reshape(q.shape)
    sz = float(target.size)

    def at(side: str, t: float | np.ndarray, s: np.ndarray) -> np.ndarray:
        s = np.asarray(s, dtype=np.float64)
        t = np.broadcast_to(np.asarray(t, dtype=np.float64), s.shape)  # (one t per point, or one for all)
        g = res.transpose(1, 0, 2) if side in ("left", "right") else res  # g[k]: k-th row from the side
        if side in ("bottom", "right"):
            g = g[::-1]
        lag = np.stack([(t + 1) * (t + 2) / 2, -t * (t + 2), t * (t + 1) / 2], 1)  # parabola through 0, -1, -2
        i0 = np.clip(np.floor(s).astype(int), 0, g.shape[1] - 2)
        f = (s - i0)[:, None]
        # the residual t steps out at position s: the parabola over the 3 rows, interpolated along the side
        r = (1 - f) * np.einsum("nk,knc->nc", lag, g[:3, i0]) + f * np.einsum("nk,knc->nc", lag, g[:3, i0 + 1])
        out = {"top": (s, -t), "bottom": (s, target.rows - 1 + t),
               "left": (-t, s), "right": (target.cols - 1 + t, s)}[side]
        xy = np.stack(np.broadcast_arrays(*out), axis=1) * sz
        return apply_homography(H, xy) + r

    return at


def _squares_continue(gray: np.ndarray, target: Target, at, side: str) -> float:
    """How far the squares beyond ``side`` repeat the board's outer squares in inverted colours.

    The grey value at the centres of the board's outer squares along the side (``t = 0.5``,
    see :func:`_beyond`) and of the squares beyond them (``t = 1.5``) is averaged over a patch of
    +-0.15 of a square; returns ``-(b_even - b_odd) / (o_even - o_odd)`` (medians over the
    squares of even and odd position along the side): about 1 where the board continues (the
    squares beyond alternate against the outer ones), about 0 beyond a whole board (margin,
    background), NaN where it cannot be measured (outside the image, no contrast).
    """
    n = (target.cols if side in ("top", "bottom") else target.rows) - 1
    s = np.arange(n) + 0.5
    o = np.array([-0.15, 0.0, 0.15])
    du, dv = (x.ravel() for x in np.meshgrid(o, o))

    def means(t):
        c = at(side, t, s)  # centres; local axes from the neighbouring centres of the same line
        e_along = at(side, t, s + 0.5) - at(side, t, s - 0.5)
        e_out = at(side, t + 0.5, s) - at(side, t - 0.5, s)
        uv = c[:, None] + du[None, :, None] * e_along[:, None] + dv[None, :, None] * e_out[:, None]
        return _sample(gray, uv).mean(axis=1)

    outer, beyond = means(0.5), means(1.5)
    even = np.arange(n) % 2 == 0
    ok = np.isfinite(outer) & np.isfinite(beyond)
    if not (ok & even).any() or not (ok & ~even).any():
        return float("nan")
    d_out = np.median(outer[ok & even]) - np.median(outer[ok & ~even])
    if abs(d_out) < 5.0:
        return float("nan")
    return float(-(np.median(beyond[ok & even]) - np.median(beyond[ok & ~even])) / d_out)


def _board_axes(H: np.ndarray, s: float):
    """``axes(xy) -> (ex, ey)``: image vectors of one square along board X and Y at board points ``xy``."""

    def axes(xy):
        ex = apply_homography(H, xy + [0.5 * s, 0]) - apply_homography(H, xy - [0.5 * s, 0])
        ey = apply_homography(H, xy + [0, 0.5 * s]) - apply_homography(H, xy - [0, 0.5 * s])
        return ex, ey

    return axes


def _corner_measures(gray: np.ndarray, target: Target, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The board homography of ``pts`` and the X-corner harmonics ``(N, 2)`` at them (the
    measurements of :func:`_x_corners` and :func:`_check_chessboard`, computed once for both)."""
    H = _fit_board_homography(target, pts)
    return H, _x_corner_harmonics(gray, pts, *_board_axes(H, target.size)(target.object_points()[:, :2]))


def _x_corners(gray: np.ndarray, target: Target, pts: np.ndarray, measures=None) -> np.ndarray:
    """Per point: an X-corner by the test of :func:`_check_chessboard` (False where unmeasurable);
    ``measures``: :func:`_corner_measures` of these points, if already taken."""
    _, hh = measures if measures is not None else _corner_measures(gray, target, pts)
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
                    for j in range(2 * half + 1)]).reshape((2 * half + 1) ** 2, -1)
    # the median of the values of each column that are not NaN (np.nanmedian's, without its per-column path)
    srt = np.sort(win, axis=0)  # NaN last
    n = (~np.isnan(win)).sum(axis=0)
    lo = np.take_along_axis(srt, np.maximum(n - 1, 0)[None] // 2, 0)[0]
    hi = np.take_along_axis(srt, np.minimum(n // 2, len(win) - 1)[None], 0)[0]
    with np.errstate(invalid="ignore"):  # (-inf and inf in the middle: NaN, as np.nanmedian)
        return np.where(n > 0, 0.5 * (lo + hi), np.nan)


def _check_chessboard(gray: np.ndarray, target: Target, pts: np.ndarray, window: int,
                      measures=None) -> str | None:
    """Why ``pts`` are not the whole chessboard (None if they are); ``measures``:
    :func:`_corner_measures` of ``pts``, if already taken.

    1. the points form a grid (:func:`_irregular`);
    2. every point is an X-corner (:func:`_x_corner_harmonics`, strength measured against the
       corner's grid neighbours, :func:`_local_reference`, so that the test scales with the
       local square size): OpenCV's SB detector sometimes returns grids that take in board edges
       or stripes on clothing;
    3. the grid is not part of a larger board: the next row of corners beyond each side is
       predicted (:func:`_beyond`), refined with ``cornerSubPix``, and must not be X-corners
       (on a whole board those places lie on the board's edge) unless the squares beyond them
       do not continue the board's alternation (:func:`_squares_continue`: a thin margin with
       dark background beyond makes junctions that pass the X-corner test).
    """
    bad = _irregular(pts, target)
    if bad is not None:
        return bad
    H, hh = measures if measures is not None else _corner_measures(gray, target, pts)
    ok = np.isfinite(hh).all(axis=1)
    ref = float(np.median(hh[ok, 1])) if ok.any() else 0.0
    if ref <= 0:
        return "no contrast at the corners"
    local = _local_reference(hh[:, 1], target)
    n_bad = int((~_x_corner_ok(hh[ok], local[ok])).sum())
    if n_bad:
        return f"{n_bad} of the points are not chessboard corners"
    h, w = gray.shape
    at = _beyond(target, pts, H)
    # the next row beyond every side at once (one cornerSubPix and one harmonics call), judged per side
    sides, UV, EX, EY = [], [], [], []
    for name, xy in _ring(target).items():
        n = len(xy)
        ix = np.arange(n)
        uv, out, back = np.split(at(name, np.repeat([1.0, 1.5, 0.5], n), np.tile(ix, 3)), 3)
        along = np.gradient(uv, axis=0)
        step = out - back
        ex, ey = (step, along) if name in ("left", "right") else (along, step)
        inside = np.all((uv >= window + 1) & (uv <= np.array([w, h]) - window - 2), axis=1)
        if inside.sum() < 2:
            continue
        sides.append((name, int(inside.sum())))
        UV.append(uv[inside])
        EX.append(ex[inside])
        EY.append(ey[inside])
    if not sides:
        return None
    uv = np.concatenate(UV)
    start = np.ascontiguousarray(uv.reshape(-1, 1, 2), dtype=np.float32)
    ref_uv = cv2.cornerSubPix(gray, start, (window, window), (-1, -1), _SUBPIX_CRITERIA).reshape(-1, 2)
    ref_uv = ref_uv.astype(np.float64)
    far = np.linalg.norm(ref_uv - uv, axis=1) > window
    ref_uv[far] = uv[far]
    hh_all = _x_corner_harmonics(gray, ref_uv, np.concatenate(EX), np.concatenate(EY))
    first = 0
    for name, n in sides:
        hh = hh_all[first : first + n]
        first += n
        ok = np.isfinite(hh).all(axis=1)
        if ok.sum() >= 2 and _x_corner_ok(hh[ok], ref).mean() >= 0.5 and not (
                _squares_continue(gray, target, at, name) < _SQUARES_CONTINUE):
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
    """Half window of ``cornerSubPix``: a quarter of the smallest corner spacing, in [2, 128]."""
    return int(np.clip(round(0.25 * _min_spacing(pts, target)), 2, _MAX_WINDOW))


#: the edge-model fit's window is ``_FIT_FRACTION`` of the local square, at most ``_FIT_MAX`` px
_FIT_FRACTION, _FIT_MAX = 0.4, 24


def _subpix(gray: np.ndarray, pts: np.ndarray, target: Target) -> tuple[np.ndarray, int, np.ndarray]:
    """``cornerSubPix`` (half window ``w``), then the edge-model fit of :mod:`planecal.targets.refine`.

    The local square (image vectors along the board's X and Y) of every corner comes from its
    grid neighbours; the fit's window is 0.4 of it. Where that exceeds 24 px (squares wider than
    60 px), the fit runs on the image reduced by the integer factor ``f`` that brings the median
    square to at most 60 px, so that it always sees the same part of a square: the corners then
    hardly depend on the image's resolution (``left01.jpg`` scaled up to 8000 x 6000 gives the
    corners of the 640 x 480 original, scaled, to 0.53 px, 0.04 px of the original), and a board
    rendered at 48 MP keeps its full-resolution accuracy (RMS 0.014 px against the truth;
    docs/benchmarks.md). A
    corner whose fit from the ``cornerSubPix`` position fails is fitted from the detector's
    position; if that fails too it keeps its ``cornerSubPix`` position. Returns the corners, the
    ``cornerSubPix`` half window and which corners the fit confirmed ``(N,)`` bool.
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
    side = np.nanmedian(np.minimum(np.linalg.norm(ex, axis=1), np.linalg.norm(ey, axis=1)))
    f = max(1, int(np.ceil(_FIT_FRACTION * side / _FIT_MAX))) if np.isfinite(side) else 1
    small = gray
    if f > 1:
        h, wd = gray.shape[0] // f, gray.shape[1] // f
        small = cv2.resize(gray[: h * f, : wd * f], (wd, h), interpolation=cv2.INTER_AREA)
    ref_f, pts_f, ex_f, ey_f = _to_level(ref, 1, f), _to_level(pts, 1, f), ex / f, ey / f
    fit, ok, _ = fit_xcorners(small, ref_f, ex_f, ey_f)
    if not ok.all():
        # cornerSubPix can leave a small, blurred junction (its window holds the neighbouring
        # edges); fit those from the detector's own position instead
        bad = np.flatnonzero(~ok)
        fit2, ok2, _ = fit_xcorners(small, pts_f[bad], ex_f[bad], ey_f[bad])
        fit[bad[ok2]] = fit2[ok2]
        ok[bad[ok2]] = True
    ref[ok] = _to_level(fit, f, 1)[ok]
    return ref, w, ok


def _grid_prediction(pts: np.ndarray, fitted: np.ndarray, target: Target) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where the fitted corners around every unfitted corner put it, and the local square size.

    Returns ``(pred (N, 2), spacing (N,), misfit (N,))``, NaN at the fitted corners: each unfitted corner is
    mapped into the image by a homography fitted to the 8 fitted corners nearest to it on the board
    (:func:`planecal.targets.boards.local_homographies`; exact under perspective, so strongly tilted
    boards, whose neighbouring squares differ by far more than a tenth, predict as well as frontal
    ones), ``spacing`` the shorter image side of one square there, ``misfit`` the homography's largest
    residual on those 8 corners (lens distortion bends the grid beyond a homography; a strong one
    near the image corners by pixels). NaN everywhere when fewer than 6 corners are fitted.
    """
    from .boards import _axes, apply_each, local_homographies, nearest_points

    pred = np.full(pts.shape, np.nan)
    spacing, misfit = np.full(len(pts), np.nan), np.full(len(pts), np.nan)
    xy = target.object_points()[:, :2]
    q = np.flatnonzero(~fitted)
    if fitted.sum() < 6 or not len(q):
        return pred, spacing, misfit
    fxy, fuv = xy[fitted], pts[fitted]
    nn = nearest_points(fxy, xy[q], _STRAY_NEIGHBOURS)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        H = local_homographies(fxy, fuv, xy[q], nn=nn)
        pred[q] = apply_each(H, xy[q][:, None, :])[:, 0]
        ex, ey = _axes(H, xy[q], float(target.size))
        spacing[q] = np.minimum(np.linalg.norm(ex, axis=1), np.linalg.norm(ey, axis=1))
        misfit[q] = np.linalg.norm(apply_each(H, fxy[nn]) - fuv[nn], axis=2).max(1)
    return pred, spacing, misfit


def _stray_corner(pts: np.ndarray, fitted: np.ndarray, target: Target) -> str | None:
    """Why a corner that no fit confirmed is not trusted (None if every such corner is).

    A corner keeps the detector's or ``cornerSubPix``'s position when the edge-model fit fails
    there (a junction a few pixels wide, or cut by the image border). Such a corner must lie
    where the fitted corners around it put it (:func:`_grid_prediction`), within
    ``_STRAY_FRACTION`` of the local square plus 1 px plus ``_STRAY_MISFIT`` times the local
    homography's misfit. ``findChessboardCorners`` can return a corner cut by the image border
    several pixels off, which the whole-board checks let through (a 13 x 12 board tilted 56 deg,
    a corner 5.7 px from the border reported 4.5 px off, the tolerance there 2.6 px;
    ``tests/targets/test_tilted.py``); the next detector is then tried.
    """
    if fitted.all():
        return None
    pred, near, misfit = _grid_prediction(pts, fitted, target)
    off = np.linalg.norm(pred - pts, axis=1)
    tol = _STRAY_FRACTION * np.where(np.isfinite(near), near, 0.0) + 1.0 + _STRAY_MISFIT * misfit
    bad = ~fitted & np.isfinite(off) & (off > tol)
    if not bad.any():
        return None
    i = int(np.flatnonzero(bad)[np.argmax(off[bad])])
    return (f"corner {i} at ({pts[i, 0]:.1f}, {pts[i, 1]:.1f}) could not be refined and lies "
            f"{off[i]:.1f} px from where its neighbours put it")


#: a corner no fit confirmed may lie this fraction of the local square (+ 1 px, + ``_STRAY_MISFIT``
#: times the local homography's largest residual on its ``_STRAY_NEIGHBOURS`` fitted corners: strong
#: lens distortion bends the grid beyond a homography) from where they put it (:func:`_stray_corner`)
_STRAY_FRACTION, _STRAY_MISFIT, _STRAY_NEIGHBOURS = 0.1, 12.0, 8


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



# ----------------------------------------------------------------------------- image pyramid
def _factor(shape: tuple[int, int], budget: int) -> int:
    """Smallest integer ``k`` with ``(W // k) (H // k) <= budget``."""
    h, w = shape
    k = max(1, int(np.sqrt(h * w / budget)))
    while (w // k) * (h // k) > budget:
        k += 1
    while k > 1 and (w // (k - 1)) * (h // (k - 1)) <= budget:
        k -= 1
    return k


class _Levels:
    """An image and its reductions by integer factors ``k`` (``k x k`` block means), cached.

    Point ``u'`` of level ``k`` is ``u = k u' + (k - 1) / 2`` on the full image.
    """

    def __init__(self, gray: np.ndarray) -> None:
        self.full = gray
        self._cache: dict[int, np.ndarray] = {1: gray}

    def __getitem__(self, k: int) -> np.ndarray:
        if k not in self._cache:
            base = max(j for j in self._cache if k % j == 0)  # reduce the nearest finer level
            src, m = self._cache[base], k // base
            h, w = src.shape[0] // m, src.shape[1] // m
            self._cache[k] = cv2.resize(src[: h * m, : w * m], (w, h), interpolation=cv2.INTER_AREA)
        return self._cache[k]

    def factor(self, budget: int) -> int:
        return _factor(self.full.shape, budget)


def _to_level(pts: np.ndarray, k_from: int, k_to: int) -> np.ndarray:
    """Points of level ``k_from`` in the pixel coordinates of level ``k_to``."""
    if k_from == k_to:
        return pts
    return (k_from * pts + 0.5 * (k_from - k_to)) / k_to




def _refine_from(levels: _Levels, pts: np.ndarray, k: int, target: Target) -> tuple[np.ndarray, int, np.ndarray]:
    """Corners of level ``k`` refined on levels ``k // 4``, ``k // 16``, ... and the full image.

    Returns the corners on the full image, the half window of the last refinement and which
    corners its fit confirmed.
    """
    if k == 1:
        return _subpix(levels.full, pts, target)
    while k > 1:
        nk = max(1, k // 4)
        pts, w, fitted = _subpix(levels[nk], _to_level(pts, k, nk), target)
        k = nk
    return pts, w, fitted


def _sb(gray: np.ndarray, target: Target, flags: int = _SB_FLAGS) -> np.ndarray | None:
    ok, c = cv2.findChessboardCornersSB(gray, target.pattern_size, flags=flags)
    return c.reshape(-1, 2).astype(np.float64) if ok else None


def _classic(gray: np.ndarray, target: Target, flags: int = _CLASSIC_FLAGS) -> np.ndarray | None:
    ok, c = cv2.findChessboardCorners(gray, target.pattern_size, flags=flags)
    return c.reshape(-1, 2).astype(np.float64) if ok else None


def _chessboard_attempts(detector: str, refine: bool = True):
    """``(name, find(gray, target) -> corners or None, pixel budget, factor multiplier)`` in the
    order tried; the attempt runs on the image reduced by ``multiplier x`` the budget's factor."""
    sb = functools.partial(_sb, flags=_SB_FLAGS if refine else _SB_RAW_FLAGS)
    classic = [("findChessboardCorners", _classic, CLASSIC_PIXELS, 1)]
    sbs = [("findChessboardCornersSB", sb, SB_PIXELS, 1), ("findChessboardCornersSB", sb, SB_PIXELS, 2)]
    if refine:  # (without refine, the first SB attempt has the accuracy flag already)
        sbs.append((_SB_ACCURACY, functools.partial(_sb, flags=_SB_RAW_FLAGS), SB_PIXELS, 1))
    # last: the classic detector without its fast check, which rejects strongly distorted boards
    slow = [(_CLASSIC_SLOW, functools.partial(_classic, flags=_CLASSIC_FLAGS & ~cv2.CALIB_CB_FAST_CHECK),
             CLASSIC_PIXELS, 2)]
    return {"auto": classic + sbs + slow, "sb": sbs, "classic": classic + slow}[detector]


_CLASSIC_SLOW = "findChessboardCorners (no fast check)"


_SB_ACCURACY = "findChessboardCornersSB (accuracy)"  # attempt 4: only on an image not reduced


def _scaled(name: str, k: int) -> str:
    return name if k == 1 else f"{name} (1/{k} scale)"


def _detect_chessboard(levels: _Levels, target: Target, refine: bool, detector: str) -> Detection:
    tried, rejected = [], []
    for name, find, budget, mult in _chessboard_attempts(detector, refine):
        k = levels.factor(budget) * mult
        label = _scaled(name, k)
        if label in tried or (name == _SB_ACCURACY and k != 1):
            continue
        tried.append(label)
        img = levels[k]
        if min(img.shape) < 8:
            continue
        pts = find(img, target)
        if pts is None:
            continue
        window, measures = None, None
        if refine or k > 1 or name == "findChessboardCorners":
            raw = pts
            pts, window, fitted = _refine_from(levels, pts, k, target)
            if k == 1 and _irregular(pts, target) is None and _irregular(raw, target) is None:
                # a refinement that spoils a junction (a few pixels wide, blurred) is undone there
                measures = _corner_measures(levels.full, target, pts)
                spoilt = ~_x_corners(levels.full, target, pts, measures)
                if spoilt.any():  # (the detector's corners need testing only then)
                    undo = spoilt & _x_corners(levels.full, target, raw)
                    if undo.any():
                        pts[undo] = raw[undo]
                        fitted = fitted & ~undo
                        measures = None  # (taken at the points before the undo)
            stray = _stray_corner(pts, fitted, target)
            if stray is not None:
                rejected.append(f"{label}: {stray}")
                continue
        bad = _check_chessboard(levels.full, target, pts, window or _window(pts, target), measures)
        if bad is not None:
            rejected.append(f"{label}: {bad}")
            continue
        pts, mirrored = _right_handed(pts, target)
        canonical, flipped = False, False
        if target.has_unique_order:
            dark0 = _dark_first(levels.full, pts, target)
            if dark0 is not None:
                canonical, flipped = True, dark0
                if flipped:
                    pts = pts[::-1].copy()
        return Detection(pts, label, None, canonical, flipped, mirrored, window)
    reason = f"chessboard of {target.cols}x{target.rows} inner corners not found (tried {', '.join(tried)})"
    if rejected:
        reason += "; " + "; ".join(rejected)
    return Detection(None, None, reason)


# ----------------------------------------------------------------------------- circle grids
# ----------------------------------------------------------------------------- circle grids
def _blob_budget(target: Target) -> int:
    """Most blobs handed to ``findCirclesGrid``: its grid search grows about with the square of the
    blobs (uniform noise, 1280 x 960: 234 blobs 0.16 s, 524 0.67 s, 960 2.4 s, 3915 two minutes)."""
    return 400 + 2 * target.n_points


def _wide_blob_detector(gray: np.ndarray, target: Target):
    """A blob detector for circles outside the default's areas (25 - 5000 px): from 9 px to ``W H / N``.

    Noise and texture give thousands of specks of 9 - 25 px, so if the blobs exceed
    :func:`_blob_budget` the small end is raised to the default's 25 px; if they still exceed it the
    attempt is left out (returns None).
    """
    def detector(min_area: float):
        p = cv2.SimpleBlobDetector_Params()
        p.minArea = min_area
        p.maxArea = max(float(gray.shape[0] * gray.shape[1]) / target.n_points, 2.0 * min_area)
        return cv2.SimpleBlobDetector_create(p)

    blob = detector(9.0)
    # keypoint size = diameter; the blobs of 25 px and more are counted from the same run
    sizes = np.array([k.size for k in blob.detect(gray)])
    if len(sizes) <= _blob_budget(target):
        return blob
    if np.count_nonzero(np.pi / 4 * sizes**2 >= 25.0) <= _blob_budget(target):
        return detector(25.0)
    return None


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
    if wide is not None:
        yield "findCirclesGrid (wide blob sizes)", gray, run(gray, grid, wide)
    inv = 255 - gray
    yield "findCirclesGrid (inverted image)", inv, run(inv, grid)
    yield "findCirclesGrid (inverted image, clustering)", inv, run(inv, grid | cv2.CALIB_CB_CLUSTERING)




def _neighbour_distance(pts: np.ndarray, target: Target) -> np.ndarray:
    """Distance of every grid point to its nearest grid neighbour (along a row or a column)."""
    q = pts.reshape(target.rows, target.cols, 2)
    big = np.full((target.rows, target.cols), np.inf)
    d = big.copy()
    if target.cols > 1:
        dr = np.linalg.norm(np.diff(q, axis=1), axis=2)
        d[:, :-1] = np.minimum(d[:, :-1], dr)
        d[:, 1:] = np.minimum(d[:, 1:], dr)
    if target.rows > 1:
        dc = np.linalg.norm(np.diff(q, axis=0), axis=2)
        d[:-1] = np.minimum(d[:-1], dc)
        d[1:] = np.minimum(d[1:], dc)
    return d.reshape(-1)


def _refine_centres(gray: np.ndarray, pts: np.ndarray, target: Target, light: bool, iterations: int = 3) -> np.ndarray:
    """Circle centres refined on ``gray`` as grey-value-weighted centroids.

    Each circle is sampled in a disc of radius 0.45 times the distance to its nearest grid
    neighbour (so no other circle enters; circles do not touch), on at most 97 x 97 pixels; the
    weight of a pixel is how much darker (``light``: lighter) it is than the mid level between
    the disc's 5th and 95th percentile. A symmetric blob inside the disc has its centroid at
    its centre whatever the disc's position, so three re-centred passes remove the start's
    error (the reduction factor of the image the grid was found on). A centre without
    contrast, or that would move by more than a third of the disc, keeps its start.
    """
    h, w = gray.shape
    radius = 0.45 * _neighbour_distance(pts, target)
    rmax = int(np.ceil(radius.max()))
    step = max(1, int(np.ceil(rmax / 48)))
    o = np.arange(-rmax, rmax + 1, step)
    off = np.stack(np.meshgrid(o, o), axis=-1).reshape(-1, 2)
    start = pts.copy()
    c = pts.copy()
    for _ in range(iterations):
        xy = np.rint(c)[:, None, :] + off[None]  # (M, P, 2) pixel centres
        inside = (xy[..., 0] >= 0) & (xy[..., 1] >= 0) & (xy[..., 0] <= w - 1) & (xy[..., 1] <= h - 1)
        disc = np.sum((xy - c[:, None, :]) ** 2, axis=2) <= radius[:, None] ** 2
        xi = np.clip(xy[..., 0], 0, w - 1).astype(np.intp)
        yi = np.clip(xy[..., 1], 0, h - 1).astype(np.intp)
        vals = np.where(inside & disc, gray[yi, xi].astype(np.float64), np.nan)
        lo, hi = np.nanpercentile(vals, [5, 95], axis=1)
        mid = 0.5 * (lo + hi)[:, None]
        wgt = np.nan_to_num(vals - mid if light else mid - vals, nan=0.0).clip(0.0, None)
        total = wgt.sum(axis=1)
        ok = (total > 0) & (hi - lo > 10.0)
        new = (wgt[..., None] * xy).sum(axis=1) / np.where(total > 0, total, 1.0)[:, None]
        c = np.where(ok[:, None], new, c)
    far = np.linalg.norm(c - start, axis=1) > radius / 3
    c[far] = start[far]
    return c


def _detect_circles(levels: _Levels, target: Target) -> Detection:
    tried, rejected = [], []
    k = levels.factor(CIRCLES_PIXELS)
    gray = levels[k]
    for name, img, pts in _circle_attempts(gray, target):
        label = _scaled(name, k)
        tried.append(label)
        if pts is None:
            continue
        bad = _irregular(pts, target)
        if bad is not None:
            rejected.append(f"{label}: {bad}")
            continue
        side = _circles_continue(img, target, pts)
        if side is not None:
            rejected.append(f"{label} found {target.cols}x{target.rows} circles of a larger grid (it continues "
                            f"beyond the {side} side)")
            continue
        if k > 1:
            pts = _refine_centres(levels.full, _to_level(pts, k, 1), target, light=img is not gray)
        pts, mirrored = _right_handed(pts, target)
        return Detection(pts, label, None, target.has_unique_order, False, mirrored, None)
    what = "symmetric" if target.kind == "circles" else "asymmetric"
    reason = f"{what} circle grid of {target.cols}x{target.rows} not found (tried {', '.join(tried)})"
    if rejected:
        reason += "; " + "; ".join(rejected)
    return Detection(None, None, reason)


# ----------------------------------------------------------------------------- public API
def _check_detector(detector: str) -> None:
    if detector not in _DETECTORS:
        raise InputError(f"detector must be one of {', '.join(_DETECTORS)}, got {detector!r}")


def _detect_levels(levels: _Levels, target: Target, refine: bool, detector: str) -> Detection:
    if target.kind == "chessboard":
        return _detect_chessboard(levels, target, refine, detector)
    if target.kind in ("charuco", "aprilgrid"):
        return _detect_identified(levels.full, target)
    return _detect_circles(levels, target)


def detect(image: np.ndarray, target: Target | str, *, refine: bool = True, detector: str = "auto") -> Detection:
    """Find ``target`` in one image.

    Parameters
    ----------
    image
        (H, W) grey or (H, W, 3) BGR image; 8-bit (other numeric types are rescaled from their
        min..max to 0..255). Any size: the detectors run on a reduced copy of a large image and
        the points are refined on the full one (see the module docstring).
    target
        A :class:`Target` or its description (``chessboard:9x6:30mm``).
    refine
        Refine chessboard corners with ``cv2.cornerSubPix`` (see the module docstring).
    detector
        Chessboards: ``"auto"`` (the classic detector, then SB), ``"sb"`` (only
        ``findChessboardCornersSB``, at two scales) or ``"classic"`` (only
        ``findChessboardCorners``, always refined). Ignored for circle grids.

    Returns
    -------
    Detection
        ``points`` (N, 2) float64 pixels, (0, 0) = centre of the top-left pixel, in the order of
        ``target.object_points()``; or ``points=None`` with the ``reason``.
    """
    target = parse_target(target)
    _check_detector(detector)
    refine = check_bool(refine, "refine")
    return _detect_levels(_Levels(as_gray8(image)), target, refine, detector)


def _detect_identified(gray: np.ndarray, target) -> Detection:
    """ChArUco and AprilGrid (:mod:`planecal.targets.boards`): any subset of identified points."""
    pts, ids, what = target.detect(gray)
    if pts is None:
        return Detection(None, None, what)
    return Detection(pts, what, None, True, False, False, None, ids)


@dataclass
class ImageScan:
    """Detections in a list of images, folders and videos (:func:`scan_images`).

    Attributes
    ----------
    target
        The target looked for.
    image_size
        ``(width, height)`` of the images (all equal), or None if none could be read.
    detections
        View name (file base name, or ``frame000123`` for a video frame) -> :class:`Detection`,
        in input order. Unreadable files have ``points=None`` and ``unreadable: <problem>`` as
        ``reason``.
    paths
        View name -> file path (the video file for a video frame).
    frames
        View name -> frame number, for the views that are video frames.
    """

    target: Target
    image_size: tuple[int, int] | None
    detections: dict[str, Detection] = field(default_factory=dict)
    paths: dict[str, Path] = field(default_factory=dict)
    frames: dict[str, int] = field(default_factory=dict)
    _thumbnails: dict[str, np.ndarray] = field(default_factory=dict, repr=False)

    @property
    def found(self) -> list[str]:
        """Names of the images (views) in which the target was found, in input order."""
        return [n for n, d in self.detections.items() if d.found]

    @property
    def skipped(self) -> dict[str, str]:
        """Name -> reason for every image without a detection (not found or unreadable)."""
        return {n: d.reason or "not found" for n, d in self.detections.items() if not d.found}

    @property
    def unreadable(self) -> list[str]:
        """Names of the images that could not be read (a subset of :attr:`skipped`)."""
        return [n for n, r in self.skipped.items() if r.startswith(_UNREADABLE)]

    @property
    def not_found(self) -> list[str]:
        """Names of the images that were read but show no (whole) target."""
        bad = set(self.unreadable)
        return [n for n in self.skipped if n not in bad]

    def observations(self, *, min_views: int = 3, least: int = 1) -> Observations:
        """The detections as :class:`Observations` (float64 points, ``ids`` = point index; a
        detection with ``ids`` gives a view of those points only).

        ``least`` is the smallest ``min_views`` the caller's work accepts (a calibration: 3):
        the error's hint suggests a lower ``min_views`` only down to it.

        Raises
        ------
        DetectionError
            If the target was found in fewer than ``min_views`` images.
        """
        min_views = _check_min_views(min_views)
        if len(self.found) < min_views:
            raise _too_few(self, min_views, least)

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
        if len(views) < min_views:
            shown = _listed(f"  {n}: {r.removeprefix('left out: ')}" for n, r in degenerate.items())
            raise DetectionError(
                f"target {self.target.spec} found in {len(self.found)} of {len(self.detections)} image(s) but usable "
                f"in {len(views)}, at least {min_views} needed; left out:\n" + "\n".join(shown),
                hint=f"add images that show more of the board (at least {MIN_BOARD_POINTS} points, not all on one "
                     "line, in a view)")
        return Observations(
            self.image_size,
            views,
            target=self.target.spec,
            units=self.target.unit,
            skipped=list(self.skipped) + list(degenerate),
            skipped_reasons={**self.skipped, **degenerate},
        )


_UNREADABLE = "unreadable: "
_N_THUMBNAILS = 3  # failed images kept (reduced) for the pattern-size suggestion


def _check_min_views(min_views) -> int:
    if isinstance(min_views, bool) or not isinstance(min_views, int | np.integer) or min_views < 1:
        raise InputError(f"min_views must be a positive integer, got {min_views!r}")
    return int(min_views)


def _scan_one(payload, target: Target, refine: bool, detector: str):
    """Worker task: read (a path) or take (a decoded video frame) one image and detect.

    Returns ``(detection, (width, height) or None, problem or None, thumbnail or None)``; the
    thumbnail (the image reduced to at most 640 x 512 pixels) only when the target was not found.
    """
    if isinstance(payload, np.ndarray):
        gray, problem = payload, None
    else:
        gray, problem = read_image(payload)
    if gray is None:
        return Detection(None, None, _UNREADABLE + problem), None, problem, None
    levels = _Levels(gray)
    det = _detect_levels(levels, target, refine, detector)
    thumb = None if det.found else levels[levels.factor(_SUGGEST_PIXELS)]
    return det, (int(gray.shape[1]), int(gray.shape[0])), None, thumb


def scan_images(
    paths: Sequence[str | os.PathLike] | str | os.PathLike | FrameSource,
    target: Target | str,
    *,
    progress: Callable[[int, int, str, bool], None] | None = None,
    warn: Callable[[str], None] | None = None,
    refine: bool = True,
    detector: str = "auto",
    every: int = 1,
    jobs: int | None = None,
) -> ImageScan:
    """Detect ``target`` in every image, folder and video; see :func:`detect_images` for the arguments
    (``paths`` may also be a :class:`planecal.sources.FrameSource` already opened: it is taken over,
    its videos not opened again).

    Returns every per-image :class:`Detection` (with the reasons of the failures), without
    requiring a minimum number of views.
    """
    target = parse_target(target)
    _check_detector(detector)
    refine = check_bool(refine, "refine")
    warn = warn if warn is not None else (lambda msg: warnings.warn(msg, UserWarning, stacklevel=3))
    source = FrameSource(paths, every=every, warn=warn)
    scan = ImageScan(target, None)
    first: Path | None = None
    frames: deque = deque()
    produced = [0, False]  # frames handed out; source exhausted

    def payloads():
        for frame, payload in source:
            frames.append(frame)
            produced[0] += 1
            yield payload
        produced[1] = True

    task = functools.partial(_scan_one, target=target, refine=refine, detector=detector)
    with WorkerPool(task, jobs) as pool:
        for k, (ok, value) in enumerate(pool.map(payloads())):
            frame = frames.popleft()
            name, path = frame.name, frame.path
            what = path if frame.index is None else f"{path} frame {frame.index}"
            if not ok:
                if not isinstance(value, WorkerDied):
                    raise value
                value = (Detection(None, None, f"{_UNREADABLE}detection failed: {value}"), None, str(value), None)
            det, size, problem, thumb = value
            scan.paths[name] = path
            if frame.index is not None:
                scan.frames[name] = frame.index
            if problem is not None:
                warn(f"{what} {problem}; skipped")
            elif scan.image_size is None:
                scan.image_size, first = size, what
            elif size != scan.image_size:
                raise InputError(
                    f"image {what} is {size[0]}x{size[1]} pixels but {first} is "
                    f"{scan.image_size[0]}x{scan.image_size[1]}",
                    hint="all images of one camera must have the same size; remove the odd file or "
                    "calibrate it separately",
                )
            scan.detections[name] = det
            if thumb is not None and len(scan._thumbnails) < _N_THUMBNAILS:
                scan._thumbnails[name] = thumb
            if progress is not None:
                n = produced[0] if produced[1] else max(source.estimate, produced[0])
                progress(k, n, name, det.found)
    for frame, why in source.lost:  # (the video's warning named them): skipped, with the reason
        scan.detections.setdefault(frame.name, Detection(None, None, _UNREADABLE + why))
        scan.paths.setdefault(frame.name, frame.path)
        scan.frames.setdefault(frame.name, frame.index)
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
    every: int = 1,
    jobs: int | None = None,
) -> Observations:
    """Detect ``target`` in images, folders and videos and collect the views as :class:`Observations`.

    Parameters
    ----------
    paths
        Image files (any format OpenCV reads; read as 8-bit grey, EXIF orientation ignored so
        that the pixel grid is the sensor's; more than 8 bits scaled by the 0.1-99.9 % range of the data),
        folders (every image inside, in natural order) and video files (every ``every``-th
        frame; views ``frame000123``), see :mod:`planecal.sources`. Views are named by file base
        name, which must be unique.
    target
        A :class:`Target` or its description.
    progress
        ``progress(i, n, name, found)``, called after image ``i`` (0-based) of ``n``, in input
        order (``n`` is estimated from the container for videos, exact at the last frame).
    min_views
        Minimum number of images in which the target must be found.
    warn
        ``warn(message)`` for files that cannot be read (default: :func:`warnings.warn`).
    refine, detector
        Chessboard options of :func:`detect`.
    every
        Frame step of videos (1 = every frame).
    jobs
        Worker processes (default: every core this process may use; 0 = detect in the calling
        process).

    Returns
    -------
    Observations
        One view per image in which the target was found (input order); ``skipped`` names the
        other images (not found or unreadable); ``target`` is the canonical description and
        ``units`` the target's unit.

    Raises
    ------
    InputError
        No files, a missing file, a folder without images, a video that cannot be opened or has
        no frame, duplicate file names, images of different sizes (the message names the odd
        file), ``every`` or ``jobs`` out of range.
    DetectionError
        The target was found in fewer than ``min_views`` images; the message lists every image
        and why it failed, the hint says how to count the pattern (and suggests a pattern
        size that is found, if a neighbouring one is).
    """
    min_views = _check_min_views(min_views)
    scan = scan_images(paths, target, progress=progress, warn=warn, refine=refine, detector=detector,
                       every=every, jobs=jobs)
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


def _suggest(scan: ImageScan) -> str | None:
    """A neighbouring pattern size found (whole) in one of the first failed images, if any.

    Runs on the reduced copies the workers returned (at most 640 x 512 pixels), so each
    try is bounded; circle grids are tried on the first failed image only (5 attempts each).
    """
    items = list(scan._thumbnails.items())
    if scan.target.kind != "chessboard":
        items = items[:1]
    for name, small in items:
        levels = _Levels(small)
        for cand in _neighbour_sizes(scan.target):
            if cand.kind == "chessboard":
                pts = _classic(small, cand)
                if pts is not None:
                    pts, w, _ = _subpix(small, pts, cand)
                    if _check_chessboard(small, cand, pts, w) is None:
                        return f"{cand.spec} is found in {name}"
            elif _detect_circles(levels, cand).found:
                return f"{cand.spec} is found in {name}"
    return None


def _listed(lines, most: int = 20) -> list[str]:
    """The first ``most`` lines of a per-image list for a message, and how many more there are."""
    lines = list(lines)
    return lines if len(lines) <= most else lines[:most] + [f"  ... and {len(lines) - most} more"]


def _too_few(scan: ImageScan, min_views: int, least: int = 1) -> DetectionError:
    t = scan.target
    n, k = len(scan.detections), len(scan.found)
    lines = _listed(f"  {name}: {reason}" for name, reason in scan.skipped.items())
    if n and len(scan.unreadable) == n:
        return DetectionError(
            f"none of the {n} image(s) could be read:\n" + "\n".join(lines),
            hint="pass image files OpenCV can read (JPEG, PNG, TIFF, BMP, ...), a folder of them or a video",
        )
    msg = f"target {t.spec} found in {k} of {n} image(s), at least {min_views} needed"
    if lines:
        msg += "; images without a detection:\n" + "\n".join(lines)
    fewer = f"lower the required number of views with min_views={k} (found in: {', '.join(scan.found)})"
    if not scan.not_found:  # every image read shows the board: the pattern is right, the images are too few
        return DetectionError(msg, "add images that show the whole board" + (f"; or {fewer}" if k >= least else ""))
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
                f"{' and legacy layout' if t.kind == 'charuco' else ''}; at least {MIN_BOARD_POINTS} corners, "
                "not all on one line, must be seen in a view")
    suggestion = None if t.kind in ("charuco", "aprilgrid") else _suggest(scan)
    if suggestion:
        hint += f"; {suggestion}"
    if k >= least:
        hint += f"; or {fewer}"
    return DetectionError(msg, hint)
