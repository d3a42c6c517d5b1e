"""Board poses of a camera whose intrinsics are known: planar PnP on each view.

:func:`pnp_poses`: ``cam_from_board`` of every view of a camera whose intrinsics are known: the
image points are unprojected with the camera's own model (any lens of the registry). A view whose
rays all lie well in front of the image plane (``z > 0.1`` of the unit ray, within 84 degrees of
the optical axis) is solved on normalised coordinates: the planar pose is IPPE (Collins & Bartoli
2014, both solutions of the two-fold planar ambiguity, the lower reprojection error kept; SQPnP,
Terzakis & Lourakis 2020, where IPPE finds none) refined by Levenberg-Marquardt
(``cv2.solvePnPGeneric`` / ``cv2.solvePnPRefineLM`` on the normalised points, identity camera
matrix). A view with rays near or behind the image plane (a fisheye lens seeing beyond 90
degrees, where ``(x/z, y/z)`` is infinite or mirrored) is solved on the bearing vectors: the planar
DLT on rays (:func:`~planecal.solvers.wide_init.poses_from_rays`, no ``z > 0`` assumption), refined
by Levenberg-Marquardt on the pixels with the camera's own model.

Used by the rigs with known intrinsics (:mod:`planecal.solvers.pose_graph`) and by the single camera's
start from a camera the user gives (:func:`planecal.solvers.single.calibrate`, ``initial_camera``).
One call per view (a few OpenCV calls each): an initialisation, not a hot path.

Frames: ``X_cam = R X_board + t``; poses are :class:`~planecal.geometry.Pose`.
"""

from __future__ import annotations

import cv2
import numpy as np

from .._errors import DegenerateGeometryError, PlanecalError
from ..geometry.pose import Pose
from ..geometry.rotation import R_from_rotvec
from ..models.camera import Camera
from ..observations import Observations
from ..optim.lm import LMOptions
from .bundle import BundleProblem, BundleState, CameraBlock, solve_bundle
from .wide_init import poses_from_rays

__all__ = ["MIN_NORMALISED_Z", "pnp_poses"]

#: Smallest ``z`` of a unit ray for which a view is solved on normalised coordinates ``(x/z, y/z)``
#: (84 degrees from the optical axis); a view with a ray below it is solved on bearing vectors.
MIN_NORMALISED_Z = 0.1


def pnp_poses(camera: Camera, obs: Observations, where: str = "", *,
              strict: bool = True) -> tuple[list[Pose | None], np.ndarray]:
    """``cam_from_board`` of every view of ``obs`` seen by ``camera`` (intrinsics known).

    Parameters
    ----------
    camera
        The camera (any model); its image size must be that of ``obs``.
    obs
        Views of a planar board (``Z = 0``, at least 4 points each).
    where
        Prefix of error messages (e.g. ``"camera 'left': "``).
    strict
        A view whose points the model cannot unproject raises (the default); with False it is
        one more view without a pose (None, ``inf``), and the others are posed.

    Returns
    -------
    poses, rms
        One pose per view and the reprojection RMS of each (pixels, with the camera's model);
        None and ``inf`` for a view whose points do not determine a pose from which the camera's
        model images every point (e.g. a partial view of nearly collinear corners), which the caller
        leaves out of the start. Boards beside or behind the image plane of a fisheye lens are
        posed from their bearing vectors (module docstring).

    Raises
    ------
    DegenerateGeometryError
        A view whose points the model cannot unproject (intrinsics of another camera), if ``strict``.
    """
    poses, rms = [], []
    for v in obs.views:
        rays, valid = camera.unproject(v.image_points)
        if int(np.count_nonzero(valid)) < 4 and not strict:
            poses.append(None)
            rms.append(np.inf)
            continue
        if int(np.count_nonzero(valid)) < 4:
            raise DegenerateGeometryError(
                f"{where}view {v.name!r}: the known intrinsics cannot unproject its points "
                f"({int(np.count_nonzero(valid))} of {len(v)} valid)",
                hint="check that the intrinsics file belongs to this camera",
            )
        unit = rays[valid] / np.linalg.norm(rays[valid], axis=-1, keepdims=True)
        if np.min(unit[:, 2]) <= MIN_NORMALISED_Z:
            best = _bearing_pose(camera, v.object_points, v.image_points, rays, valid)
            poses.append(None if best is None else best[0])
            rms.append(np.inf if best is None else best[1])
            continue
        obj = np.ascontiguousarray(v.object_points[valid])
        xn = np.ascontiguousarray(rays[valid, :2] / rays[valid, 2:3])
        try:
            ok, rv, tv, _ = cv2.solvePnPGeneric(obj, xn, np.eye(3), None, flags=cv2.SOLVEPNP_IPPE)
            if not ok:  # IPPE finds no solution for some near-degenerate sets (4 collinear + 1): SQPnP
                ok, rv, tv, _ = cv2.solvePnPGeneric(obj, xn, np.eye(3), None, flags=cv2.SOLVEPNP_SQPNP)
        except cv2.error:  # rays of (nearly) one direction: intrinsics far from the camera's (f of 1e7 px)
            ok = False
        best = None
        for r, t in zip(rv if ok else (), tv if ok else ()):
            r, t = cv2.solvePnPRefineLM(obj, xn, np.eye(3), None, r.copy(), t.copy())
            pose = Pose(R_from_rotvec(r.reshape(3)), t.reshape(3))
            err = _view_rms(camera, pose, v.object_points, v.image_points)
            if np.isfinite(err) and (best is None or err < best[1]):
                best = (pose, err)
        poses.append(None if best is None else best[0])
        rms.append(np.inf if best is None else best[1])
    return poses, np.array(rms)


def _view_rms(camera: Camera, pose: Pose, obj: np.ndarray, img: np.ndarray) -> float:
    """Reprojection RMS (px) of a view's points with ``camera``; inf if a point does not image (behind
    a perspective camera, outside a wide model's validity region)."""
    with np.errstate(invalid="ignore"):
        e = camera.project(pose.apply(obj)) - img
        err = float(np.sqrt(np.mean(np.sum(e * e, 1))))
    return err if np.isfinite(err) else np.inf


def _bearing_pose(camera: Camera, obj: np.ndarray, img: np.ndarray, rays: np.ndarray,
                  valid: np.ndarray) -> tuple[Pose, float] | None:
    """Pose and RMS of one view from its bearing vectors (rays of any direction): the planar DLT on
    rays, then Levenberg-Marquardt on the pixels with the intrinsics fixed; None if the DLT pose
    does not image every point."""
    R, t = poses_from_rays(rays[None], obj[None], valid[None])
    start = Pose(R[0], t[0])
    err0 = _view_rms(camera, start, obj, img)
    if not np.isfinite(err0):
        return None
    lens = camera.lens
    block = CameraBlock(lens, camera.params, np.zeros(lens.n_params, dtype=bool))
    problem = BundleProblem([block], np.zeros(1, dtype=np.int64), np.zeros(1, dtype=np.int64), img[None],
                            np.ones((1, len(obj)), dtype=bool), obj[None])
    state = BundleState([camera.params.copy()], np.eye(3)[None], np.zeros((1, 3)), R, t, np.zeros((0, 3)))
    try:
        sol = solve_bundle(problem, state, options=LMOptions(max_iterations=50), raise_on_singular=False)
    except PlanecalError:  # too few points for six pose parameters: keep the DLT pose
        return start, err0
    pose = Pose(sol.state.R_f[0], sol.state.t_f[0])
    err = _view_rms(camera, pose, obj, img)
    return (pose, err) if err < err0 else (start, err0)
