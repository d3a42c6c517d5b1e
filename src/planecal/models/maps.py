"""Undistortion and stereo-rectification maps for every camera model of the registry.

A map tells, for each pixel of an output image taken by an ideal pinhole camera ``K_new``
rotated by ``R`` (``X_new = R X_src``), where to sample the source image::

    ray_src = R^T K_new^-1 (u, v, 1)^T,    (map_x, map_y)(u, v) = camera.project(ray_src)

so it needs only the source model's projection (the one every model of the registry has, with
its own distortion, forward or correction, perspective or wide): no model is approximated by
OpenCV's. For an OpenCV model this is what ``cv2.initUndistortRectifyMap(K, D, R, K_new, ...)``
computes (equal to 1e-3 px, ``tests/models/test_maps.py``); OpenCV's own function ignores the
source skew, this one does not. Pixels whose ray the source cannot see (behind the camera, or
beyond the fold of an OpenCV lens's radial profile, where OpenCV samples a folded-back copy of
the image's rim) hold :data:`INVALID`; they and the pixels whose source position lies outside the source image
(the black border, whose map values are kept as OpenCV's) are False in ``valid``.
docs/user_guide.md, "Undistort and rectify".

The new camera matrix for a given ``alpha`` follows OpenCV's ``getOptimalNewCameraMatrix``
definition: the source image's border, unprojected and seen by the new camera, bounds an inner
rectangle (every output pixel has a source pixel: ``alpha = 0``) and an outer one (every source
pixel is in the output: ``alpha = 1``); ``alpha`` interpolates the scale and principal point.
The border is sampled densely (every few pixels, OpenCV: 9 points per side), so the values
differ slightly from OpenCV's.

Rectification (:func:`rectify_pair`) turns both cameras of a pair by Bouguet's rule (as
``cv2.stereoRectify``: each camera turns by half the relative rotation, then both so that the
baseline is the x axis, or the y axis for a vertical pair) and gives them one camera matrix with
square pixels, a common principal point (zero disparity at infinity) and the same rows.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from .._errors import InputError
from ..geometry.pose import Pose
from ..geometry.rotation import R_from_rotvec, rotvec_from_R
from .camera import Camera

__all__ = [
    "INVALID",
    "PixelMap",
    "StereoRectification",
    "camera_map",
    "new_camera_matrix",
    "undistort_map",
    "rectify_pair",
    "check_alpha",
]

#: Map value of an output pixel whose ray the source camera does not see (outside any image).
INVALID = -1.0e6

_CHUNK = 1 << 20  # output pixels per vectorised block (bounded memory for 48 MP images)
_MIN_Z = 1e-6  # rays with z below this (unit length) do not bound the new image


def check_alpha(alpha) -> float | None:
    """``alpha`` as a float in [0, 1] or None, else :class:`InputError`."""
    if alpha is None:
        return None
    if isinstance(alpha, bool) or not isinstance(alpha, int | float | np.integer | np.floating):
        raise InputError(f"alpha must be a number in [0, 1], got {alpha!r}")
    a = float(alpha)
    if not 0.0 <= a <= 1.0:
        raise InputError(f"alpha must be in [0, 1], got {alpha!r}",
                         hint="0 keeps only pixels every source pixel covers (no black border), 1 keeps every "
                         "source pixel")
    return a


def _size(size, camera: Camera) -> tuple[int, int]:
    if size is None:
        return camera.image_size
    try:
        w, h = (int(x) for x in size)
        ok = all(float(x) == int(x) for x in size) and w >= 1 and h >= 1
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise InputError(f"size must be (width, height) in whole pixels >= 1, got {size!r}")
    if w * h > MAX_MAP_PIXELS:
        raise InputError(f"size {w}x{h} is {w * h / 1e6:.0f} megapixels: its maps would take "
                         f"{w * h * 8 / 2**30:.1f} GiB (at most {MAX_MAP_PIXELS // 10**6} megapixels)",
                         hint="give the size of the output images, e.g. the camera's own")
    return w, h


#: Output pixels a map may have (two float32 maps of 8 bytes per pixel: 2 GiB at this size).
MAX_MAP_PIXELS = 256 * 10**6


def _rotation(R) -> np.ndarray:
    if R is None:
        return np.eye(3)
    R = np.asarray(R, dtype=np.float64)
    if R.shape != (3, 3) or not np.isfinite(R).all() or not np.allclose(R.T @ R, np.eye(3), atol=1e-9) \
            or np.linalg.det(R) < 0:
        raise InputError(f"R must be a 3x3 rotation matrix, got {R.tolist()}")
    return R


def _check_K(K) -> np.ndarray:
    K = np.asarray(K, dtype=np.float64)
    if K.shape != (3, 3) or not np.isfinite(K).all() or K[0, 0] <= 0 or K[1, 1] <= 0 \
            or np.any(K[2] != (0.0, 0.0, 1.0)) or K[1, 0] != 0.0:
        raise InputError(f"new camera matrix must be [[fx, s, cx], [0, fy, cy], [0, 0, 1]] with fx, fy > 0, "
                         f"got {K.tolist()}")
    return K


@dataclass
class PixelMap:
    """Where each pixel of an output image samples the source image.

    Attributes
    ----------
    map_x, map_y
        (height, width) float32 source pixel coordinates (docs/conventions.md §1: (0, 0) is the centre of
        the top-left pixel), :data:`INVALID` where the source camera does not see the output pixel's
        ray. ``cv2.remap(image, map_x, map_y, cv2.INTER_LINEAR)`` applies the map.
    valid
        (height, width) bool: the source camera sees the ray of the output pixel and its source
        position lies on the source image (``-0.5 <= map_x <= width - 0.5``, ``-0.5 <= map_y <=
        height - 0.5``, the image's pixel area); False on the black border.
    camera
        The source camera.
    K
        (3, 3) camera matrix of the output image (a pinhole camera without distortion).
    R
        (3, 3) rotation from the source camera frame to the output frame (``X_new = R X_src``).
    size
        ``(width, height)`` of the output image.
    """

    map_x: np.ndarray
    map_y: np.ndarray
    valid: np.ndarray
    camera: Camera
    K: np.ndarray
    R: np.ndarray
    size: tuple[int, int]

    @property
    def new_camera(self) -> Camera:
        """The output image's camera: a ``pinhole`` of matrix :attr:`K` (in the output frame)."""
        K = self.K
        return Camera("pinhole", [K[0, 0], K[1, 1], K[0, 2], K[1, 2], K[0, 1]], self.size)

    def apply(self, image: np.ndarray, *, interpolation: str = "linear", border_value: float = 0) -> np.ndarray:
        """The output image: ``image`` (the source camera's, any channels) resampled by the map.

        ``interpolation``: ``"nearest"``, ``"linear"`` (default), ``"cubic"`` or ``"lanczos"``;
        pixels outside the source image or not seen get ``border_value``.
        """
        import cv2  # the image layer of OpenCV; the maps themselves need only numpy

        modes = {"nearest": cv2.INTER_NEAREST, "linear": cv2.INTER_LINEAR, "cubic": cv2.INTER_CUBIC,
                 "lanczos": cv2.INTER_LANCZOS4}
        if interpolation not in modes:
            raise InputError(f"interpolation must be one of {', '.join(modes)}, got {interpolation!r}")
        img = np.asarray(image)
        if img.ndim in (2, 3) and not remappable(img):
            channels = f" with {img.shape[2]} channels" if img.ndim == 3 else ""
            raise InputError(f"the image is an array of {img.dtype}{channels}; images are uint8, uint16, int16, "
                             "float32 or float64, with 1 to 4 channels",
                             hint="convert it, e.g. image.astype(np.float32)")
        if img.ndim not in (2, 3) or img.shape[1::-1] != tuple(self.camera.image_size):
            shape = "x".join(str(s) for s in img.shape[1::-1]) if img.ndim >= 2 else str(img.shape)
            raise InputError(f"the image is {shape} pixels but the camera's image is "
                             f"{self.camera.image_size[0]}x{self.camera.image_size[1]}",
                             hint="undistort images of the calibrated camera, at the calibrated size")
        return cv2.remap(img, self.map_x, self.map_y, modes[interpolation], borderMode=cv2.BORDER_CONSTANT,
                         borderValue=border_value)

    def forward(self, pixels) -> np.ndarray:
        """Output pixels ``(..., 2)`` of source pixels ``(..., 2)`` (NaN where the source cannot unproject)."""
        rays, ok = self.camera.unproject(pixels)
        X = rays @ (self.K @ self.R).T
        with np.errstate(invalid="ignore", divide="ignore"):
            uv = X[..., :2] / X[..., 2:3]
        uv[~ok | ~(X[..., 2] > 0)] = np.nan
        return uv


#: Image types ``cv2.remap`` takes (not int8, int32, int64, bool).
_REMAP_DTYPES = tuple(np.dtype(t) for t in (np.uint8, np.uint16, np.int16, np.float32, np.float64))


def remappable(img: np.ndarray) -> bool:
    """Whether :meth:`PixelMap.apply` takes ``img`` (its type and channels)."""
    return img.dtype in _REMAP_DTYPES and (img.ndim == 2 or (img.ndim == 3 and 1 <= img.shape[2] <= 4))


def camera_map(camera: Camera, K_new, R=None, size=None) -> PixelMap:
    """The map of an output pinhole camera ``K_new`` turned by ``R`` from ``camera`` (see the module).

    Parameters
    ----------
    camera
        Source camera (any registered model).
    K_new
        (3, 3) output camera matrix (pixels).
    R
        (3, 3) rotation ``X_new = R X_src`` (default identity).
    size
        Output ``(width, height)`` (default: the source image size).

    Returns
    -------
    PixelMap
    """
    K_new = _check_K(K_new)
    R = _rotation(R)
    w, h = _size(size, camera)
    sw, sh = camera.image_size
    M = R.T @ np.linalg.inv(K_new)  # output pixel (u, v, 1) -> ray in the source frame
    map_x = np.empty((h, w), np.float32)
    map_y = np.empty((h, w), np.float32)
    valid = np.empty((h, w), bool)
    u = np.arange(w, dtype=np.float64)
    rows = max(1, _CHUNK // w)
    # an OpenCV lens's rays beyond the fold of its radial profile project onto pixels that rays inside it
    # already image (its unproject gives them no ray): sampled, they put a folded-back copy of the image's
    # rim around the output (18 % of the output of a k1 = -0.5 camera undistorted at its own K)
    fold = camera.lens.fold_radius2(camera.params) if hasattr(camera.lens, "fold_radius2") else np.inf
    for r0 in range(0, h, rows):  # blocks of rows: every block is one vectorised projection
        v = np.arange(r0, min(h, r0 + rows), dtype=np.float64)
        rays = u[None, :, None] * M[:, 0] + v[:, None, None] * M[:, 1] + M[:, 2]
        pix = camera.project(rays)
        seen = np.isfinite(pix).all(axis=-1)
        if np.isfinite(fold):
            with np.errstate(invalid="ignore", divide="ignore"):
                seen &= (rays[..., 0] ** 2 + rays[..., 1] ** 2) < fold * rays[..., 2] ** 2
        pix[~seen] = INVALID
        map_x[r0:r0 + len(v)] = pix[..., 0]
        map_y[r0:r0 + len(v)] = pix[..., 1]
        valid[r0:r0 + len(v)] = seen & (pix[..., 0] >= -0.5) & (pix[..., 0] <= sw - 0.5) \
            & (pix[..., 1] >= -0.5) & (pix[..., 1] <= sh - 0.5)
    return PixelMap(map_x, map_y, valid, camera, K_new, R, (w, h))


def _border_rays(camera: Camera, step: float = 4.0) -> tuple[np.ndarray, ...]:
    """Unit rays of the source image's border: (left, right, top, bottom) edges, each (n, 3)."""
    w, h = camera.image_size
    nu = max(9, int(np.ceil((w - 1) / step)) + 1)
    nv = max(9, int(np.ceil((h - 1) / step)) + 1)
    us = np.linspace(0.0, w - 1.0, nu)
    vs = np.linspace(0.0, h - 1.0, nv)
    edges = (np.c_[np.zeros(nv), vs], np.c_[np.full(nv, w - 1.0), vs],
             np.c_[us, np.zeros(nu)], np.c_[us, np.full(nu, h - 1.0)])
    out = []
    for e in edges:
        d, ok = camera.backproject(e)
        # a perspective lens images every ray up to its border: a point it cannot unproject is a fold of its
        # fitted distortion, and the rectangles would be of another border (a wide-angle lens's image circle
        # may end inside the image: its corners have no ray)
        if not ok.all() and camera.lens.family == "perspective":
            k = int(np.count_nonzero(~ok))
            raise InputError(
                f"the {camera.model} camera's model maps no ray onto {k} points of its image border (its fitted "
                "distortion folds before the image edges, e.g. the corners: the calibration's views did not reach "
                "there, or the lens is wider than the model describes), so no new view can be fitted to its image",
                hint="calibrate with views near the image corners and edges, or with fewer distortion terms, or "
                     "(a lens this wide) with a wide-angle model (model='kb4', or model='auto'); "
                     "or give the new camera matrix explicitly")
        out.append(d[ok])
    return tuple(out)


def _rectangles(camera: Camera, R: np.ndarray, alpha: float) -> tuple[np.ndarray, np.ndarray | None]:
    """Inner and outer rectangles ``(x0, y0, x1, y1)`` of the border in normalised output coordinates.

    The outer one is None for ``alpha = 0`` (not needed). Refused (:class:`InputError`, naming the
    angle): ``alpha > 0`` when the border reaches 90 degrees or more from the new camera's axis
    (a pinhole image holds no such ray, so no pinhole view keeps every source pixel: the rays just
    below 90 degrees would set a focal length near 0 and cut the rest without a word); and any
    ``alpha`` when a whole edge of the border lies beyond 90 degrees (no rectangle of the new view
    is filled by the image).
    """
    parts, reach = [], 0.0
    for d in _border_rays(camera):
        X = d @ R.T
        if len(X):
            reach = max(reach, float(np.degrees(np.arccos(np.clip(X[:, 2].min(), -1.0, 1.0)))))
        X = X[X[:, 2] > _MIN_Z]
        parts.append(X[:, :2] / X[:, 2:3])
    beyond = reach >= 90.0 - np.degrees(_MIN_Z)
    if any(len(p) == 0 for p in parts):
        raise InputError(f"the {camera.model} camera's image border reaches {reach:.1f} degrees from the new "
                         "camera's axis, a whole edge of it beyond 90 degrees: no pinhole view is filled by the "
                         "image (a pinhole image holds only rays within 90 degrees of its axis)",
                         hint="use alpha=None (the camera's own focal length and principal point) or give K_new")
    if alpha > 0 and beyond:
        raise InputError(f"alpha {alpha:g} needs the pinhole view that keeps every source pixel (alpha 1), and "
                         f"there is none: the {camera.model} camera's image border reaches {reach:.1f} degrees from "
                         "the new camera's axis, and a pinhole image holds only rays within 90 degrees of its axis",
                         hint="use alpha=0 (no black border), alpha=None (the camera's own focal length and "
                              "principal point) or give K_new")
    left, right, top, bottom = parts
    inner = np.array([left[:, 0].max(), top[:, 1].max(), right[:, 0].min(), bottom[:, 1].min()])
    outer = None
    if alpha > 0:
        allp = np.vstack(parts)
        outer = np.array([allp[:, 0].min(), allp[:, 1].min(), allp[:, 0].max(), allp[:, 1].max()])
    if not (inner[2] > inner[0] and inner[3] > inner[1]):
        raise InputError(f"the {camera.model} camera's image has no inner rectangle in the new view",
                         hint=("use a larger alpha or " if alpha < 1 else "")
                         + "give the new camera matrix explicitly")
    return inner, outer


def new_camera_matrix(camera: Camera, alpha: float, *, size=None, R=None) -> np.ndarray:
    """OpenCV's ``getOptimalNewCameraMatrix`` for any model (see the module): a 3x3 matrix without skew.

    ``alpha`` in [0, 1]: 0 every output pixel is seen, 1 every source pixel is kept. A camera
    whose image border reaches 90 degrees or more from the axis (a fisheye) has no pinhole view that
    keeps every source pixel: ``alpha > 0`` is refused for it (:class:`InputError` naming the
    angle; ``alpha = 0`` works while no whole edge of the image lies beyond 90 degrees).
    """
    a = check_alpha(alpha)
    if a is None:
        raise InputError("alpha must be a number in [0, 1], got None")
    w, h = _size(size, camera)
    inner, outer = _rectangles(camera, _rotation(R), a)
    f0 = np.array([(w - 1) / (inner[2] - inner[0]), (h - 1) / (inner[3] - inner[1])])
    c0 = -f0 * inner[:2]
    if outer is None:
        return np.array([[f0[0], 0.0, c0[0]], [0.0, f0[1], c0[1]], [0.0, 0.0, 1.0]])
    f1 = np.array([(w - 1) / (outer[2] - outer[0]), (h - 1) / (outer[3] - outer[1])])
    c1 = -f1 * outer[:2]
    f = f0 * (1 - a) + f1 * a
    c = c0 * (1 - a) + c1 * a
    return np.array([[f[0], 0.0, c[0]], [0.0, f[1], c[1]], [0.0, 0.0, 1.0]])


def undistort_map(camera: Camera, *, alpha: float | None = None, size: tuple[int, int] | None = None,
                  K_new: ArrayLike | None = None) -> PixelMap:
    """The map that undistorts images of ``camera``.

    Parameters
    ----------
    camera
        Any calibrated camera (:class:`~planecal.Camera`).
    alpha
        None (default): the output camera is ``camera``'s ``fx, fy, cx, cy`` without skew (as
        ``cv2.undistort``); a number in [0, 1]: :func:`new_camera_matrix` (0 no black border,
        1 every source pixel kept).
    size
        Output ``(width, height)`` (default: the camera's image size).
    K_new
        An explicit (3, 3) output camera matrix (pixels; instead of ``alpha``).

    Returns
    -------
    PixelMap
        ``.apply(image)`` undistorts an image; ``.new_camera`` is the camera of the output;
        ``map_x``, ``map_y`` are (H, W) float32 source coordinates (``cv2.remap``'s maps).

    Raises
    ------
    InputError
        ``camera`` not a :class:`~planecal.Camera`, ``alpha`` outside [0, 1] (or ``alpha > 0`` for a
        camera that reaches 90 degrees off the axis), both ``alpha`` and ``K_new``, a bad ``size`` or
        ``K_new``.

    Examples
    --------
    >>> cam = Camera("opencv5", [500, 500, 320, 240, 0, -0.2, 0.05, 0, 0, 0], (640, 480))
    >>> m = undistort_map(cam, alpha=0)
    >>> m.map_x.shape
    (480, 640)
    """
    if not isinstance(camera, Camera):
        what = type(camera).__name__
        raise InputError(f"undistort_map needs a Camera, got {what}",
                         hint="pass result.camera for a calibration result" if hasattr(camera, "camera") else
                         "e.g. planecal.load('camera.json').camera")
    a = check_alpha(alpha)
    if K_new is not None and a is not None:
        raise InputError("give alpha or K_new, not both")
    if K_new is None:
        if a is None:
            fx, fy, cx, cy = camera.params[:4]
            K_new = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
        else:
            K_new = new_camera_matrix(camera, a, size=size)
    return camera_map(camera, K_new, None, size)


@dataclass
class StereoRectification:
    """Rectification of a stereo pair: turned cameras whose epipolar lines are image rows (or columns).

    Attributes
    ----------
    names
        The two cameras, ``(first, second)``.
    R1, R2
        (3, 3) rotations from each camera frame to its rectified frame (``cv2.stereoRectify``'s R1, R2).
    P1, P2
        (3, 4) projection matrices of the rectified cameras in the rectified frame of the first:
        ``P2[0, 3] = -f B`` (horizontal) or ``P2[1, 3] = -f B`` (vertical), B the baseline in the
        rig's unit.
    Q
        (4, 4) disparity-to-depth matrix (``cv2.reprojectImageTo3D``).
    size
        ``(width, height)`` of the rectified images.
    vertical
        True if the cameras are stacked (epipolar lines are columns).
    cameras
        The two source cameras.
    """

    names: tuple[str, str]
    R1: np.ndarray
    R2: np.ndarray
    P1: np.ndarray
    P2: np.ndarray
    Q: np.ndarray
    size: tuple[int, int]
    vertical: bool
    cameras: tuple[Camera, Camera]
    _maps: tuple[PixelMap, PixelMap] | None = field(default=None, repr=False)

    @property
    def maps(self) -> tuple[PixelMap, PixelMap]:
        """The :class:`PixelMap` of each camera (computed on first use)."""
        if self._maps is None:
            K = self.P1[:, :3]
            self._maps = (camera_map(self.cameras[0], K, self.R1, self.size),
                          camera_map(self.cameras[1], K, self.R2, self.size))
        return self._maps

    def map(self, name: str) -> PixelMap:
        """The map of camera ``name``."""
        if name not in self.names:
            raise InputError(f"no camera {name!r} in this rectification (cameras: {', '.join(self.names)})")
        return self.maps[self.names.index(name)]

    @property
    def baseline(self) -> float:
        """Distance between the camera centres, in the rig's unit."""
        i = 1 if self.vertical else 0
        return float(abs(self.P2[i, 3] / self.P2[i, i]))


def _bouguet(b_from_a: Pose) -> tuple[np.ndarray, np.ndarray, bool]:
    """Rectifying rotations (R1, R2) of Bouguet's rule and whether the pair is vertical."""
    r_half = R_from_rotvec(-0.5 * rotvec_from_R(b_from_a.R))
    t = r_half @ b_from_a.t
    if not np.linalg.norm(t) > 0:
        raise InputError("the two cameras have the same centre: a pair without baseline cannot be rectified")
    idx = 0 if abs(t[0]) >= abs(t[1]) else 1
    axis = np.zeros(3)
    axis[idx] = 1.0 if t[idx] > 0 else -1.0
    w = np.cross(t, axis)
    nw = np.linalg.norm(w)
    if nw > 0:
        w *= np.arccos(np.clip(abs(t[idx]) / np.linalg.norm(t), -1.0, 1.0)) / nw
    wR = R_from_rotvec(w)
    return wR @ r_half.T, wR @ r_half, idx == 1


#: A rectified view that sees less than this share of its camera's image (a coarse lattice of its pixels)
#: is refused (:func:`_check_rectified_views`).
RECTIFIED_MIN_SHARE = 0.01


def _check_rectified_views(cams, rotations, K, size, b_from_a: Pose, names) -> None:
    """Refuse a rectification whose rectified view of a camera sees (almost) nothing of that camera's image.

    That is a pair whose baseline runs (nearly) along the viewing direction (one camera ahead of the
    other): the rectified frames look along the baseline's normal, tens of degrees to 90 degrees from the
    cameras' axes, and with ``alpha=None`` the principal point lands at hundreds of thousands of pixels
    with two empty maps (``b_from_a = (I, [0, 0, 0.1])``: -6e5 px). Measured as the share of a lattice of
    the camera's image whose rays land inside the rectified image (a converging pair at ``alpha=1``, squeezed
    small but whole, keeps all of it)."""
    w, h = size
    t = np.asarray(b_from_a.t, dtype=np.float64)
    bases = (-np.asarray(b_from_a.R).T @ t, t)  # the other camera's centre in each camera's frame
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        for cam, R, name, base in zip(cams, rotations, names, bases):
            sw, sh = cam.image_size
            uu, vv = np.meshgrid(np.linspace(0.0, sw - 1.0, 32), np.linspace(0.0, sh - 1.0, 24))
            d, ok = cam.backproject(np.stack([uu.ravel(), vv.ravel()], -1))
            X = d @ np.asarray(R).T  # (X_new = R X_cam)
            uv = (X[:, :2] / X[:, 2:3]) * np.diag(K)[:2] + K[:2, 2]
            inside = ok & (X[:, 2] > 0) & np.isfinite(uv).all(1) & (uv[:, 0] >= -0.5) & (uv[:, 0] <= w - 0.5) & (
                uv[:, 1] >= -0.5) & (uv[:, 1] <= h - 0.5)
            if inside.mean() < RECTIFIED_MIN_SHARE:
                axis = cam.backproject(np.array([(sw - 1) / 2, (sh - 1) / 2]))[0]
                cos = abs(axis @ base) / max(float(np.linalg.norm(axis) * np.linalg.norm(base)), 1e-300)
                ang = float(np.degrees(np.arccos(min(1.0, cos))))
                raise InputError(
                    f"camera {name}'s rectified view sees {inside.mean():.1%} of its image: the baseline runs "
                    f"{ang:.0f} degrees from camera {name}'s optical axis, so the rectified frames, which look "
                    "along the baseline's normal, turn away from the images (one camera ahead of the other); such "
                    "a pair has no side-by-side rectification",
                    hint="rectify pairs whose cameras stand side by side (or one above the other) and look the same "
                         "way; for a camera ahead of another, match along epipolar lines without rectifying")


def rectify_pair(
    cam_a: Camera,
    cam_b: Camera,
    b_from_a: Pose,
    *,
    alpha: float | None = None,
    size=None,
    names: tuple[str, str] = ("a", "b"),
) -> StereoRectification:
    """Rectify two cameras with relative pose ``b_from_a`` (``X_b = R X_a + t``).

    Parameters
    ----------
    cam_a, cam_b
        The cameras (any registered models).
    b_from_a
        Their relative pose (``cv2.stereoCalibrate``'s ``R, T``), translation in the rig's unit.
    alpha
        None (default): the focal length of the cameras (the smaller ``fy``, ``fx`` for a
        vertical pair) and the principal point where the image centres look; a number in [0, 1]:
        0 every rectified pixel is seen by both cameras, 1 every pixel of both images is kept
        (``cv2.stereoRectify``'s alpha).
    size
        ``(width, height)`` of the rectified images (default: ``cam_a``'s image size).
    names
        The cameras' names (for :meth:`StereoRectification.map`).

    Returns
    -------
    StereoRectification
    """
    a = check_alpha(alpha)
    w, h = _size(size, cam_a)
    R1, R2, vertical = _bouguet(b_from_a)
    if a is None:
        i = 0 if vertical else 1
        f = min(cam_a.params[i], cam_b.params[i])
        centres = []
        for cam, R in ((cam_a, R1), (cam_b, R2)):
            d, ok = cam.backproject(np.array([(cam.image_size[0] - 1) / 2, (cam.image_size[1] - 1) / 2]))
            X = R @ d
            centres.append(X[:2] / X[2])
        c = np.array([(w - 1) / 2, (h - 1) / 2]) - f * np.mean(centres, axis=0)
        fxy = np.array([f, f])
    else:
        ia, oa = _rectangles(cam_a, R1, a)
        ib, ob = _rectangles(cam_b, R2, a)
        inner = np.r_[np.maximum(ia[:2], ib[:2]), np.minimum(ia[2:], ib[2:])]
        outer = inner if oa is None else np.r_[np.minimum(oa[:2], ob[:2]), np.maximum(oa[2:], ob[2:])]
        if not (inner[2] > inner[0] and inner[3] > inner[1]):
            raise InputError("the two cameras' rectified images do not overlap",
                             hint="use alpha=None or a larger alpha")
        span = np.array([w - 1.0, h - 1.0])
        f0 = np.max(span / (inner[2:] - inner[:2]))  # square pixels: zoom until the image is inside
        f1 = np.min(span / (outer[2:] - outer[:2]))  # ... or until all of it fits
        c0 = span / 2 - f0 * (inner[:2] + inner[2:]) / 2
        c1 = span / 2 - f1 * (outer[:2] + outer[2:]) / 2
        fxy = np.full(2, f0 * (1 - a) + f1 * a)
        c = c0 * (1 - a) + c1 * a
    K = np.array([[fxy[0], 0.0, c[0]], [0.0, fxy[1], c[1]], [0.0, 0.0, 1.0]])
    _check_rectified_views((cam_a, cam_b), (R1, R2), K, (w, h), b_from_a, names)
    t_rect = R2 @ b_from_a.t  # the first camera's centre in the second's rectified frame is -t_rect
    i = 1 if vertical else 0
    T = t_rect[i]  # the other components are 0 up to rounding
    P1 = np.c_[K, np.zeros(3)]
    P2 = P1.copy()
    P2[i, 3] = K[i, i] * T
    Q = np.zeros((4, 4))
    Q[0, 0] = Q[1, 1] = 1.0
    Q[0, 3], Q[1, 3] = -c[0], -c[1]
    Q[2, 3] = K[0, 0]
    Q[3, 2] = -1.0 / T
    return StereoRectification(tuple(names), R1, R2, P1, P2, Q, (w, h), vertical, (cam_a, cam_b))
