"""Rendered views of identified-point boards for the ChArUco and AprilGrid tests (seeded, CI-sized)."""

from __future__ import annotations

import numpy as np

from planecal.models.camera import Camera
from planecal.sim.render import Occluder, front_view, render, truth, visible


def camera(k1: float = -0.15) -> Camera:
    return Camera("opencv5", np.array([700.0, 700.0, 319.5, 239.5, 0.0, k1, 0.02, 0.0, 0.0, 0.0]), (640, 480))


def scenes(target, rng: np.random.Generator, n: int):
    """``n`` views: varied tilt and roll, some partly out of the frame, some with an occluder, half inverted.

    Yields ``(image, truth_uv (N, 2), visible_mask (N,), inverted)``. A corner counts as visible when
    its clean junction (``x_extent`` around it) is inside the image by 3 px and clear of the occluder.
    """
    obj = target.object_points()
    centre = 0.5 * (obj.min(0) + obj.max(0))
    span = float(np.ptp(obj[:, :2], axis=0).max())
    cam = camera()
    for k in range(n):
        tilt = np.radians(rng.uniform(0, 55))
        dist = span * rng.uniform(1.4, 2.0)
        off = rng.uniform(-0.25, 0.25, 2) * span if k % 3 == 1 else np.zeros(2)  # partly out of frame
        az, roll = rng.uniform(0, 2 * np.pi, 2)
        pose = front_view(target, centre + np.r_[off, 0], dist, tilt, az, roll)
        uv = truth(target, cam, pose)
        occ = ()
        if k % 3 == 2:
            inside = uv[np.isfinite(uv).all(1)]
            c = inside[rng.integers(len(inside))]
            occ = (Occluder(float(c[0]), float(c[1]), float(rng.uniform(25, 45)), 140.0),)
        inv = k % 2 == 1
        img = render(target, cam, pose, blur=rng.uniform(0.4, 1.0), noise=1.5, rng=rng, invert=inv, occluders=occ)
        # the junction's half size in pixels, from the local scale of the board
        h = target.x_extent
        du = truth_shift(target, cam, pose, obj, h)
        vis = visible(uv, cam.image_size, margin=3.0 + du, occluders=occ, occluder_margin=2.0 + 2 * du)
        yield img, uv, vis, inv


def truth_shift(target, cam, pose, obj, h):
    """Per point: the largest image displacement (px) of a board step of ``h`` along X or Y."""
    a = cam.project(pose.apply(obj))
    bx = cam.project(pose.apply(obj + [h, 0, 0]))
    by = cam.project(pose.apply(obj + [0, h, 0]))
    d = np.maximum(np.linalg.norm(bx - a, axis=1), np.linalg.norm(by - a, axis=1))
    return np.where(np.isfinite(d), d, 0.0)
