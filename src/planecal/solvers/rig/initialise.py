"""Initial rig solutions: linear factorisation + growth, the single-camera seed, the per-camera
start (wide-angle or known intrinsics), the plausibility screen.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..._errors import DegenerateGeometryError, InputError, PlanecalError
from ...geometry.normalise import image_normaliser, similarity_normaliser
from ...geometry.pose import Pose
from ...geometry.rotation import nearest_rotation
from ...models.base import get_model
from ...models.camera import Camera
from ..factorization import FactorizationResult, _rq_camera, factorize_homographies
from ..known_intrinsics import KnownIntrinsics, check_pnp_fit
from ..multistart import plausible
from ..plane_pose import poses_from_homographies, relative_pose_average
from ..pose_graph import average_rig_poses, pnp_poses
from ..single import calibrate
from ..smz import average_poses, smz_initialize
from ..zhang_iac import zhang_intrinsics
from .data import _MODEL_OPTIONS, _as_rig, _per_camera, _prepare, _resolve_reference, _RigData


@dataclass
class RigInit:
    """Initial rig solution (before the joint refinement).

    Attributes
    ----------
    K
        Camera name -> 3x3 intrinsic matrix (linear estimate, includes skew).
    params
        Camera name -> initial model parameter vector (skew zeroed when not estimated).
    cam_from_ref
        Camera name -> initial pose (reference = identity).
    frames
        Frame name -> initial ``ref_from_board``.
    diagnostics
        What was done (block, factorisation diagnostics, fallback, per camera/frame method).
    factorization
        The :class:`FactorizationResult` of the complete block (None if not used).
    smz
        The :class:`~planecal.solvers.smz.SMZInit` of the SMZ start (None if not used).
    intrinsics_cov
        Camera name -> ``(free names, covariance)`` of the intrinsics of a camera calibrated alone
        for the start (SMZ, the per-camera start), which ``refine='poses'`` holds and propagates
        (:func:`~planecal.solvers.rig.refine.propagate_held_intrinsics`).
    """

    K: dict[str, np.ndarray]
    params: dict[str, np.ndarray]
    cam_from_ref: dict[str, Pose]
    frames: dict[str, Pose]
    diagnostics: dict
    factorization: FactorizationResult | None = None
    smz: Any = None
    intrinsics_cov: dict = field(default_factory=dict)


def complete_block(vis: np.ndarray, *, min_frames: int = 3, prefer: int = 0, exhaustive_max: int = 12):
    """The largest complete camera x frame block of a visibility matrix.

    Maximises ``|cameras| * |frames|`` (the number of homographies factorised) over camera
    subsets of size >= 2 whose common frames number >= ``min_frames``; ties prefer blocks that
    contain camera ``prefer``, then more cameras. Exhaustive up to ``exhaustive_max`` cameras,
    greedy beyond.

    Returns
    -------
    (cams, frames) index arrays, or None if no such block exists.
    """
    vis = np.asarray(vis, dtype=bool)
    C = vis.shape[0]
    best = None

    def consider(S):
        nonlocal best
        common = vis[list(S)].all(0)
        nf = int(common.sum())
        if len(S) < 2 or nf < min_frames:
            return nf
        key = (len(S) * nf, prefer in S, len(S))
        if best is None or key > best[0]:
            best = (key, tuple(S), np.flatnonzero(common))
        return nf

    if C <= exhaustive_max:
        for r in range(2, C + 1):
            for S in itertools.combinations(range(C), r):
                consider(S)
    else:
        for seed in range(C):
            S = [seed]
            while True:
                cand = []
                for c in range(C):
                    if c in S:
                        continue
                    nf = int(vis[S + [c]].all(0).sum())
                    cand.append(((len(S) + 1) * nf, c))
                if not cand:
                    break
                score, c = max(cand)
                if score == 0:
                    break
                S = S + [c]
                consider(S)
    if best is None:
        return None
    return np.array(sorted(best[1]), dtype=np.int64), best[2]


def _resect_from_planes(H: np.ndarray, A: np.ndarray, image_size) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Camera ``P`` from homographies of known planes: ``lambda_j H_j = P A_j`` (linear DLT).

    ``H`` (J, 3, 3) board -> pixels; ``A`` (J, 4, 3) = ``[[r1 r2 t], [0 0 1]]`` of each
    ``ref_from_board``. Minimises ``sum_j ||P A_j - lambda_j Hn_j||^2`` over ``P`` (``||P|| = 1``)
    and the scales ``lambda_j`` in normalised image and world coordinates; the scales are
    eliminated in closed form (``lambda_j = <P A_j, Hn_j>`` for unit ``Hn_j``), which leaves
    ``min ||M p||`` with the stacked ``M_j = B_j - h_j g_j^T`` (9 x 12 each; ``B_j p = vec(P A_j)``,
    ``h_j = vec(Hn_j)``, ``g_j = vec(Hn_j A_j^T)``, ``p = vec(P)`` row-major), solved by a thin SVD.
    Needs >= 2 non-coplanar planes.
    Returns K, R, t (``cam_from_ref``).
    """
    N = image_normaliser(image_size)
    Tw = similarity_normaliser(A[:, :3, 2], spread="rms")
    An = Tw @ A  # H_j ~ (P Tw^-1) (Tw A_j)
    Hn = N @ H
    Hn = Hn / np.linalg.norm(Hn, axis=(1, 2), keepdims=True)
    J = len(H)
    B = np.einsum("rs,jmk->jrksm", np.eye(3), An).reshape(J, 9, 12)  # B[(r,k), (s,m)] = d_rs A[m,k]
    h = Hn.reshape(J, 9)
    g = np.einsum("jrk,jmk->jrm", Hn, An).reshape(J, 12)
    M = (B - h[:, :, None] * g[:, None, :]).reshape(9 * J, 12)
    Rm = np.linalg.qr(M, mode="r")  # same right singular vectors, 12 x 12
    P = np.linalg.svd(Rm)[2][-1].reshape(3, 4)
    P = np.linalg.solve(N, P) @ Tw
    return _rq_camera(P)


