"""Board poses of cameras with known intrinsics (planar PnP) and robust averaging over a rig's
visibility graph (docs/methods/factorization.md, "Rigs with known intrinsics").

* :func:`pnp_poses`: ``cam_from_board`` of every view of a camera whose intrinsics are known:
  the image points are unprojected with the camera's own model (any lens of the registry). A
  view whose rays all lie well in front of the image plane (``z > 0.1`` of the unit ray, within
  84 degrees of the optical axis) is solved on normalised coordinates: the planar pose is IPPE
  (Collins & Bartoli 2014, both solutions of the two-fold planar ambiguity, the lower
  reprojection error kept; SQPnP, Terzakis & Lourakis 2020, where IPPE finds none) refined by
  Levenberg-Marquardt (``cv2.solvePnPGeneric`` / ``cv2.solvePnPRefineLM`` on the normalised
  points, identity camera matrix). A view with rays near or behind the image plane (a fisheye
  lens seeing beyond 90 degrees, where ``(x/z, y/z)`` is infinite or mirrored) is solved on the
  bearing vectors: the planar DLT on rays
  (:func:`~planecal.solvers.wide_init.poses_from_rays`, no ``z > 0`` assumption), refined by
  Levenberg-Marquardt on the pixels with the camera's own model;
* :func:`robust_rotation_mean`, :func:`geometric_median`, :func:`robust_pose_mean`: the
  chordal L1 mean of rotations (Weiszfeld iterations on ``||R_i - R||_F``, each step projected
  onto SO(3); Hartley et al. 2011, "L1 rotation averaging using the Weiszfeld algorithm") and the
  geometric median of translations; a sample far from the others (a view on the wrong side of
  the planar ambiguity, a mismatched frame) has a bounded pull, unlike the chordal L2 mean;
* :func:`average_rig_poses`: camera poses ``cam_from_ref`` and board poses ``ref_from_board``
  from the per-view poses ``cam_from_board``: a maximum spanning tree of the camera graph
  (edge weight = shared frames) chains robust relative poses from the reference, then rounds of
  alternating robust averaging use *every* shared frame (loops of the graph close, a frame seen
  by one camera only gets its pose from that camera).

Frames: ``X_cam = R X_ref + t``; poses are :class:`~planecal.geometry.Pose`.
"""

from __future__ import annotations

from collections.abc import Mapping

import cv2
import numpy as np

from .._errors import DegenerateGeometryError, PlanecalError
from ..geometry.pose import Pose
from ..geometry.rotation import R_from_rotvec, nearest_rotation, rotvec_from_R
from ..models.camera import Camera
from ..observations import Observations
from ..optim.lm import LMOptions
from .bundle import BundleProblem, BundleState, CameraBlock, solve_bundle
from .smz import spanning_tree
from .wide_init import poses_from_rays

__all__ = ["pnp_poses", "robust_rotation_mean", "geometric_median", "robust_pose_mean", "average_rig_poses"]

_EPS = 1e-12

#: Smallest ``z`` of a unit ray for which a view is solved on normalised coordinates ``(x/z, y/z)``
#: (84 degrees from the optical axis); a view with a ray below it is solved on bearing vectors.
MIN_NORMALISED_Z = 0.1


def pnp_poses(camera: Camera, obs: Observations, where: str = "") -> tuple[list[Pose | None], np.ndarray]:
    """``cam_from_board`` of every view of ``obs`` seen by ``camera`` (intrinsics known).

    Parameters
    ----------
    camera
        The camera (any model); its image size must be that of ``obs``.
    obs
        Views of a planar board (``Z = 0``, at least 4 points each).
    where
        Prefix of error messages (e.g. ``"camera 'left': "``).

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
        A view whose points the model cannot unproject (intrinsics of another camera).
    """
    poses, rms = [], []
    for v in obs.views:
        rays, valid = camera.unproject(v.image_points)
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


def robust_rotation_mean(R: np.ndarray, weights: np.ndarray | None = None, *, iterations: int = 30) -> np.ndarray:
    """Chordal L1 mean of rotations ``(N, 3, 3)``: ``argmin_R sum_i w_i ||R_i - R||_F``.

    Weiszfeld iterations from the chordal L2 mean, each re-weighted sum projected onto SO(3)
    (:func:`~planecal.geometry.rotation.nearest_rotation`).
    """
    R = np.asarray(R, dtype=np.float64).reshape(-1, 3, 3)
    w0 = np.ones(len(R)) if weights is None else np.asarray(weights, dtype=np.float64)
    M = nearest_rotation(np.einsum("i,ijk->jk", w0, R))
    for _ in range(iterations):
        d = np.linalg.norm(R - M, axis=(1, 2))
        w = w0 / np.maximum(d, 1e-9)
        M_new = nearest_rotation(np.einsum("i,ijk->jk", w, R))
        if np.abs(M_new - M).max() < 1e-13:
            M = M_new
            break
        M = M_new
    return M


