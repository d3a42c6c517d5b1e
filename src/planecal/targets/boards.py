"""Detection machinery of the boards with identified points (ChArUco, AprilGrid).

Both boards are found in three steps:

1. OpenCV's marker detection gives a first set of points with ids (``cv2.aruco``);
2. every point is refined by the edge-model fit (:func:`planecal.targets.refine.fit_xcorners`)
   and must be an X-corner (:func:`planecal.targets.refine.x_corner_harmonics` on circles
   inside the clean junction of the board, ``x_extent``);
3. the board is grown: the points not found yet are predicted through a homography of the
   nearest found points (:func:`local_homographies`), refined, and kept if they are X-corners
   within a fifth of the junction size of the prediction (AprilGrid: all four corners of a tag,
   and the tag's bits must decode to the expected id), until nothing is added.

A point id is never guessed: a point is either at an id OpenCV decoded, or at the place its
neighbours predict for that id (within a small fraction of a square) *and* an X-corner there.
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np

from ..geometry.normalise import apply_similarity, similarity_normaliser
from .refine import fit_xcorners, x_corner_harmonics, x_corner_ok

__all__ = ["local_homographies", "detect_charuco", "detect_aprilgrid"]


# ----------------------------------------------------------------------------- geometry
def nearest_points(board_xy: np.ndarray, query: np.ndarray, k: int = 8) -> np.ndarray:
    """Indices (Q, min(k, N)) of the ``k`` points of ``board_xy (N, 2)`` nearest to each of ``query (Q, 2)``."""
    d = np.linalg.norm(query[:, None, :] - board_xy[None, :, :], axis=2)
    return np.argsort(d, axis=1)[:, : int(min(k, len(board_xy)))]


def local_homographies(board_xy: np.ndarray, uv: np.ndarray, query: np.ndarray, k: int = 8,
                       nn: np.ndarray | None = None) -> np.ndarray:
    """Homographies (Q, 3, 3) board -> image, each fitted (DLT) to the ``k`` found points nearest to a query.

    ``board_xy (N, 2)`` and ``uv (N, 2)``: the found points; ``query (Q, 2)`` board points; ``nn``:
    their :func:`nearest_points`, if already taken. With lens distortion a homography holds only
    locally, so each query gets its own from its neighbours; all are solved at once (batched SVD
    of normalised (2k, 9) systems).
    """
    if nn is None:
        nn = nearest_points(board_xy, query, k)
    k = nn.shape[1]
    P = board_xy[nn]  # (Q, k, 2)
    U = uv[nn]
    Tp = similarity_normaliser(P, spread="rms", radius=np.sqrt(2.0))  # (Q, 3, 3)
    Tu = similarity_normaliser(U, spread="rms", radius=np.sqrt(2.0))
    p, u = apply_similarity(Tp, P), apply_similarity(Tu, U)
    Q = len(query)
    A = np.zeros((Q, 2 * k, 9))
    x, y, uu, vv = p[..., 0], p[..., 1], u[..., 0], u[..., 1]
    A[:, 0::2, 0], A[:, 0::2, 1], A[:, 0::2, 2] = x, y, 1
    A[:, 0::2, 6], A[:, 0::2, 7], A[:, 0::2, 8] = -uu * x, -uu * y, -uu
    A[:, 1::2, 3], A[:, 1::2, 4], A[:, 1::2, 5] = x, y, 1
    A[:, 1::2, 6], A[:, 1::2, 7], A[:, 1::2, 8] = -vv * x, -vv * y, -vv
    Hn = np.linalg.svd(A)[2][:, -1].reshape(Q, 3, 3)
    return np.linalg.inv(Tu) @ Hn @ Tp


def apply_each(H: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Apply homography ``H[i]`` to points ``xy[i] (..., 2)``: (Q, ..., 2)."""
    xy = np.asarray(xy, dtype=np.float64)
    h = np.concatenate([xy, np.ones(xy.shape[:-1] + (1,))], -1)
    shp = h.shape
    r = np.einsum("qij,qnj->qni", H, h.reshape(shp[0], -1, 3)).reshape(shp)
    with np.errstate(invalid="ignore", divide="ignore"):
        return r[..., :2] / r[..., 2:3]


def _axes(H: np.ndarray, xy: np.ndarray, unit: float):
    """Image vectors of ``unit`` board length along X and Y at ``xy (Q, 2)``, through ``H (Q, 3, 3)``."""
    o = np.array([[-0.5, 0], [0.5, 0], [0, -0.5], [0, 0.5]]) * unit
    q = apply_each(H, xy[:, None, :] + o[None])
    return q[:, 1] - q[:, 0], q[:, 3] - q[:, 2]