def _reproj_rms(data: _RigData, c: int, K: np.ndarray, cam_from_ref: Pose, known: list[int],
                frames: dict[int, Pose]) -> float:
    """Pinhole reprojection RMS (px) of camera c on its views of the frames ``known``."""
    ob, img, mask = data.padded[c]
    vidx = np.array([data.view_of[(c, j)] for j in known])
    R = np.stack([cam_from_ref.R @ frames[j].R for j in known])
    t = np.stack([cam_from_ref.R @ frames[j].t + cam_from_ref.t for j in known])
    X = np.einsum("vab,vpb->vpa", R, ob[vidx]) + t[:, None, :]
    m = mask[vidx]
    if np.any((X[..., 2] <= 0) & m):
        return np.inf
    uvw = X @ K.T
    uv = uvw[..., :2] / uvw[..., 2:3]
    sq = np.sum((uv - img[vidx]) ** 2, -1)
    return float(np.sqrt(np.sum(sq * m) / max(int(m.sum()), 1)))


def _pose_average_from_planes(K, H_c: np.ndarray, known: list[int], frames_known: dict[int, Pose]) -> Pose:
    """``cam_from_ref`` of a camera with intrinsics K from B2 poses on known frames."""
    R, t = poses_from_homographies(K, H_c)
    Rb = np.stack([frames_known[j].R for j in known])
    tb = np.stack([frames_known[j].t for j in known])
    Rr, tr = relative_pose_average(R, t, Rb, tb)
    return Pose(Rr, tr)


