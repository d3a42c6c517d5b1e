"""Rig data preparation: observations checked and matched into frames, homographies, the
camera-frame visibility graph, per-camera options.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from ..._errors import DegenerateGeometryError, InputError
from ...geometry.homography import HomographyFit, estimate_homographies
from ...observations import Observations, RigObservations, pad_views
from ..single import check_views
from .orient import orient_views

_MODEL_OPTIONS = ("distortion", "model", "skew", "fix_aspect", "fix_principal_point", "fix")


class DisconnectedRigError(DegenerateGeometryError):
    """The camera-frame visibility graph has several components (relative poses undetermined).

    Attributes
    ----------
    components
        Camera names of every connected component.
    """

    def __init__(self, message: str, components: list[list[str]], hint: str | None = None) -> None:
        super().__init__(message, hint)
        self.components = [list(c) for c in components]


class UnmatchedFramesError(InputError):
    """No frame (view name) is shared by two cameras: the views cannot be matched across cameras."""




@dataclass
class _RigData:
    names: list[str]
    frames: list[str]
    obs: list[Observations]
    vis: np.ndarray  # (C, F) bool
    view_of: dict[tuple[int, int], int]  # (camera, frame) -> view index within the camera
    H: list[np.ndarray]  # per camera (V_c, 3, 3)
    hfit: list[HomographyFit]
    board_xy: np.ndarray
    padded: list[tuple[np.ndarray, np.ndarray, np.ndarray]]  # per camera obj (V,P,3), img (V,P,2), mask (V,P)
    turned: dict[str, list[str]] = field(default_factory=dict)  # camera -> frames re-ordered (orient.py)
    undecided: dict[str, list[str]] = field(default_factory=dict)  # camera -> its one deciding frame (orient.py)

    def frame_idx(self, c: int) -> np.ndarray:
        fi = {n: j for j, n in enumerate(self.frames)}
        return np.array([fi[n] for n in self.obs[c].names], dtype=np.int64)


def _as_rig(observations) -> RigObservations:
    if isinstance(observations, RigObservations):
        return observations
    if isinstance(observations, Mapping):
        for k, v in observations.items():
            if not isinstance(v, Observations):
                raise InputError(f"camera {k!r}: expected Observations, got {type(v).__name__}")
        return RigObservations(dict(observations))
    raise InputError(
        "calibrate_rig expects RigObservations or a dict camera name -> Observations, "
        f"got {type(observations).__name__}"
    )


def visibility_components(vis: np.ndarray) -> list[np.ndarray]:
    """Connected components of the camera-frame graph, as arrays of camera indices."""
    C = vis.shape[0]
    left = set(range(C))
    comps = []
    while left:
        start = min(left)
        cams = np.zeros(C, bool)
        cams[start] = True
        while True:
            fr = vis[cams].any(0)
            new = vis[:, fr].any(1) | cams
            if (new == cams).all():
                break
            cams = new
        idx = np.flatnonzero(cams)
        comps.append(idx)
        left -= set(idx.tolist())
    return comps


def single_frame_links(vis: np.ndarray) -> list[tuple[int, list[np.ndarray]]]:
    """The frames on which alone the rig's connection rests: ``(frame, components)`` for every frame
    whose removal splits the camera-frame graph ``vis (C, F)`` (connected), ``components`` the camera
    groups (index arrays) without it, the group of camera 0 first.

    A camera pair that shares two or more frames stays linked whatever one frame is removed, so only
    the frames that are some pair's only shared frame are tried.
    """
    v = np.asarray(vis, dtype=bool)
    shared = v.astype(np.int64) @ v.T.astype(np.int64)
    a, b = np.nonzero(np.triu(shared == 1, 1))
    out = []
    for f in sorted({int(np.flatnonzero(v[i] & v[j])[0]) for i, j in zip(a, b)}):
        rest = v.copy()
        rest[:, f] = False
        comps = visibility_components(rest)
        if len(comps) > 1:
            out.append((f, comps))
    return out


def _prepare(rig: RigObservations) -> _RigData:
    names = list(rig.cameras)
    # degenerate views (too few points, one row of the board) are left out, not fatal
    obs = [check_views(rig.cameras[n], where=f"camera {n!r}: ")[0] for n in names]
    rig = RigObservations(dict(zip(names, obs)))
    for n, o in zip(names, obs):
        if len(o) == 0:
            skipped = f" (target not found in {len(o.skipped)} images)" if o.skipped else ""
            raise InputError(
                f"camera {n!r} never sees the board: it has no views{skipped}",
                hint="check that camera's images (and the target description), or remove the camera",
            )
    if all(v.ids is not None for o in obs for v in o.views):
        rig.board_index()  # the cameras must agree on the board (same id, same coordinates)
    frames = rig.frames
    fi = {f: j for j, f in enumerate(frames)}
    C, F = len(names), len(frames)
    vis = np.zeros((C, F), dtype=bool)
    view_of = {}
    for c, o in enumerate(obs):
        for k, v in enumerate(o.views):
            vis[c, fi[v.name]] = True
            view_of[(c, fi[v.name])] = k
    if C > 1 and not (vis.sum(0) >= 2).any():
        listing = "; ".join(f"{n}: {', '.join(o.names[:3])}{', ...' if len(o) > 3 else ''}" for n, o in zip(names, obs))
        raise UnmatchedFramesError(
            f"no frame name is shared by two cameras ({listing}): views with the same name are the same "
            "board pose, so these views cannot be matched across cameras",
            hint="name each view by its frame id in every camera (e.g. left03.jpg and right03.jpg -> '03')",
        )
    comps = visibility_components(vis)
    if len(comps) > 1:
        groups = [[names[i] for i in comp] for comp in comps]
        desc = " | ".join(", ".join(g) for g in groups)
        raise DisconnectedRigError(
            f"the rig is disconnected: no board pose links the camera groups [{desc}], so their "
            "relative poses are undetermined",
            groups,
            hint="record board poses seen at the same time by cameras of different groups",
        )
    H, fits, pads = [], [], []

    def homographies(o):
        ob, img, mask, _ = o.padded(with_index=False)
        fit = estimate_homographies(ob[..., :2], img, mask, names=o.names)
        return fit, (ob, img, mask)

    for n, o in zip(names, obs):
        try:
            fit, pad = homographies(o)
        except (InputError, DegenerateGeometryError) as exc:  # (whose view: the frame names are every camera's)
            raise type(exc)(f"camera {n!r}: {exc.message}", exc.hint) from None
        H.append(fit.H)
        fits.append(fit)
        pads.append(pad)
    obs, turned, undecided = orient_views(names, obs, H)  # a symmetric board's point order, one in every camera
    for c, n in enumerate(names):
        if n in turned:  # (its views changed: their homographies too)
            fits[c], pads[c] = homographies(obs[c])
            H[c] = fits[c].H
    board_xy = np.concatenate([v.object_points[:, :2] for o in obs for v in o.views])
    board_xy = np.unique(np.round(board_xy, 9), axis=0)
    return _RigData(names, frames, obs, vis, view_of, H, fits, board_xy, pads, turned, undecided)



def _resolve_reference(names: list[str], reference: str | None) -> str:
    if reference is None:
        return names[0]
    if reference not in names:
        raise InputError(f"reference camera {reference!r} is not in the rig (cameras: {', '.join(names)})")
    return reference


def _per_camera(value, names: list[str], option: str) -> list:
    """An option given once for all cameras or as a dict camera name -> value."""
    if isinstance(value, Mapping):
        unknown = [k for k in value if k not in names]
        if unknown:
            raise InputError(
                f"option {option!r} names unknown camera(s) {', '.join(map(str, unknown))} "
                f"(cameras: {', '.join(names)})"
            )
        default = _DEFAULTS[option]
        return [value.get(n, default) for n in names]
    return [value] * len(names)


_DEFAULTS = {
    "distortion": None,
    "model": None,
    "skew": True,
    "fix_aspect": False,
    "fix_principal_point": False,
    "fix": (),
}


def bundle_views(data: _RigData, *, with_board: bool = False):
    """Every view of the rig as the bundle's arrays, cameras in order, then their views.

    Returns
    -------
    vc, vf
        (V,) camera and frame index of each view.
    img, mask, obj
        (V, P, 2) image points [px], (V, P) bool, (V, P, 3) board points, padded to the largest view.
    board
        None, or with ``with_board`` the tuple (board (M, 3), point_index (V, P)) of the rigorous
        bundle (:meth:`RigObservations.board_index` of the views used).
    """
    vc_list, vf_list, views = [], [], []
    for c in range(len(data.names)):
        fidx = data.frame_idx(c)
        for k, v in enumerate(data.obs[c].views):
            vc_list.append(c)
            vf_list.append(int(fidx[k]))
            views.append(v)
    board, index = RigObservations(dict(zip(data.names, data.obs))).board_index() if with_board else (None, None)
    obj, img, mask, pidx = pad_views(views, index)
    vc, vf = np.array(vc_list, dtype=np.int64), np.array(vf_list, dtype=np.int64)
    return vc, vf, img, mask, obj, None if board is None else (board, pidx)