# ----------------------------------------------------------------------------- refinement
def _refine(gray, uv, ex, ey, frac):
    """Edge-model fit on the clean junction (``frac`` of ``ex``, ``ey`` around the corner); returns (uv, ok)."""
    out, ok, _ = fit_xcorners(gray, uv, ex, ey, extent=0.9 * frac)
    # again from there, the corners that converged: the window centred on the corner
    out2, ok2 = out.copy(), ok.copy()
    j = np.flatnonzero(ok)
    if len(j):
        out2[j], ok2[j], _ = fit_xcorners(gray, out[j], ex[j], ey[j], extent=0.9 * frac)
    ok2 &= (np.linalg.norm(out2 - uv, axis=1) <= 0.5 * frac * np.minimum(
        np.linalg.norm(ex, axis=1), np.linalg.norm(ey, axis=1)) + 1.0)
    return np.where(ok2[:, None], out2, uv), ok2


def _xcheck(gray, uv, ex, ey, frac, ref=None, *, strict=True):
    """X-corner test on circles of 0.35, 0.55, 0.75 junction half-widths; returns (ok, ref).

    ``strict`` (a point whose id rests on its place alone): :func:`x_corner_ok`; otherwise (the
    id is decoded: an OpenCV marker or tag, or a tag whose bits were checked) only clearly not
    point-symmetric or contrast-less places are refused (``h1 < 0.6 h2``, ``h2 > 0.15 ref``):
    the junctions at the outer corners of a board are weaker (the sheet ends nearby).
    """
    radii = np.array([0.35, 0.55, 0.75]) * frac
    hh = x_corner_harmonics(gray, uv, ex, ey, radii=radii)
    fin = np.isfinite(hh).all(1)
    if ref is None:
        ref = float(np.median(hh[fin, 1])) if fin.any() else 0.0
    ok = np.zeros(len(uv), bool)
    if ref > 0:
        h = hh[fin]
        ok[fin] = x_corner_ok(h, ref) if strict else (h[:, 1] > 0.15 * ref) & (h[:, 0] < 0.6 * h[:, 1])
    return ok, ref


def _refine_found(gray, obj_xy, ids, uv, unit, frac):
    """Refine and X-check the points OpenCV found (ids into ``obj_xy``); drops the failures."""
    if len(ids) < 4:
        return ids[:0], uv[:0], 0.0
    H = local_homographies(obj_xy[ids], uv, obj_xy[ids])
    ex, ey = _axes(H, obj_xy[ids], unit)
    ref_uv, ok = _refine(gray, uv, ex, ey, frac)
    good, ref = _xcheck(gray, ref_uv, ex, ey, frac, strict=False)
    keep = ok & good
    return ids[keep], ref_uv[keep], ref


def _grow(gray, obj_xy, ids, uv, unit, frac, ref, *, neighbour_dist, groups=None, verify=None, rounds=50,
          strict=True):
    """Add the points predicted by their found neighbours that are X-corners there (module docstring).

    ``groups (G, g)``: point ids that are accepted or rejected together (AprilGrid: the 4
    corners of a tag), with ``verify(group_index, uv (g, 2)) -> bool`` (the tag decodes); None:
    every point on its own. ``strict``: the X-corner test of :func:`_xcheck` (False where the
    id is known otherwise: a decoded tag).
    """
    n = len(obj_xy)
    if groups is None:
        groups = np.arange(n)[:, None]
    found = np.zeros(n, bool)
    found[ids] = True
    pos = np.full((n, 2), np.nan)
    pos[ids] = uv
    h, w = gray.shape
    tried = np.zeros(len(groups), bool)
    for _ in range(rounds):
        if found.sum() < 4:
            break
        fi = np.flatnonzero(found)
        cand = np.flatnonzero(~found[groups].any(1) & ~tried)
        if not len(cand):
            break
        gxy = obj_xy[groups[cand]]  # (C, g, 2)
        dist = np.linalg.norm(gxy.mean(1)[:, None, :] - obj_xy[fi][None], axis=2).min(1)
        cand = cand[dist <= neighbour_dist]
        if not len(cand):
            break
        tried[cand] = True
        q = obj_xy[groups[cand]].reshape(-1, 2)
        H = local_homographies(obj_xy[fi], pos[fi], q)
        pred = apply_each(H, q[:, None, :])[:, 0]
        ex, ey = _axes(H, q, unit)
        margin = 2.0 + frac * np.minimum(np.linalg.norm(ex, axis=1), np.linalg.norm(ey, axis=1))
        inside = np.isfinite(pred).all(1) & (pred[:, 0] >= margin) & (pred[:, 1] >= margin)
        inside &= (pred[:, 0] <= w - 1 - margin) & (pred[:, 1] <= h - 1 - margin)
        pred_c = np.where(inside[:, None], pred, 0.0)
        ref_uv, ok = _refine(gray, pred_c, ex, ey, frac)
        side = np.minimum(np.linalg.norm(ex, axis=1), np.linalg.norm(ey, axis=1))
        near = np.linalg.norm(ref_uv - pred_c, axis=1) <= 0.2 * frac * side + 0.5
        good, _ = _xcheck(gray, ref_uv, ex, ey, frac, ref, strict=strict)
        accept = (inside & ok & near & good).reshape(len(cand), -1).all(1)
        ref_uv = ref_uv.reshape(len(cand), -1, 2)
        if verify is not None:
            for i in np.flatnonzero(accept):
                accept[i] = verify(int(cand[i]), ref_uv[i])
        if not accept.any():
            continue
        for i in np.flatnonzero(accept):
            g = groups[cand[i]]
            found[g] = True
            pos[g] = ref_uv[i]
    fi = np.flatnonzero(found)
    return fi, pos[fi]