def _camera_candidates(data: _RigData, c: int, known: list[int], frames: dict[int, Pose], skew: bool,
                       zhang: bool = True):
    """Initial values of camera c from known frames, best first: ``[(rms px, label, K, cam_from_ref)]``.

    Candidates: resection from the known planes (>= 2 frames) and (if ``zhang``) Zhang's closed
    form on the camera's own views (>= 3, or 2 with zero skew) + B2 pose averaging; scored by
    the pinhole reprojection RMS on the views of the known frames.
    """
    vidx = [data.view_of[(c, j)] for j in known]
    Hk = data.H[c][vidx]
    cands = []
    if len(known) >= 2:
        A = np.zeros((len(known), 4, 3))
        for a, j in enumerate(known):
            A[a, :3, :2] = frames[j].R[:, :2]
            A[a, :3, 2] = frames[j].t
            A[a, 3, 2] = 1.0
        try:
            K, R, t = _resect_from_planes(Hk, A, data.obs[c].image_size)
            if np.all(np.isfinite(K)) and K[0, 0] > 0 and K[1, 1] > 0:
                cands.append(("resection from known planes", K, Pose(nearest_rotation(R), t)))
        except (np.linalg.LinAlgError, PlanecalError):
            pass
    if zhang and len(data.obs[c]) >= (3 if skew else 2):
        try:
            K = zhang_intrinsics(data.H[c], data.obs[c].image_size, skew=skew)
            cands.append(("Zhang closed form + plane poses", K, _pose_average_from_planes(K, Hk, known, frames)))
        except PlanecalError:
            pass
    scored = []
    for label, K, pose in cands:
        rms = _reproj_rms(data, c, K, pose, known, frames)
        if np.isfinite(rms):
            scored.append((rms, label, K, pose))
    return sorted(scored, key=lambda x: x[0])


def _grow(data: _RigData, Ks: dict[int, np.ndarray], cams: dict[int, Pose], frames: dict[int, Pose],
          skew: list[bool], how: dict) -> None:
    """Add the remaining frames (plane pose) and cameras (resection / Zhang), in place."""
    C, F = data.vis.shape
    while True:
        changed = False
        # frames seen by calibrated cameras
        for j in range(F):
            if j in frames:
                continue
            seen = [c for c in cams if data.vis[c, j]]
            if not seen:
                continue
            est = []
            for c in seen:
                R, t = poses_from_homographies(Ks[c], data.H[c][data.view_of[(c, j)]][None])
                est.append(cams[c].inverse() @ Pose(R[0], t[0]))
            frames[j] = average_poses(est)
            how["frames"][data.frames[j]] = f"plane pose from {len(seen)} camera(s)"
            changed = True
        # cameras seeing known frames
        for c in range(C):
            if c in cams:
                continue
            known = [j for j in range(F) if data.vis[c, j] and j in frames]
            if not known:
                continue
            scored = _camera_candidates(data, c, known, frames, skew[c])
            if not scored:
                continue
            rms, label, K, pose = scored[0]
            Ks[c], cams[c] = K, pose
            how["cameras"][data.names[c]] = f"{label} ({len(known)} known frames, rms {rms:.3g} px)"
            changed = True
        if not changed:
            break
    missing_c = [data.names[c] for c in range(C) if c not in cams]
    if missing_c:
        one = len(missing_c) == 1
        raise DegenerateGeometryError(
            f"{'camera' if one else 'cameras'} {', '.join(missing_c)} could not be initialised: "
            f"{'it sees' if one else 'they see'} too few board poses "
            "(a camera needs >= 3 views for Zhang's closed form, or >= 2 views of poses seen by "
            "already calibrated cameras)",
            hint=f"record more board poses with {'that camera' if one else 'those cameras'}",
        )