def geometric_median(x: np.ndarray, weights: np.ndarray | None = None, *, iterations: int = 50) -> np.ndarray:
    """``argmin_m sum_i w_i ||x_i - m||`` of points ``(N, D)`` (Weiszfeld, from the weighted mean)."""
    x = np.asarray(x, dtype=np.float64)
    w0 = np.ones(len(x)) if weights is None else np.asarray(weights, dtype=np.float64)
    m = np.einsum("i,ij->j", w0, x) / w0.sum()
    scale = max(float(np.abs(x).max()), 1.0)
    for _ in range(iterations):
        d = np.linalg.norm(x - m, axis=1)
        w = w0 / np.maximum(d, 1e-9 * scale)
        m_new = np.einsum("i,ij->j", w, x) / w.sum()
        if np.abs(m_new - m).max() < 1e-12 * scale:
            return m_new
        m = m_new
    return m


def robust_pose_mean(R: np.ndarray, t: np.ndarray, weights: np.ndarray | None = None) -> Pose:
    """Pose of the chordal L1 rotation mean and the geometric median of the translations."""
    return Pose(robust_rotation_mean(R, weights), geometric_median(np.asarray(t).reshape(-1, 3), weights))


def _stack(poses: list[Pose]) -> tuple[np.ndarray, np.ndarray]:
    return np.stack([p.R for p in poses]), np.stack([p.t for p in poses])


def average_rig_poses(
    view_poses: Mapping[str, Mapping[str, Pose]],
    reference: str,
    *,
    rounds: int = 20,
) -> tuple[dict[str, Pose], dict[str, Pose], dict]:
    """Camera and board poses of a rig from per-view poses, robustly averaged.

    Parameters
    ----------
    view_poses
        Camera name -> frame name -> ``cam_from_board`` of that view.
    reference
        Camera whose frame is the rig frame.
    rounds
        Maximum rounds of the alternating averaging after the spanning-tree start.

    Returns
    -------
    cam_from_ref, ref_from_board, diagnostics
        ``diagnostics``: the spanning tree ``[(parent, child, shared frames)]``, the rounds done
        and the final largest change (degrees, board units).

    Raises
    ------
    DegenerateGeometryError
        Some camera shares no frame with the reference, directly or through other cameras.
    """
    names = list(view_poses)
    frames_of = {n: set(view_poses[n]) for n in names}
    tree = spanning_tree(names, frames_of, reference)
    cams = {reference: Pose.identity()}
    for parent, child, _ in tree:
        common = sorted(frames_of[parent] & frames_of[child])
        samples = [view_poses[child][f] @ view_poses[parent][f].inverse() for f in common]  # child_from_parent
        cams[child] = robust_pose_mean(*_stack(samples)) @ cams[parent]
    all_frames = sorted(set().union(*frames_of.values()))
    seen_by = {f: [n for n in names if f in view_poses[n]] for f in all_frames}

    def frame_poses() -> dict[str, Pose]:
        return {f: robust_pose_mean(*_stack([cams[n].inverse() @ view_poses[n][f] for n in seen_by[f]]))
                for f in all_frames}

    boards = frame_poses()
    done, change = 0, (0.0, 0.0)
    for _ in range(rounds):
        done += 1
        dr, dt = 0.0, 0.0
        for n in names:
            if n == reference:
                continue
            new = robust_pose_mean(*_stack([view_poses[n][f] @ boards[f].inverse() for f in view_poses[n]]))
            dr = max(dr, float(np.degrees(np.linalg.norm(rotvec_from_R(new.R @ cams[n].R.T)))))
            dt = max(dt, float(np.linalg.norm(new.t - cams[n].t)))
            cams[n] = new
        boards = frame_poses()
        change = (dr, dt)
        scale = max((float(np.linalg.norm(p.t)) for p in boards.values()), default=1.0)
        if dr < 1e-7 and dt < 1e-9 * max(scale, 1.0):
            break
    diag = {"tree": [list(e) for e in tree], "rounds": done,
            "last_change": {"rotation_deg": change[0], "translation": change[1]}}
    return {n: cams[n] for n in names}, boards, diag