# ----------------------------------------------------------------------------- ChArUco
#: ChArUco corners found in the image as it is that settle the board's polarity: the inverted image
#: (light markers on dark) is searched only when fewer were found
_POLARITY_CORNERS = 6


def _charuco_raw(target, gray):
    det = cv2.aruco.CharucoDetector(target.board)
    best = (np.zeros(0, np.int64), np.zeros((0, 2)), "CharucoDetector", None)
    twice: set[int] = set()  # marker ids decoded more than once (several copies of the board)
    markers = 0  # most markers of the board's ids decoded in one pass, and of them not where the board puts them
    misplaced = 0
    board_ids = np.asarray(target.board.getIds()).ravel()
    board_obj = np.asarray(target.board.getObjPoints(), np.float64)[:, :, :2]  # (markers, 4, 2)
    for img, name in ((gray, "CharucoDetector"), (255 - gray, "CharucoDetector (inverted image)")):
        if len(best[0]) >= _POLARITY_CORNERS:
            break  # the board is printed as OpenCV draws it: no need to look for an inverted one
        cc, ci, _mc, mi = det.detectBoard(img)
        if mi is not None:
            u, n = np.unique(np.asarray(mi).ravel(), return_counts=True)
            twice.update(int(i) for i in u[n > 1])
            m, off = _misplaced_markers(board_ids, board_obj, np.asarray(mi).ravel(), _mc, float(target.marker))
            if m > markers:
                markers, misplaced = m, off
        if ci is None or len(ci) == 0:
            continue
        ids = np.asarray(ci, dtype=np.int64).ravel()
        if len(ids) > len(best[0]):
            best = (ids, np.asarray(cc, dtype=np.float64).reshape(-1, 2), name, img)
    return best + (twice, markers, misplaced)


def _misplaced_markers(board_ids, board_obj, ids, corners, side: float) -> tuple[int, int]:
    """Of the decoded markers with the board's ids: how many, and how many off a robust homography of
    their corners on the board (RANSAC, a fifth of a marker side; fewer than 3 corners fit)."""
    where = {int(b): k for k, b in enumerate(board_ids)}
    keep = [j for j, i in enumerate(ids) if int(i) in where]
    if len(keep) < 2:
        return len(keep), 0
    obj = board_obj[[where[int(ids[j])] for j in keep]].reshape(-1, 2)
    img = np.concatenate([np.asarray(corners[j], np.float64).reshape(4, 2) for j in keep])
    q = img.reshape(-1, 4, 2)
    px = float(np.median(np.linalg.norm(q[:, 1] - q[:, 0], axis=1)))
    H, inl = cv2.findHomography(obj, img, cv2.RANSAC, 0.2 * px)
    if H is None:
        return len(keep), len(keep)
    return len(keep), int((inl.ravel().reshape(-1, 4).sum(1) < 3).sum())