def _repair_block_cameras(data, bc, bf, Ks, cams, frames, skew, how, diag) -> None:
    """Replace factorised cameras whose linear solution is clearly broken.

    The planes of the factorisation depend only on camera 1's IAC and the plane scales, the other
    cameras also on the plane at infinity; in near-degenerate configurations (e.g. d ~ 0 with
    noise) the latter can be far off while the planes are good. A block camera (other than
    camera 1) whose reprojection RMS on the block's views exceeds 3 times (+ 0.1 px) that of the
    best alternative of :func:`_camera_candidates` is replaced by it; the result records it
    (``init["repaired_cameras"][name]``: ``factorisation_rms``, null when the factorised camera puts
    board points behind it, ``replacement_rms``, ``by``).
    """
    fixed = {}
    known = [int(j) for j in bf]
    for c in bc[1:]:
        rms = _reproj_rms(data, c, Ks[c], cams[c], known, frames)
        alt = _camera_candidates(data, c, known, frames, skew[c], zhang=False)
        if not alt or not (rms <= 3.0 * alt[0][0] + 0.1):
            alt = _camera_candidates(data, c, known, frames, skew[c])
        if alt and not (rms <= 3.0 * alt[0][0] + 0.1):
            r2, label, K, pose = alt[0]
            Ks[c], cams[c] = K, pose
            was = f"rms {rms:.3g}" if np.isfinite(rms) else "board points behind it"
            how["cameras"][data.names[c]] = f"{label} (replaced the factorised camera: {was} -> {r2:.3g} px)"
            # factorisation_rms null: the factorised camera puts board points behind it (no RMS to give)
            fixed[data.names[c]] = {"factorisation_rms": float(rms) if np.isfinite(rms) else None,
                                    "replacement_rms": float(r2), "by": label}
    if fixed:
        diag["repaired_cameras"] = fixed


def _seed_single_camera(data: _RigData, skew: list[bool], order: list[int]):
    """Fallback seed: one camera calibrated by Zhang's closed form, its frames by plane pose."""
    errors = []
    for c in order:
        try:
            K = zhang_intrinsics(data.H[c], data.obs[c].image_size, skew=skew[c])
        except PlanecalError as exc:
            errors.append(f"{data.names[c]}: {exc.message}")
            continue
        R, t = poses_from_homographies(K, data.H[c])
        frames = {int(j): Pose(R[k], t[k]) for k, j in enumerate(data.frame_idx(c))}
        return c, K, frames
    raise DegenerateGeometryError(
        "no camera can be calibrated alone by Zhang's closed form (" + "; ".join(errors) + ")",
        hint="add board poses with larger, varied tilts",
    )


def initialize_rig(
    observations,
    *,
    reference: str | None = None,
    skew: bool | Mapping[str, bool] = True,
    refine_mu: bool = True,
) -> RigInit:
    """Linear rig initialisation (factorisation of the largest complete block + growth).

    See the module docstring, step 3. ``skew`` (per camera or for all): estimate the skew;
    without it the IAC of the block's camera 1 gets the prior ``skew = 0``.

    Raises
    ------
    InputError, UnmatchedFramesError, DisconnectedRigError, DegenerateGeometryError
    """
    rig = _as_rig(observations)
    data = _prepare(rig)
    ref = _resolve_reference(data.names, reference)
    skews = [bool(v) for v in _per_camera(skew, data.names, "skew")]
    return _initialize_factorization(data, data.names.index(ref), skews, refine_mu)


