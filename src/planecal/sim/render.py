"""Images of any planar target through any registered camera model, with known truth.

:func:`render` draws the target's printed sheet (:func:`planecal.targets.layout.target_pattern`)
as the camera sees it from a pose, by inverse mapping: every sub-pixel sample is back-projected
through the camera model (:meth:`Camera.unproject`, exact for every registered model), its ray
is intersected with the board plane ``Z = 0`` and the sheet's reflectance is looked up there.
``S x S`` samples per pixel (at ``u + (k + 1/2) / S - 1/2``) are averaged: the anti-aliased
image of an ideal print with a box pixel. Then, in this order: vignetting (a radial fall-off of
the light), a Gaussian blur (the lens' point spread), additive Gaussian noise, 8-bit
quantisation.

Pixel convention (docs/conventions.md §1): ``image[v, u]`` is the pixel centred at ``(u, v)``; the
truth of a board point is ``camera.project(pose.apply(X))`` (:func:`truth`), in the same
convention.

The back-projection is evaluated on a lattice of half-pixel steps, as the rays of
:meth:`Camera.unproject` (unit rays for the wide models, so that their rays beyond 90 degrees from
the optical axis are drawn too, wherever ``camera.project`` puts them); a pixel whose 9 lattice
samples (corners, edge midpoints, centre) see the same thing is uniform, the others (edges) are
super-sampled, their sub-sample rays interpolated bilinearly from the pixel's corner rays (the
model is smooth: the interpolation error is ``h^2 / 8`` times its second derivative, below
1e-4 px here; the pixel of every lattice ray is checked to 1e-4 px). Pixels the camera maps no
ray onto (outside a fisheye's image circle) show the ``background``. Details of the print
smaller than half a pixel can be missed. Everything is vectorised.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import cv2
import numpy as np
from numpy.typing import DTypeLike

from .._errors import InputError
from ..geometry.pose import Pose
from ..models.camera import Camera
from ..targets.layout import Pattern, target_pattern
from .scene import look_at

if TYPE_CHECKING:
    from ..targets.aprilgrid import AprilGridTarget
    from ..targets.charuco import CharucoTarget
    from ..targets.target import Target

__all__ = ["Occluder", "render", "truth", "visible", "front_view"]


@dataclass(frozen=True)
class Occluder:
    """A disc in the image, in front of the board: centre ``(u, v)``, ``radius`` (px), grey ``value``."""

    u: float
    v: float
    radius: float
    value: float = 90.0


def front_view(target, centre, distance: float, tilt: float, azimuth: float, roll: float = 0.0) -> Pose:
    """``cam_from_board`` of a camera that sees the *printed* side of ``target``.

    As :func:`planecal.sim.scene.view_on_sphere` (``tilt`` from the board normal, ``azimuth`` of the
    tilt, ``roll`` about the optical axis), on the side of the board its printed face points to:
    ``Z < 0`` for the boards whose Z axis points into the board (chessboards, circle grids, ChArUco:
    planecal's and OpenCV's convention), ``Z > 0`` for Kalibr's AprilGrid (``printed_side = +1``).
    A camera on the other side would see the print mirrored.
    """
    side = float(getattr(target, "printed_side", -1))
    T = np.asarray(centre, dtype=np.float64).reshape(3)
    d = np.array([np.sin(tilt) * np.cos(azimuth), np.sin(tilt) * np.sin(azimuth), side * np.cos(tilt)])
    return look_at(T + float(distance) * d, T, (0.0, 1.0, 0.0), roll)


def truth(target, camera: Camera, pose: Pose) -> np.ndarray:
    """True pixels (N, 2) of the target's points (``target.object_points()``) seen from ``pose``."""
    obj = np.asarray(target.object_points(), dtype=np.float64)
    return camera.project(pose.apply(obj))


