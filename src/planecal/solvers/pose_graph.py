"""Board poses of cameras with known intrinsics (planar PnP) and robust averaging over a rig's
visibility graph (docs/methods/factorization.md, "Rigs with known intrinsics").

* :func:`~planecal.solvers.pnp.pnp_poses` (re-exported here): the board poses of every view of a
  camera whose intrinsics are known (planar PnP, :mod:`planecal.solvers.pnp`);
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

import numpy as np

from ..geometry.pose import Pose
from ..geometry.rotation import nearest_rotation, rotvec_from_R
from .pnp import pnp_poses
from .smz import spanning_tree

__all__ = ["pnp_poses", "robust_rotation_mean", "geometric_median", "robust_pose_mean", "average_rig_poses"]

_EPS = 1e-12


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