def _initialize_factorization(data: _RigData, ref: int, skew: list[bool], refine_mu: bool) -> RigInit:
    C, F = data.vis.shape
    how: dict = {"cameras": {}, "frames": {}}
    diag: dict = {"method": "factorization", "frames_total": F, "cameras_total": C}
    Ks: dict[int, np.ndarray] = {}
    cams: dict[int, Pose] = {}
    frames: dict[int, Pose] = {}
    fact = None
    fallback = None
    zero_skew_any = not all(skew)
    block = complete_block(data.vis, min_frames=3, prefer=ref)
    if block is None and zero_skew_any:
        block = complete_block(data.vis, min_frames=2, prefer=ref)
    if block is None:
        fallback = "no complete block of >= 2 cameras and >= 3 common board poses"
    else:
        bc, bf = block
        # reference first if it is in the block (the factorisation's camera 1)
        if ref in bc:
            bc = np.r_[ref, bc[bc != ref]]
        diag["block"] = {"cameras": [data.names[c] for c in bc], "frames": [data.frames[j] for j in bf]}
        Hb = np.stack([data.H[c][[data.view_of[(c, j)] for j in bf]] for c in bc])
        sizes = [data.obs[c].image_size for c in bc]
        cen = np.stack([data.obs[bc[0]].views[data.view_of[(bc[0], j)]].object_points[:, :2].mean(0) for j in bf])
        try:
            fact = factorize_homographies(
                Hb, sizes, data.board_xy, centroids=cen, refine_mu=refine_mu, zero_skew=not skew[bc[0]]
            )
        except (DegenerateGeometryError, InputError) as exc:  # InputError: too few poses for this block
            fallback = f"factorisation failed: {exc.message}"
        else:
            diag["factorization"] = fact.diagnostics()
            for a, c in enumerate(bc):
                Ks[c] = fact.K[a]
                cams[c] = Pose(fact.R[a], fact.t[a])
                how["cameras"][data.names[c]] = "factorisation"
            for b, j in enumerate(bf):
                frames[j] = Pose(fact.R_f[b], fact.t_f[b])
                how["frames"][data.frames[j]] = "factorisation"
            _repair_block_cameras(data, bc, bf, Ks, cams, frames, skew, how, diag)
    if fallback is not None:
        order = [ref] + sorted((c for c in range(C) if c != ref), key=lambda c: -int(data.vis[c].sum()))
        c0, K0, fr = _seed_single_camera(data, skew, order)
        Ks = {c0: K0}
        cams = {c0: Pose.identity()}
        frames = fr
        how = {"cameras": {data.names[c0]: "Zhang closed form (fallback seed)"},
               "frames": {data.frames[j]: f"plane pose from {data.names[c0]}" for j in fr}}
        diag["fallback"] = fallback + "; used per-camera Zhang + plane-pose chaining"
    _grow(data, Ks, cams, frames, skew, how)
    diag["how"] = how
    return _finish_init(data, ref, Ks, cams, frames, diag, fact)


def _initialize_per_camera(data: _RigData, ref_name: str, opts: dict, models, max_iterations: int,
                           known: Mapping[str, KnownIntrinsics] | None = None, reason: str | None = None):
    """Rig start camera by camera: each camera's board poses alone, then the camera and board
    poses robustly averaged over the visibility graph.

    Used for rigs with known intrinsics, rigs with a wide-angle camera and as the fallback when
    the linear start gives a camera no plausible intrinsics (``reason``). A camera with known
    intrinsics gets the pose of every view by planar PnP (:func:`~planecal.solvers.pose_graph.pnp_poses`;
    one view is enough). Any other camera is calibrated alone with
    :func:`~planecal.solvers.single.calibrate` (a wide-angle camera by its own initialisation,
    docs/methods/wide_angle.md; a perspective camera by the principal lines and its other starts),
    which gives its intrinsics and ``cam_from_board`` for each of its frames (>= 3 views). The
    relative poses are then chained along a maximum spanning tree of the camera graph from
    robust (chordal L1 / geometric median) means and refined by alternating robust averaging over
    every shared frame (:func:`~planecal.solvers.pose_graph.average_rig_poses`).

    Returns ``(RigInit, initial parameters by camera name)``.
    """
    names = data.names
    known = dict(known or {})
    plane, params, how, rms, cov = {}, {}, {}, {}, {}
    for c, n in enumerate(names):
        if n in known:
            cam = known[n].camera
            poses, view_rms = pnp_poses(cam, data.obs[c], where=f"camera {n!r}: ")
            ok = np.isfinite(view_rms)
            if not ok.any():
                raise DegenerateGeometryError(
                    f"camera {n!r}: no view gives a board pose in front of the camera with the known intrinsics",
                    hint="check that the intrinsics file belongs to this camera and the board description")
            params[n] = cam.params.copy()
            rms[n] = float(np.sqrt(np.mean(view_rms[ok] ** 2)))
            check_pnp_fit(known[n], rms[n], n)
            how[n] = "PnP with the known intrinsics" + ("" if ok.all() else f" ({int((~ok).sum())} view(s) "
                                                        "without a pose left out of the start)")
            plane[n] = {f: p for f, p in zip(data.obs[c].names, poses) if p is not None}
            continue
        model, terms = models[c]
        try:
            cal = calibrate(
                data.obs[c], model=model, distortion=list(terms), skew=opts["skew"][c],
                fix_aspect=opts["fix_aspect"][c], fix_principal_point=opts["fix_principal_point"][c],
                fix=opts["fix"][c], max_iterations=max_iterations,
            )
        except PlanecalError as exc:
            raise type(exc)(f"camera {n!r} (calibrated alone to start the rig): {exc.message}", exc.hint) from None
        params[n] = cal.camera.params.copy()
        cov[n] = (list(cal.free_names), np.asarray(cal.covariance, dtype=np.float64))
        rms[n] = cal.rms
        how[n] = f"calibrated alone ({cal.init.get('method')})"
        plane[n] = dict(zip(cal.view_names, cal.poses))
    cam_from_ref, frames, graph = average_rig_poses(plane, ref_name)
    lost = [f for f in data.frames if f not in frames]
    if lost:
        raise DegenerateGeometryError(
            f"frame(s) {', '.join(lost[:5])}: no view determines the board's pose (too few or nearly collinear "
            "points in every camera that sees it)", hint="remove those views or detect more corners in them")
    if reason:
        method = "per-camera start + robust pose averaging (fallback)"
    elif known:
        method = "known intrinsics: PnP + robust pose averaging"
    else:
        method = "per-camera calibration + robust pose averaging (a wide-angle camera in the rig)"
    diag = {"method": method, "tree": graph["tree"], "averaging": {k: v for k, v in graph.items() if k != "tree"},
            "per_camera_rms": rms, "how": {"cameras": how}}
    if reason:
        diag["fallback"] = reason
    init = RigInit(
        K={n: Camera(models[c][0], params[n], data.obs[c].image_size).K for c, n in enumerate(names)},
        params={},
        cam_from_ref={n: cam_from_ref[n] for n in names},
        frames={f: frames[f] for f in data.frames},
        diagnostics=diag,
        intrinsics_cov=cov,
    )
    return init, params


