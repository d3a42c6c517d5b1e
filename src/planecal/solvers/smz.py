"""Baseline "SMZ" rig calibration (Ueshiba & Tomita 2003 §4; docs/methods/baselines.md §B1 + §B2).

1. **Per camera (B1):** Zhang / Sturm-Maybank closed form via the image of the absolute conic
   (:func:`~planecal.solvers.zhang_iac.zhang_intrinsics`; fails on a non-positive-definite IAC),
   plane poses, then the single-camera bundle adjustment of the intrinsics (and distortion) and
   the camera's board poses (:class:`~planecal.solvers.bundle.BundleProblem`). Unlike
   :func:`~planecal.solvers.single.calibrate` no principal-line pre-check is made: the
   baseline fails only where Zhang's method fails.
2. **Relative poses (B2, Sturm-style, intrinsics fixed):** for every view, the optimal plane pose
   from the homography of the *ideal* (undistorted) image points with the camera's refined K
   (``M = K^-1 H``, closest orthonormal ``[r1 r2]``, ``lambda = (s1 + s2)/2``). For two cameras
   a, b seeing common planes j: ``a_from_b = (nearest_rotation(sum_j R_aj R_bj^T),
   mean_j(t_aj - R t_bj))``. Cameras that share no plane with the reference are chained along a
   maximum spanning tree of the camera graph (edge weight = number of shared planes), as the
   peers (OpenCV ``calibrateMultiview``, Kalibr, multical) do.
3. **Board poses in the reference frame:** ``ref_from_board_j`` averaged over the cameras that
   see plane j.
4. **Optional joint refinement** (done by :func:`planecal.solvers.rig.calibrate_rig`): the
   bundle over all camera and board poses with the intrinsics fixed ("poses": Ueshiba's SMZ),
   or with everything free ("full": becomes identical to NL-proposed).

Preconditions: every camera sees at least 3 board poses (2 with zero skew); the camera graph is
connected.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._errors import ConvergenceError, DegenerateGeometryError, InputError
from .._util import check_bool
from ..geometry.homography import estimate_homographies
from ..geometry.pose import Pose
from ..geometry.rotation import nearest_rotation
from ..models.base import get_model
from ..models.camera import Camera
from ..observations import Observations
from ..optim.lm import LMOptions
from ._converge import require_converged
from .bundle import BundleProblem, BundleState, camera_block, solve_bundle
from .plane_pose import poses_from_homographies, relative_pose_average
from .results import CameraQuantities
from .single import select_model
from .zhang_iac import zhang_intrinsics

__all__ = [
    "SMZCamera",
    "SMZInit",
    "smz_initialize",
    "zhang_camera",
    "camera_block",
    "ideal_plane_poses",
    "average_poses",
    "spanning_tree",
]


@dataclass
class SMZCamera(CameraQuantities):
    """One camera calibrated alone (Zhang closed form + bundle adjustment).

    Attributes
    ----------
    camera
        Refined intrinsics.
    K0
        Zhang's closed-form K.
    poses
        Frame name -> refined ``cam_from_board``.
    rms, sigma0
        Reprojection RMS (pixels) and a-posteriori sigma of the single-camera fit.
    free_names, covariance
        The estimated parameters and their covariance (scaled by sigma0^2; parameter units squared),
        what the rig's ``refine='poses'`` propagates into the poses' covariance.
    """

    camera: Camera
    K0: np.ndarray
    poses: dict[str, Pose]
    rms: float
    sigma0: float
    free_names: list[str] = field(default_factory=list)
    covariance: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))


def zhang_camera(
    obs: Observations,
    *,
    distortion=None,
    model: str | None = None,
    skew: bool = True,
    fix_aspect: bool = False,
    fix_principal_point: bool = False,
    fix=(),
    max_iterations: int = 100,
    H: np.ndarray | None = None,
) -> SMZCamera:
    """Step 1 of the module docstring for one camera.

    Raises
    ------
    DegenerateGeometryError
        Zhang's closed form fails (non-PD IAC, parallel planes).
    ConvergenceError
        The bundle adjustment does not converge.
    """
    skew, fix_aspect = check_bool(skew, "skew"), check_bool(fix_aspect, "fix_aspect")
    fix_principal_point = check_bool(fix_principal_point, "fix_principal_point")
    model_name, dist_terms = select_model(distortion, model)
    lens = get_model(model_name)
    obj, img, mask, _ = obs.padded(with_index=False)
    if H is None:
        H = estimate_homographies(obj[..., :2], img, mask, names=obs.names).H
    K0 = zhang_intrinsics(H, obs.image_size, skew=skew, fix_aspect=fix_aspect)
    p0 = lens.default_params(K0[0, 0], K0[1, 1], K0[0, 2], K0[1, 2])
    if skew:
        p0[4] = K0[0, 1]
    if fix_principal_point:
        p0[2], p0[3] = (obs.image_size[0] - 1) / 2.0, (obs.image_size[1] - 1) / 2.0
    if fix_aspect:
        p0[1] = p0[0]
    R0, t0 = poses_from_homographies(lens.K_from_params(p0), H)
    cb = camera_block(lens, p0, dist_terms, skew=skew, fix_aspect=fix_aspect,
                      fix_principal_point=fix_principal_point, fix=fix)
    V = len(obs)
    state = BundleState([cb.apply_ties(p0.copy())], np.eye(3)[None], np.zeros((1, 3)), R0, t0, np.zeros((0, 3)))
    problem = BundleProblem([cb], np.zeros(V, dtype=np.int64), np.arange(V), img, mask, obj)
    sol = solve_bundle(problem, state, options=LMOptions(max_iterations=max_iterations))
    require_converged(sol.lm, "SMZ single-camera refinement", max_iterations=max_iterations,
                      hint="check the target size and the detections of this camera")
    st = sol.state
    res = sol.residuals
    rms = float(np.sqrt(np.sum(res * res) / max(problem.n_obs, 1)))
    poses = {n: Pose(st.R_f[i], st.t_f[i]) for i, n in enumerate(obs.names)}
    return SMZCamera(Camera(model_name, st.params[0], obs.image_size), K0, poses, rms, sol.sigma0,
                     [lens.param_names[i] for i in cb.free_idx], sol.camera_cov(0))


@dataclass
class SMZInit:
    """Outcome of the SMZ baseline before any joint refinement.

    Attributes
    ----------
    calibrations
        Per camera :class:`SMZCamera` (Zhang closed form + bundle adjustment).
    cam_from_ref
        Per camera ``cam_from_ref`` from B2 (reference: identity).
    frames
        Per frame ``ref_from_board`` (B2 poses averaged over the cameras that see it).
    tree
        Edges ``(parent, child, n_shared_frames)`` of the spanning tree used to chain poses.
    plane_poses
        Per camera, per frame name: ``cam_from_board`` of B2.
    """

    calibrations: dict[str, SMZCamera]
    cam_from_ref: dict[str, Pose]
    frames: dict[str, Pose]
    tree: list[tuple[str, str, int]] = field(default_factory=list)
    plane_poses: dict[str, dict[str, Pose]] = field(default_factory=dict)


def ideal_plane_poses(result: SMZCamera, obs: Observations) -> dict[str, Pose]:
    """B2 single-plane poses ``cam_from_board`` of every view, intrinsics fixed.

    The image points are undistorted with the calibrated model and mapped back to ideal pixels
    ``K x_n``; the homography of each view (normalised DLT + LM) then gives the optimal pose.
    """
    cam = result.camera
    obj, img, mask, _ = obs.padded(with_index=False)
    rays, valid = cam.unproject(img.reshape(-1, 2))
    K = cam.K
    ideal = rays.reshape(img.shape[0], img.shape[1], 3) @ K.T
    with np.errstate(invalid="ignore", divide="ignore"):
        ideal = ideal[..., :2] / ideal[..., 2:3]  # (z = 1 for the perspective models; any ray length works)
    m = mask & valid.reshape(mask.shape)
    ideal = np.where(m[..., None], ideal, img)
    H = estimate_homographies(obj[..., :2], ideal, m, names=obs.names).H
    R, t = poses_from_homographies(K, H)
    return {name: Pose(R[i], t[i]) for i, name in enumerate(obs.names)}


def average_poses(poses: list[Pose]) -> Pose:
    """Chordal mean of rotations (nearest rotation of the sum) and mean translation."""
    R = nearest_rotation(np.sum([p.R for p in poses], axis=0))
    t = np.mean([p.t for p in poses], axis=0)
    return Pose(R, t)


def spanning_tree(names: list[str], frames_of: dict[str, set[str]], root: str) -> list[tuple[str, str, int]]:
    """Maximum spanning tree (Prim) of the camera graph, weight = number of shared frames.

    Returns the edges ``(parent, child, weight)`` in the order they were added (parents first).

    Raises
    ------
    DegenerateGeometryError
        If some camera cannot be reached from ``root`` through shared frames.
    """
    inside = {root}
    edges: list[tuple[str, str, int]] = []
    while len(inside) < len(names):
        best = None
        for a in inside:
            for b in names:
                if b in inside:
                    continue
                w = len(frames_of[a] & frames_of[b])
                if w > 0 and (best is None or w > best[2]):
                    best = (a, b, w)
        if best is None:
            missing = sorted(set(names) - inside)
            raise DegenerateGeometryError(
                f"cameras {', '.join(missing)} share no board pose with camera {root!r} (directly or "
                "through other cameras): their relative pose is undetermined",
                hint="record board poses seen by cameras of both groups at the same time",
            )
        inside.add(best[1])
        edges.append(best)
    return edges


def smz_initialize(
    cameras: dict[str, Observations],
    reference: str,
    *,
    camera_options: dict[str, dict] | None = None,
    max_iterations: int = 100,
) -> SMZInit:
    """Per-camera Zhang calibration and B2 relative poses (steps 1-3 of the module docstring).

    Parameters
    ----------
    cameras
        Camera name -> observations; view names are frame ids.
    reference
        Name of the reference camera (its frame is the rig frame).
    camera_options
        Per camera keyword arguments of :func:`zhang_camera` (``distortion``, ``model``,
        ``skew``, ``fix_aspect``, ``fix_principal_point``, ``fix``).

    Raises
    ------
    DegenerateGeometryError
        A camera's closed form fails (non-positive-definite IAC: the SMZ failure mode of
        near-parallel board poses), or the camera graph is disconnected.
    """
    if reference not in cameras:
        raise InputError(f"reference camera {reference!r} is not one of {', '.join(cameras)}")
    camera_options = camera_options or {}
    names = list(cameras)
    calibs: dict[str, SMZCamera] = {}
    for name in names:
        opts = dict(camera_options.get(name, {}))
        if len(cameras[name]) < (3 if opts.get("skew", True) else 2):
            raise DegenerateGeometryError(
                f"SMZ, camera {name!r}: {len(cameras[name])} board poses are too few for Zhang's closed form",
                hint="every camera needs at least 3 views (2 with zero skew) for the SMZ baseline",
            )
        try:
            calibs[name] = zhang_camera(cameras[name], max_iterations=max_iterations, **opts)
        except (DegenerateGeometryError, ConvergenceError) as exc:
            raise type(exc)(f"SMZ, camera {name!r}: {exc.message}", exc.hint) from None
    plane = {name: ideal_plane_poses(calibs[name], cameras[name]) for name in names}
    frames_of = {name: set(cameras[name].names) for name in names}
    tree = spanning_tree(names, frames_of, reference)
    cam_from_ref = {reference: Pose.identity()}
    for parent, child, _ in tree:
        common = sorted(frames_of[parent] & frames_of[child])
        Ra = np.stack([plane[child][f].R for f in common])
        ta = np.stack([plane[child][f].t for f in common])
        Rb = np.stack([plane[parent][f].R for f in common])
        tb = np.stack([plane[parent][f].t for f in common])
        R, t = relative_pose_average(Ra, ta, Rb, tb)  # child_from_parent
        cam_from_ref[child] = Pose(R, t) @ cam_from_ref[parent]
    frames: dict[str, Pose] = {}
    all_frames = sorted(set().union(*frames_of.values()))
    for f in all_frames:
        est = [cam_from_ref[c].inverse() @ plane[c][f] for c in names if f in plane[c]]
        frames[f] = average_poses(est)
    return SMZInit(calibs, cam_from_ref, frames, tree, plane)
