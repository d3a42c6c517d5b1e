"""The point order of views of a symmetric board, made the same in every camera of a rig.

A detector can order the points of a board only up to the board's symmetries: a chessboard whose
``cols + rows`` is even, or any symmetric circle grid, looks the same turned by 180 degrees about
its centre (a square one also by 90), so which corner comes first follows the image
(:attr:`planecal.targets.Target.has_unique_order`). A single camera does not mind (each view has
its own pose), but a rig does: the views of one frame are one board pose, and a camera that sees
the board turned (rolled about its axis relative to the others, or from the other side of a
hand-held board) gets the other order, so that its views contradict the others' and the rig
either fails to converge or converges to a wrong solution.

:func:`orient_views` fixes that before the rig is initialised. The symmetries of each view's
board points are the rotations ``S_k`` about the board's centre in its plane that map the point
set onto itself (a permutation ``p_k``). That the points of a view are symmetric does not mean that
its order is ambiguous (a chessboard of odd ``cols + rows`` is ordered by its colours, a ChArUco
board by its markers): where the order is physical, every camera agrees with the others and no view
is turned, so the test needs no knowledge of the target. A view whose order is turned by ``S_k`` has the estimated pose
``cam_from_board S_k``; so, with the rotation ``A_c`` of camera ``c`` in the reference camera's
frame and ``B_f`` that of frame ``f``'s board, the rotation of its view is
``R_cf = A_c B_f S_k``. Cameras are taken in the order of a walk over the camera graph (most shared
frames first) from the camera of most views, whose orders are kept and define each frame's board
frame (``B_f``). For each further camera, every view and every symmetry ``k`` give a candidate
``A_c = R_cf S_k^T B_f^T`` from the frames already placed; the candidate that most others agree
with (a soft count: ``1 - (angle / AGREE_DEG)^2`` each, so that the tight cluster of the right order
wins over the wider one a wrong order forms on frames of similar tilt) is the camera's rotation
(the chordal mean of those within :data:`AGREE_DEG`), and every view
takes the symmetry whose candidate is nearest to it, if within :data:`AGREE_DEG` (else its order
is kept). Frames first seen by this camera get their ``B_f`` from it. Rotations come from the
views' homographies and a per-camera Zhang closed form (docs/methods/factorization.md; invariant
under the symmetries: ``S_k`` turns the first two columns of a homography together), so any
rough intrinsics do: the candidates of two orders differ by the symmetry's angle (90 or 180
degrees), the errors of such rotations are a few degrees.

The views whose order was turned are re-ordered (``image_points`` permuted so that each is the
image of its object point) and named in the rig's initialisation record.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..._errors import PlanecalError
from ...geometry.homography import homography_dlt
from ...geometry.rotation import nearest_rotation, rotation_angle
from ...observations import Observations, pad_views
from ..plane_pose import poses_from_homographies
from ..zhang_iac import zhang_intrinsics

__all__ = ["AGREE_DEG", "board_symmetries", "orient_views"]

#: Two rotations of a camera agree when they differ by less than this (degrees).
AGREE_DEG = 20.0
#: Views whose candidates are tried as the camera's rotation (evenly spread over its views): any one
#: view with a sound pose gives the right one, and the cost stays linear in the views.
HYPOTHESES = 24


def board_symmetries(xy: np.ndarray, tol: float = 1e-6) -> list[tuple[int, np.ndarray]]:
    """The turns of a planar point set about its centre that map it onto itself.

    ``xy (N, 2)`` board points. Returns ``(k, p)`` for ``k`` in 1, 2, 3 (turns by ``k`` x 90
    degrees) whose turned points are the set's own to ``tol`` times its extent, ``p (N,)`` the
    permutation with ``xy[p[i]]`` the turn of ``xy[i]``.
    """
    xy = np.asarray(xy, dtype=np.float64)
    n = len(xy)
    if n < 4:
        return []
    c = xy.mean(0)
    d = xy - c
    scale = max(float(np.abs(d).max()), 1e-300)
    out = []
    for k in (1, 2, 3):
        cs, sn = (0.0, 1.0) if k == 1 else (-1.0, 0.0) if k == 2 else (0.0, -1.0)
        turned = d @ np.array([[cs, sn], [-sn, cs]])  # rows: (cs x - sn y, sn x + cs y)
        # match by sorting both sets in the same order of their rounded coordinates
        q = np.round(turned / (tol * scale * 10.0))
        r = np.round(d / (tol * scale * 10.0))
        oq = np.lexsort((q[:, 1], q[:, 0]))
        orr = np.lexsort((r[:, 1], r[:, 0]))
        if np.abs(turned[oq] - d[orr]).max() > tol * scale:
            continue
        p = np.empty(n, dtype=np.int64)
        p[oq] = orr
        out.append((k, p))
    return out


def _turn(k: int) -> np.ndarray:
    """The 3x3 rotation about the board normal by ``k`` x 90 degrees."""
    a = 0.5 * np.pi * k
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _angle(Ra: np.ndarray, Rb: np.ndarray) -> np.ndarray:
    """Angles (degrees) between rotations, broadcast (:func:`~planecal.geometry.rotation.rotation_angle`)."""
    return np.degrees(rotation_angle(Ra, Rb))


def _view_rotations(obs: Observations, H: np.ndarray | None = None) -> np.ndarray | None:
    """``cam_from_board`` rotations (V, 3, 3) of the views of one camera (their own point order),
    from their homographies ``H (V, 3, 3)`` (estimated here if None) and the camera's Zhang closed
    form; None if they cannot be estimated."""
    if H is None:
        obj, img, mask, _ = pad_views(obs.views, None)
        try:
            H = homography_dlt(obj[..., :2], img, mask, names=obs.names)
        except PlanecalError:
            return None
    W, Hh = obs.image_size
    try:
        K = zhang_intrinsics(H, obs.image_size, skew=False) if len(H) >= 2 else None
    except PlanecalError:
        K = None
    if K is None or not np.all(np.isfinite(K)):
        f = float(max(W, Hh))  # (a 53-degree lens: the candidates of two orders still differ by 90+ degrees)
        K = np.array([[f, 0.0, 0.5 * (W - 1)], [0.0, f, 0.5 * (Hh - 1)], [0.0, 0.0, 1.0]])
    R, _ = poses_from_homographies(K, H)
    return R


def orient_views(names: list[str], obs: list[Observations], H: list[np.ndarray] | None = None
                 ) -> tuple[list[Observations], dict[str, list[str]], dict[str, list[str]]]:
    """Turn the point order of views of a symmetric board so that every camera agrees (module docstring).

    Parameters
    ----------
    names
        Camera names, in the rig's order (the camera of most views keeps its orders).
    obs
        Per camera its observations (views named by frame).
    H
        Per camera the homographies of its views (V_c, 3, 3), board to pixels; estimated if None.

    Returns
    -------
    obs
        The observations, with the turned views re-ordered (the others unchanged, the same objects).
    turned
        Camera name -> the frames whose view was turned (only cameras with some).
    undecided
        Camera name -> the one frame it shares with the cameras placed before it, for a camera of
        symmetric views placed by a single frame: both orders fit one frame, so its orders are kept
        untested (``init["orders_untested"]`` of the rig result; the frame-pairing warning names it
        when it fits the rig badly). For a board of physical order this is harmless: its orders
        needed no test.
    """
    sym: dict[bytes, list] = {}
    cand: list[dict[str, list]] = []  # per camera: frame -> [(k, p)] with k = 0 first
    for o in obs:
        per = {}
        for v in o.views:
            key = v.object_points.tobytes()
            if key not in sym:
                sym[key] = board_symmetries(v.object_points[:, :2]) if np.allclose(v.object_points[:, 2], 0.0) else []
            if sym[key]:
                per[v.name] = sym[key]
        cand.append(per)
    if sum(bool(c) for c in cand) == 0:
        return obs, {}, {}
    C = len(obs)
    frames_of = [set(o.names) for o in obs]
    first = int(np.argmax([len(o.views) for o in obs]))  # the camera of most views (the first such) sets the boards
    order, placed = [first], {first}
    while len(placed) < C:  # next: the camera sharing most frames with the placed ones
        seen = set().union(*(frames_of[c] for c in placed))
        rest = [c for c in range(C) if c not in placed]
        nxt = max(rest, key=lambda c: (len(frames_of[c] & seen), -c))
        order.append(nxt)
        placed.add(nxt)
    rot = [_view_rotations(o, None if H is None else H[c]) for c, o in enumerate(obs)]
    if rot[first] is None:
        return obs, {}, {}
    frame_ix = {f: j for j, f in enumerate(sorted(set().union(*frames_of)))}
    B = np.full((len(frame_ix), 3, 3), np.nan)  # per frame its board's rotation in that camera's frame
    known = np.zeros(len(frame_ix), dtype=bool)
    f0 = np.array([frame_ix[n] for n in obs[first].names])
    B[f0], known[f0] = rot[first], True  # A_first = I: its orders define the boards
    out = list(obs)
    turned: dict[str, list[str]] = {}
    undecided: dict[str, list[str]] = {}
    for c in order[1:]:
        if rot[c] is None:
            continue
        o, Rc = obs[c], rot[c]
        fv = np.array([frame_ix[n] for n in o.names])
        # the options of every view: (view, k, permutation), k = 0 (its own order) first
        opts = [(i, 0, None) for i in range(len(o.views))]
        opts += [(i, k, p) for i, v in enumerate(o.views) for k, p in cand[c].get(v.name, [])]
        vi = np.array([x[0] for x in opts])
        kk = np.array([x[1] for x in opts])
        turns = np.stack([_turn(k) for k in range(4)])
        RS = np.einsum("nij,nkj->nik", Rc[vi], turns[kk])  # R_cf S_k^T
        placed_f = known[fv[vi]]
        if not placed_f.any():
            continue
        shared = np.unique(fv[vi[placed_f]])
        if len(shared) == 1 and cand[c]:
            undecided[names[c]] = [o.names[int(np.flatnonzero(fv == shared[0])[0])]]
        cands = np.einsum("nij,nkj->nik", RS[placed_f], B[fv[vi[placed_f]]])  # A_c = R_cf S_k^T B_f^T
        # the candidates of the views of up to HYPOTHESES frames (evenly spread) are the hypotheses; two options
        # of one view differ by 90 degrees or more, so a hypothesis agrees with at most one option per view
        vp = vi[placed_f]
        pick = np.unique(vp)[np.linspace(0, len(np.unique(vp)) - 1, min(HYPOTHESES, len(np.unique(vp)))).astype(int)]
        hyp = np.flatnonzero(np.isin(vp, pick))
        # a soft count: candidates within a few degrees count fully, those near AGREE_DEG hardly (with few
        # frames of similar tilt the candidates of a wrong order can agree within AGREE_DEG as often as the
        # right ones, but they scatter by twice the angles between the boards' normals; the right ones by
        # the pose errors only)
        ang_h = _angle(cands[hyp][:, None], cands[None])
        close = ang_h < AGREE_DEG
        score = np.sum(np.clip(1.0 - (ang_h / AGREE_DEG) ** 2, 0.0, None), axis=1)
        best = int(np.argmax(score))
        Ac = nearest_rotation(cands[close[best]].sum(0))
        # each placed view takes its option nearest to A_c (if it agrees with it; else its own order)
        ang = np.where(kk == 0, 0.0, np.inf)  # a view of a frame not placed yet keeps its order
        ang[placed_f] = _angle(cands, Ac[None])
        by = np.lexsort((kk, ang, vi))  # per view its nearest option first (the own order on a tie)
        first = by[np.r_[True, vi[by][1:] != vi[by][:-1]]]
        choice = np.empty(len(o.views), dtype=np.int64)  # per view the index of its option in opts
        choice[vi[first]] = first
        choice = np.where(ang[choice] < AGREE_DEG, choice, np.arange(len(o.views)))  # none agrees: its own
        new_f = ~known[fv]
        B[fv[new_f]] = np.einsum("ji,njk->nik", Ac, RS[choice[new_f]])  # A_c^T R_cf S_k^T
        known[fv[new_f]] = True
        flip = np.flatnonzero(kk[choice] != 0)
        if not len(flip):
            continue
        views = list(o.views)
        for i in flip:  # (the turned views only: a loop over views, not points)
            v, p = views[i], opts[choice[i]][2]
            img = np.empty_like(v.image_points)
            img[p] = v.image_points  # point i was seen where the turned board has point p[i]
            views[i] = replace(v, image_points=img)
        turned[names[c]] = [o.names[i] for i in flip]
        out[c] = replace(o, views=views)  # (skipped images and their reasons kept)
    return out, turned, undecided