def _implausible_cameras(init_params: dict[str, np.ndarray], data: _RigData) -> list[str]:
    """Cameras whose initial intrinsics are no camera: ``fx, fy <= 0``, not finite, or the
    principal point outside the image by more than half its size (a bundle started there ends
    in singular normal equations or a non-positive focal length)."""
    bad = []
    for c, n in enumerate(data.names):
        p = np.asarray(init_params[n], dtype=np.float64)
        if not (np.all(np.isfinite(p)) and p[1] > 0 and plausible(p[0], p[2:4], data.obs[c].image_size)):
            bad.append(f"{n} (fx = {p[0]:.4g}, fy = {p[1]:.4g}, cx = {p[2]:.4g}, cy = {p[3]:.4g})")
    return bad


def _finish_init(data, ref, Ks, cams, frames, diag, fact=None) -> RigInit:
    """Express everything relative to the reference camera."""
    ref_from_b = cams[ref]
    b_from_ref = ref_from_b.inverse()
    K_out, p_out, c_out, f_out = {}, {}, {}, {}
    for c, n in enumerate(data.names):
        K_out[n] = Ks[c]
        pose = cams[c] @ b_from_ref
        c_out[n] = Pose(nearest_rotation(pose.R), pose.t) if c != ref else Pose.identity()
    for j, n in enumerate(data.frames):
        f_out[n] = ref_from_b @ frames[j]
    return RigInit(K_out, p_out, c_out, f_out, diag, fact)