def detect_charuco(target, gray: np.ndarray):
    """ChArUco corners in an 8-bit grey image: ``(points (M, 2), ids (M,) ascending, method)``, or
    ``(None, None, reason)``."""
    raw = _charuco_raw(target, gray)
    ids, uv, name = raw[:3]
    if len(ids) < 4:
        why = f"ChArUco board {target.spec} not found (CharucoDetector found {len(ids)} corners)"
        twice = raw[4]
        other = None
        if target.squares_y % 2 == 0 and raw[5] >= 4 and not twice:  # the layouts differ for an even SY only
            other = dataclasses.replace(target, legacy=not target.legacy)
            found = len(_charuco_raw(other, gray)[0])
        if other is not None and found >= 4:
            why += (f": with the layout {'of OpenCV 4.6 and later' if target.legacy else 'of OpenCV before 4.6'} "
                    f"CharucoDetector finds {found}: give {other.spec}")
        elif twice:
            why += (f": {len(twice)} marker ids were decoded more than once ({', '.join(map(str, sorted(twice)[:5]))}"
                    f"{', ...' if len(twice) > 5 else ''}), so OpenCV matches no single board: several copies of "
                    "the board (or boards of the same dictionary) in the image; cover all but one")
        elif raw[5] >= 4 and raw[6] >= raw[5] / 2:
            why += (f": {raw[6]} of the {raw[5]} markers of its ids decoded are not where the board puts them: is "
                    "the board another size (SXxSY: squares along X x along Y) or its layout OpenCV's before 4.6 "
                    "(:legacy)?")
        return None, None, why
    img = raw[3]
    obj_xy = target.object_points()[:, :2]
    unit = float(target.square)
    frac = float(target.x_extent) / unit
    xy = obj_xy[ids]
    if np.linalg.matrix_rank(xy - xy.mean(0), tol=1e-6 * unit) < 2:  # (their local homographies: none)
        return None, None, (f"ChArUco board {target.spec}: the {len(ids)} corners CharucoDetector found lie on one "
                            "line of the board")
    ids, uv, ref = _refine_found(img, obj_xy, ids, uv, unit, frac)
    if len(ids) < 4:
        return None, None, "ChArUco corners found by OpenCV are not X-corners"
    ids, uv = _grow(img, obj_xy, ids, uv, unit, frac, ref, neighbour_dist=1.01 * unit)
    order = np.argsort(ids)
    return uv[order], ids[order], name


# ----------------------------------------------------------------------------- AprilGrid
#: tags of the grid's ids decoded in the image as it is that settle the board's polarity: the inverted
#: image (white tags on black, 40 % of the detection time) is searched only when fewer were found
_POLARITY_TAGS = 4


def _aruco_params():
    p = cv2.aruco.DetectorParameters()
    p.markerBorderBits = 2
    p.adaptiveThreshWinSizeMin = 3
    p.adaptiveThreshWinSizeMax = 63
    p.adaptiveThreshWinSizeStep = 4
    p.errorCorrectionRate = 1.0
    p.maxErroneousBitsInBorderRate = 0.5
    p.minMarkerPerimeterRate = 0.01
    return p


def _tag_quads(gray: np.ndarray, n_tags: int, beyond: set | None = None) -> dict[int, list[np.ndarray]]:
    """id -> candidate quads (4, 2) (OpenCV corner order) from the image at full and double size; the
    ids of 36h11 tags beyond ``0 .. n_tags - 1`` are added to ``beyond``."""
    dic = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
    det = cv2.aruco.ArucoDetector(dic, _aruco_params())
    out: dict[int, list[np.ndarray]] = {}
    scales = [1.0] + ([2.0] if max(gray.shape) <= 2000 else [])
    for sc in scales:
        img = gray if sc == 1.0 else cv2.resize(gray, None, fx=sc, fy=sc, interpolation=cv2.INTER_CUBIC)
        corners, ids, _ = det.detectMarkers(img)
        if ids is None:
            continue
        for c, i in zip(corners, np.asarray(ids).ravel()):
            if i >= n_tags and beyond is not None:
                beyond.add(int(i))
            if 0 <= i < n_tags:
                # pixel centres: u_small = (u_big + 1/2) / sc - 1/2
                out.setdefault(int(i), []).append((np.asarray(c, np.float64).reshape(4, 2) + 0.5) / sc - 0.5)
    return out