def visible(uv: np.ndarray, image_size: tuple[int, int], *, margin: float = 0.0,
            occluders: tuple[Occluder, ...] = (), occluder_margin: float = 0.0) -> np.ndarray:
    """Mask of pixels ``uv (N, 2)`` at least ``margin`` inside the image and ``occluder_margin`` off every occluder."""
    uv = np.asarray(uv, dtype=np.float64)
    W, H = image_size
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(uv).all(1) & (uv[:, 0] >= margin - 0.5) & (uv[:, 1] >= margin - 0.5)
        ok &= (uv[:, 0] <= W - 0.5 - margin) & (uv[:, 1] <= H - 0.5 - margin)
        for o in occluders:
            ok &= np.hypot(uv[:, 0] - o.u, uv[:, 1] - o.v) > o.radius + occluder_margin
    return ok


def _tangent_basis(r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors ``(..., 3)`` orthogonal to each other and to the unit rays ``r (..., 3)``.

    The branch-free construction of Duff et al., "Building an orthonormal basis, revisited"
    (JCGT 6(1), 2017), continuous on each side of ``z = 0``; every ray direction is covered, rays
    beyond 90 degrees from the optical axis included.
    """
    x, y, z = r[..., 0], r[..., 1], r[..., 2]
    sign = np.where(z >= 0, 1.0, -1.0)
    a = -1.0 / (sign + z)
    b = x * y * a
    e1 = np.stack([1.0 + sign * x * x * a, sign * b, -sign * x], -1)
    e2 = np.stack([b, sign + y * y * a, -y], -1)
    return e1, e2


def _backproject_lattice(camera: Camera, lat: np.ndarray, step: int = 8) -> np.ndarray:
    """Rays ``(h, w, 3)`` (camera frame) of the pixels of a regular lattice ``(h, w, 2)``; NaN where invalid.

    The rays of :meth:`Camera.unproject`: ``z = 1`` for a perspective camera, unit rays for a
    wide-angle one (which may point sideways or backwards). Exact back-projection on every
    ``step``-th lattice point, interpolated bilinearly in between (and normalised, for the wide
    models), then a Newton step on the forward projection (``camera.project``, Jacobian by
    forward differences: in the plane ``z = 1``, or for a unit ray in the plane orthogonal to it)
    makes every ray exact to 1e-4 px. A ray that is not (its interpolation touched a point the
    camera does not see, near the border of a fisheye's image circle or a distortion fold) is
    back-projected exactly; what still does not reproduce its pixel to 1e-4 px is NaN.
    """
    unit = camera.lens.family == "wide"
    h, w = lat.shape[:2]
    iv = np.unique(np.r_[np.arange(0, h, step), h - 1])
    iu = np.unique(np.r_[np.arange(0, w, step), w - 1])
    coarse, valid = camera.unproject(lat[np.ix_(iv, iu)])
    coarse = np.where(valid[..., None], coarse, np.nan)
    # bilinear interpolation of the coarse rays, separably along v then u
    av = np.interp(np.arange(h), iv, np.arange(len(iv)))
    au = np.interp(np.arange(w), iu, np.arange(len(iu)))
    v0 = np.minimum(np.floor(av).astype(np.intp), len(iv) - 2) if len(iv) > 1 else np.zeros(h, np.intp)
    u0 = np.minimum(np.floor(au).astype(np.intp), len(iu) - 2) if len(iu) > 1 else np.zeros(w, np.intp)
    fv = (av - v0)[:, None, None]
    fu = (au - u0)[None, :, None]
    v1 = np.minimum(v0 + 1, len(iv) - 1)
    u1 = np.minimum(u0 + 1, len(iu) - 1)
    r = ((1 - fv) * ((1 - fu) * coarse[v0][:, u0] + fu * coarse[v0][:, u1])
         + fv * ((1 - fu) * coarse[v1][:, u0] + fu * coarse[v1][:, u1]))
    hstep = 1e-6
    with np.errstate(invalid="ignore", divide="ignore"):
        if unit:
            r = r / np.linalg.norm(r, axis=-1, keepdims=True)
            e1, e2 = _tangent_basis(r)
        else:  # rays at z = 1: steps in that plane
            e1, e2 = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
        uv = camera.project(r)
        ju = (camera.project(r + hstep * e1) - uv) / hstep
        jv = (camera.project(r + hstep * e2) - uv) / hstep
        a, c, b, d = ju[..., 0], ju[..., 1], jv[..., 0], jv[..., 1]
        det = a * d - b * c
        e = uv - lat
        da = (d * e[..., 0] - b * e[..., 1]) / det
        db = (-c * e[..., 0] + a * e[..., 1]) / det
        r = r - da[..., None] * e1 - db[..., None] * e2
        if unit:
            r = r / np.linalg.norm(r, axis=-1, keepdims=True)
        bad = ~(np.abs(camera.project(r) - lat).max(-1) < 1e-4)
    if bad.any():
        exact, ok = camera.unproject(lat[bad])
        with np.errstate(invalid="ignore", divide="ignore"):
            ok &= np.abs(camera.project(exact) - lat[bad]).max(-1) < 1e-4
        r[bad] = np.where(ok[:, None], exact, np.nan)
    return r


def render(
    target: Target | CharucoTarget | AprilGridTarget | Pattern,
    camera: Camera,
    pose: Pose,
    *,
    supersample: int = 4,
    blur: float = 0.0,
    noise: float = 0.0,
    vignetting: float = 0.0,
    dark: float = 30.0,
    light: float = 220.0,
    background: float = 110.0,
    invert: bool = False,
    occluders: tuple[Occluder, ...] = (),
    rng: np.random.Generator | None = None,
    dtype: DTypeLike = np.uint8,
) -> np.ndarray:
    """Image of ``target`` seen by ``camera`` from ``pose`` (``cam_from_board``).

    Parameters
    ----------
    target
        A target (:func:`planecal.targets.parse_target`, any kind) or a :class:`Pattern`.
    camera
        Any registered model; ``camera.image_size`` is the image size.
    pose
        ``cam_from_board`` (board frame of the target, mm or the target's unit).
    supersample
        ``S``: S x S samples per pixel (anti-aliasing).
    blur
        Sigma (px) of the Gaussian point spread (0: none).
    noise
        Sigma of the additive Gaussian noise (grey levels; needs ``rng``).
    vignetting
        Relative fall-off of the light at the image corners: grey values are multiplied by
        ``1 - vignetting r^2 / r_max^2`` (``r`` from the image centre).
    dark, light, background
        Grey values of the print's dark and light parts and of what lies beyond the sheet.
    invert
        Print inverted (light marks on a dark sheet).
    occluders
        Discs in front of the board (drawn into the super-sampled image).
    dtype
        ``np.uint8`` (rounded, clipped to 0-255), another integer type (rounded, clipped to its
        range: for a 16-bit image give ``dark``, ``light`` and ``background`` in 0-65535), or a
        float type (no quantisation).

    Returns
    -------
    (H, W) array
        Of ``dtype``, ``(W, H) = camera.image_size``.

    Raises
    ------
    InputError
        A ``dtype`` that is neither an integer nor a float type, ``noise`` without ``rng``, or an option out of
        range.
    """
    try:
        dt = np.dtype(dtype)
    except TypeError:
        dt = None
    if dt is None or not (np.issubdtype(dt, np.integer) or np.issubdtype(dt, np.floating)):
        raise InputError(f"dtype must be an integer or float type, got {dtype!r}", hint="e.g. np.uint8 or np.float64")
    pattern = target if isinstance(target, Pattern) else target_pattern(target)
    S = int(supersample)
    if S < 1:
        raise InputError(f"supersample must be at least 1, got {supersample}")
    if blur < 0 or noise < 0:
        raise InputError("blur and noise must not be negative")
    if noise > 0 and rng is None:
        raise InputError("noise needs a random generator rng", hint="pass rng=np.random.default_rng(seed)")
    W, H = camera.image_size
    R, t = pose.R, pose.t
    n = R[:, 2]
    nt = float(n @ t)
    inv_dark, inv_light = (light, dark) if invert else (dark, light)
    values = np.array([inv_dark, inv_light, background] + [o.value for o in occluders], dtype=np.float64)

    def classify(r, uu, vv):
        """Class of samples with rays ``r (..., 3)`` at pixels ``uu, vv``: 0 dark, 1 light, 2 off, 3+ occluder."""
        with np.errstate(invalid="ignore", divide="ignore"):
            lam = nt / (r @ n)
            xy = ((lam[..., None] * r - t) @ R)[..., :2]  # R^T (lam r - t), as row vectors
        front = np.isfinite(lam) & (lam > 0)
        xy = np.where(front[..., None], xy, 0.0)
        on = pattern.on_sheet(xy) & front
        cls = np.where(on, np.where(pattern.dark(xy) & on, 0, 1), 2)
        for k, o in enumerate(occluders):
            cls = np.where((uu - o.u) ** 2 + (vv - o.v) ** 2 <= o.radius**2, 3 + k, cls)
        return cls

    # back-projection on a lattice of half-pixel steps (pixel corners, edge midpoints, centres)
    gu = np.arange(2 * W + 1) / 2.0 - 0.5
    gv = np.arange(2 * H + 1) / 2.0 - 0.5
    lat = np.stack(np.meshgrid(gu, gv), axis=-1)
    rays = _backproject_lattice(camera, lat)
    cls = classify(rays, lat[..., 0], lat[..., 1])
    # a pixel whose 9 lattice samples agree is uniform; the others are super-sampled
    nine = np.stack([cls[dv : dv + 2 * H : 2, du : du + 2 * W : 2] for dv in range(3) for du in range(3)])
    img = values[nine[4]].copy()
    mixed = np.flatnonzero((nine != nine[4:5]).any(axis=0).ravel())
    frac = (np.arange(S) + 0.5) / S
    fv, fu = (f.ravel() for f in np.meshgrid(frac, frac, indexing="ij"))
    for k0 in range(0, len(mixed), 200_000 // (S * S) + 1):
        idx = mixed[k0 : k0 + 200_000 // (S * S) + 1]
        pv, pu = np.divmod(idx, W)
        # bilinear in the pixel's four corner rays (lattice points 2v, 2u .. 2v + 2, 2u + 2)
        a = rays[2 * pv, 2 * pu][:, None]
        b = rays[2 * pv, 2 * pu + 2][:, None]
        c = rays[2 * pv + 2, 2 * pu][:, None]
        d = rays[2 * pv + 2, 2 * pu + 2][:, None]
        wu, wv = fu[None, :, None], fv[None, :, None]
        r = (1 - wv) * ((1 - wu) * a + wu * b) + wv * ((1 - wu) * c + wu * d)
        sc = classify(r, pu[:, None] + fu[None] - 0.5, pv[:, None] + fv[None] - 0.5)
        img.ravel()[idx] = values[sc].mean(axis=1)
    if vignetting:
        uu, vv = np.meshgrid(np.arange(W) - (W - 1) / 2, np.arange(H) - (H - 1) / 2)
        r2 = (uu**2 + vv**2) / (((W - 1) / 2) ** 2 + ((H - 1) / 2) ** 2)
        img *= 1.0 - float(vignetting) * r2
    if blur > 0:
        k = 2 * int(np.ceil(4 * blur)) + 1
        img = cv2.GaussianBlur(img, (k, k), blur, borderType=cv2.BORDER_REFLECT)
    if noise > 0:
        img = img + rng.normal(0.0, noise, img.shape)
    dt = np.dtype(dtype)
    if np.issubdtype(dt, np.integer):  # (astype alone wrapped the noise's negative values to 65535)
        info = np.iinfo(dt)
        return np.clip(np.round(img), info.min, info.max).astype(dt)
    return img.astype(dt)