def initial_solution(data: _RigData, ref: int, method: str, opts: dict, models: list, known: dict,
                     max_iterations: int, refine_mu: bool) -> tuple[RigInit, dict[str, np.ndarray]]:
    """The start of the joint bundle (step 3 of :mod:`planecal.solvers.rig`), screened and constrained.

    The per-camera start for wide-angle models and known intrinsics, else the ``method``'s; a
    start that gives a camera no plausible intrinsics is replaced by the per-camera start; then
    the model constraints (skew, principal point, aspect) are set on the initial values.

    Returns
    -------
    init, init_params
        ``init.params`` is ``init_params``: camera name -> initial parameter vector.
    """
    names = data.names
    ref_name = names[ref]
    if known or any(get_model(m).family == "wide" for m, _ in models):  # no homographies for a fisheye
        init, init_params = _initialize_per_camera(data, ref_name, opts, models, max_iterations, known)
    elif method == "factorization":
        init = _initialize_factorization(data, ref, opts["skew"], refine_mu)
        init_params = _params_of_K(init, names, models)
    else:
        init, init_params = _initialize_smz(data, ref_name, opts, max_iterations)
    if not known:
        init, init_params = _screen_start(data, ref_name, method, opts, models, max_iterations, init, init_params)
    _constrain_start(data, method, opts, known, init_params)
    init.params = init_params
    return init, init_params


def _params_of_K(init: RigInit, names: list[str], models: list) -> dict[str, np.ndarray]:
    """Each camera's model parameters at its linear ``K`` (distortion neutral)."""
    init_params = {}
    for c, n in enumerate(names):
        lens = get_model(models[c][0])
        K = init.K[n]
        p = lens.default_params(K[0, 0], K[1, 1], K[0, 2], K[1, 2])
        p[4] = K[0, 1]
        init_params[n] = p
    return init_params


def _initialize_smz(data: _RigData, ref_name: str, opts: dict, max_iterations: int):
    """The SMZ baseline start (:func:`~planecal.solvers.smz.smz_initialize`)."""
    names = data.names
    cam_opts = {
        n: {k: opts[k][c] for k in _MODEL_OPTIONS} for c, n in enumerate(names)
    }
    smz = smz_initialize({n: data.obs[c] for c, n in enumerate(names)}, ref_name,
                         camera_options=cam_opts, max_iterations=max_iterations)
    init = RigInit(
        K={n: smz.calibrations[n].K for n in names},
        params={},
        cam_from_ref=dict(smz.cam_from_ref),
        frames={f: smz.frames[f] for f in data.frames},
        diagnostics={"method": "smz", "tree": [list(e) for e in smz.tree],
                     "per_camera_rms": {n: smz.calibrations[n].rms for n in names}},
        smz=smz,
        intrinsics_cov={n: (list(smz.calibrations[n].free_names), smz.calibrations[n].covariance) for n in names},
    )
    return init, {n: smz.calibrations[n].camera.params.copy() for n in names}


def _screen_start(data, ref_name, method, opts, models, max_iterations, init, init_params):
    """Replace a start with a camera of no plausible intrinsics by the per-camera start."""
    bad = _implausible_cameras(init_params, data)
    if bad:  # never start the bundle from a camera that is none (issue 10: fx = 0, singular equations)
        reason = f"the {method} start gave camera(s) {'; '.join(bad)} no plausible intrinsics"
        try:
            init, init_params = _initialize_per_camera(data, ref_name, opts, models, max_iterations, reason=reason)
        except PlanecalError as exc:
            focal_ok = all(np.all(np.isfinite(init_params[n][:4])) and init_params[n][0] > 0 and init_params[n][1] > 0
                           for n in data.names)
            if not focal_ok:  # no camera to start from: say which and why the fallback failed too
                raise type(exc)(f"{reason}, and the per-camera start failed: {exc.message}", exc.hint) from None
            init.diagnostics["implausible_start"] = f"{reason}; kept (the per-camera start failed: {exc.message})"
    return init, init_params


def _constrain_start(data: _RigData, method: str, opts: dict, known: dict, init_params: dict) -> None:
    """The model constraints on the initial values (in place; a known camera keeps its own)."""
    for c, n in enumerate(data.names):
        if n in known:
            continue
        p = init_params[n]
        W, Hh = data.obs[c].image_size
        if not opts["skew"][c]:
            p[4] = 0.0
        if opts["fix_principal_point"][c] and method == "factorization":
            p[2], p[3] = (W - 1) / 2.0, (Hh - 1) / 2.0
        if opts["fix_aspect"][c] and method == "factorization" and p[0] != p[1]:
            p[1] = p[0]