def detect_aprilgrid(target, gray: np.ndarray):
    """AprilGrid corners in an 8-bit grey image: ``(points (M, 2), Kalibr ids (M,) ascending, method)``,
    or ``(None, None, reason)``."""
    best = None
    for img, name in ((gray, "ArucoDetector APRILTAG_36h11"),
                      (255 - gray, "ArucoDetector APRILTAG_36h11 (inverted image)")):
        if best is not None and len(best[0]) >= min(_POLARITY_TAGS, target.n_tags):
            break  # the board is printed as Kalibr prints it: no need to look for an inverted one
        far: set = set()
        quads = _tag_quads(img, target.n_tags, far)
        if best is None or len(quads) > len(best[0]):
            best = (quads, img, name, far)
    quads, img, name, beyond = best
    if not quads:
        return None, None, f"AprilGrid {target.spec} not found (no tag of 36h11 ids 0..{target.n_tags - 1})"
    obj_xy = target.object_points()[:, :2]
    corner_ids = target.tag_corner_ids()  # (T, 4) Kalibr ids of OpenCV corners 0..3
    # one quad per id: those whose candidates disagree (> 1/8 tag) are dropped
    tids, tuv = [], []
    for t, cands in quads.items():
        c = np.stack(cands)
        if np.abs(c - c[0]).max() > 0.125 * np.linalg.norm(c[0, 1] - c[0, 0]):
            continue
        tids.append(t)
        tuv.append(c.mean(0))
    if not tids:
        return None, None, f"AprilGrid {target.spec}: tag detections are inconsistent"
    tids = np.array(tids)
    misplaced = tids[:0]
    ids = corner_ids[tids].ravel()
    uv = np.concatenate(tuv)
    # a tag at the wrong place (a wrong id) does not fit the others: robust homography
    if len(tids) >= 3:
        Hg, inl = cv2.findHomography(obj_xy[ids], uv, cv2.RANSAC, 0.2 * _median_tag_px(uv))
        if Hg is not None:
            tag_ok = inl.ravel().reshape(-1, 4).sum(1) >= 3
            misplaced = np.sort(tids[~tag_ok])
            # tags of the grid's ids decoded where the grid does not put them, beside tags beyond its ids:
            # a larger board (its first rows coincide with the grid's); lens distortion alone misplaces
            # fewer than it keeps (at most 7 of 35 on a rendered 1280 x 800 kb4 view) and no id is beyond
            grid = f"{target.tag_cols}x{target.tag_rows}"
            if beyond and len(misplaced) >= max(2, int(tag_ok.sum())):
                return None, None, (f"AprilGrid {target.spec}: {len(misplaced)} of the {len(tids)} tags of ids "
                                    f"0..{target.n_tags - 1} decoded are not where a {grid} grid puts them, and tags "
                                    f"up to id {max(beyond)} were decoded too: the board is larger (give its tag "
                                    "columns x rows in the target)")
            ids = corner_ids[tids[tag_ok]].ravel()
            uv = np.concatenate([tuv[i] for i in np.flatnonzero(tag_ok)]) if tag_ok.any() else uv[:0]
    unit = float(target.tag_size)
    frac = float(target.x_extent) / unit
    ids, uv, ref = _refine_found(img, obj_xy, ids, uv, unit, frac)
    if len(ids) < 4:
        why = f"AprilGrid {target.spec}: the tag corners are not X-corners"
        if len(misplaced):
            why += (f" ({len(misplaced)} of the {len(tids)} tags decoded are not where a "
                    f"{target.tag_cols}x{target.tag_rows} grid puts them: is the board another size?)")
        return None, None, why

    def verify(tag: int, quad_uv: np.ndarray) -> bool:
        return target.decodes(img, tag, quad_uv)

    reach = 1.5 * (1 + target.spacing) * unit
    # a missing corner of a tag OpenCV decoded: the tag is known, the corner is checked alone
    known = np.zeros(len(obj_xy), bool)
    known[ids] = True
    seen = corner_ids[known[corner_ids].any(1)].ravel()
    lone = seen[~known[seen]]
    if len(lone):
        ids, uv = _grow(img, obj_xy, ids, uv, unit, frac, ref, neighbour_dist=reach, groups=lone[:, None], rounds=1,
                        strict=False)
    # tags OpenCV missed: all four corners at their predicted places, and the bits match
    ids, uv = _grow(img, obj_xy, ids, uv, unit, frac, ref, neighbour_dist=reach, groups=corner_ids, verify=verify,
                    strict=False)
    order = np.argsort(ids)
    return uv[order], ids[order], name


def _median_tag_px(uv: np.ndarray) -> float:
    q = uv.reshape(-1, 4, 2)
    return float(np.median(np.linalg.norm(q[:, 1] - q[:, 0], axis=1)))
