"""An observations file against its own target: the file's ``units`` and object points must be
those of the ``target`` it names (docs/file_formats.md, ``planecal-observations``).

:mod:`planecal.observations` checks what a file says about itself without knowing any target
(ids, image size, numbers); this module, a layer above, parses the file's ``target`` and
compares. :func:`read_observations` is the one reader of observations files that every command
and :func:`planecal.load` go through.
"""

from __future__ import annotations

import os

import numpy as np

from .._errors import FileFormatError, InputError, PlanecalError
from ..observations import BOARD_RTOL, Observations, RigObservations, board_scale
from ..observations import load_observations as _load_either
from .files import is_target_file
from .target import parse_target

__all__ = ["check_target_agreement", "load_observations", "read_observations"]

_HINT_POINTS = ("a view's object points are its target's points (by id, in the target's unit): correct them, or "
                "the file's 'target'")


def _parsed_target(text: str | None):
    """The target ``text`` describes, or None when it describes none planecal knows (a synthetic or
    foreign description; a target file name, which is not read from inside an observations file)."""
    if not isinstance(text, str) or is_target_file(text):
        return None
    try:
        return parse_target(text)
    except PlanecalError:
        return None


#: Weights of a point's 1-D key for :func:`_nearest` (powers of the plastic number): two points of a
#: grid of up to 1000 x 1000 have keys at least ~1e-7 of the spacing apart, far above the tolerance.
_KEY = np.array([1.0, 0.7548776662466927, 0.5698402909980532])


def _nearest(board: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Per point of ``pts`` (M, 3) the index of the point of ``board`` (N, 3) whose 1-D key is nearest
    (O(M log N)): the point itself when ``pts`` holds board points, a guess otherwise (see
    :func:`_exact_nearest`)."""
    kb = board @ _KEY
    order = np.argsort(kb)
    ks = kb[order]
    kp = pts @ _KEY
    j = np.searchsorted(ks, kp).clip(1, max(len(ks) - 1, 1))
    lo, hi = j - 1, np.minimum(j, len(ks) - 1)
    return order[np.where(np.abs(ks[hi] - kp) < np.abs(ks[lo] - kp), hi, lo)]


def _exact_nearest(board: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Per point of ``pts`` the index of its nearest point of ``board`` (a k-d tree)."""
    from scipy.spatial import cKDTree  # (only for a file that fails the quick match: scipy costs ~0.3 s to import)

    return cKDTree(board).query(pts)[1]


def check_target_agreement(obs: Observations, where: str = "observations") -> Observations:
    """Check that ``obs`` agrees with the target it names, and take the target's unit when it gives none.

    When ``obs.target`` is a target planecal can parse:

    * its ``units`` must be the target's length unit, when the target has one (``units`` absent:
      ``obs.units`` is set to the target's unit, in place);
    * every view's object points must be the target's points (:meth:`Target.object_points`, in
      the target's unit): by id for a view with ``ids``, else each point one of the target's, to
      :data:`~planecal.observations.BOARD_RTOL` of the board's extent.

    A target planecal cannot parse (``synthetic:54pts``, another tool's name) is not compared.

    Parameters
    ----------
    obs
        One camera's observations.
    where
        Names them in a message (the file, and the camera of a rig file).

    Returns
    -------
    Observations
        ``obs`` itself.

    Raises
    ------
    InputError
        ``units`` contradicts the target's unit; an id beyond the target's points; a view whose
        points are not the target's (naming the view, the largest difference and the point).
    """
    target = _parsed_target(obs.target)
    if target is None:
        return obs
    unit = target.unit
    if unit is not None and obs.units is not None and obs.units != unit:
        raise InputError(f"{where}: units {obs.units!r} contradicts its target {obs.target}, whose lengths are in "
                         f"{unit}", hint=f"drop 'units' or give \"units\": \"{unit}\" (the object points are in the "
                         "target's unit)")
    if obs.units is None and unit is not None:
        obs.units = unit
    if not obs.views:
        return obs
    board = target.object_points()
    pts = np.concatenate([v.object_points for v in obs.views])
    counts = np.fromiter((len(v) for v in obs.views), np.int64, len(obs.views))
    offsets = np.concatenate([[0], np.cumsum(counts)])
    with_ids = [v.ids is not None for v in obs.views]
    has_ids = np.repeat(with_ids, counts)
    ids = np.full(len(pts), -1, dtype=np.int64)
    if any(with_ids):
        ids[has_ids] = np.concatenate([v.ids for v in obs.views if v.ids is not None])
        out = has_ids & ((ids < 0) | (ids >= len(board)))
        if out.any():
            k = int(np.argmax(out))
            v = obs.views[int(np.searchsorted(offsets, k, side="right")) - 1]
            raise InputError(f"{where}: view {v.name!r}: id {int(ids[k])} is not a point of its target {obs.target}, "
                             f"whose ids are 0 to {len(board) - 1}", hint=_HINT_POINTS)
    tol = BOARD_RTOL * max(board_scale(board), board_scale(pts))
    near = ids.copy()
    if not all(with_ids):  # a view without ids: each point's nearest target point
        near[~has_ids] = _nearest(board, pts[~has_ids])
    diff = np.take(board, near, axis=0)
    diff -= pts
    if np.abs(diff).max(initial=0.0) <= tol:  # (the usual case: one pass)
        return obs
    dev = np.abs(diff).max(1)
    guess = ~has_ids & (dev > tol)
    if guess.any():  # the key's guess is not within tol: the exact nearest target point
        near[guess] = _exact_nearest(board, pts[guess])
        dev[guess] = np.abs(board[near[guess]] - pts[guess]).max(1)
    bad = dev > tol
    expected = board[near]
    dev = np.sqrt(((pts - expected) ** 2).sum(1))  # (the largest difference, a distance)
    if bad.any():  # (else every point of a view without ids is within tol of some target point)
        per_view = np.zeros(len(obs.views))
        np.maximum.at(per_view, np.repeat(np.arange(len(obs.views)), counts)[bad], dev[bad])
        i = int(np.argmax(per_view > 0))
        worst = offsets[i] + int(np.argmax(np.where(bad, dev, -1.0)[offsets[i] : offsets[i + 1]]))
        v = obs.views[i]
        point = f"id {int(ids[worst])}" if v.ids is not None else f"point {worst - offsets[i]}"
        what = "the target's" if v.ids is not None else "its nearest target point"
        raise InputError(
            f"{where}: view {v.name!r}: the object points are not those of its target {obs.target}: {point} is at "
            f"{np.round(pts[worst], 6).tolist()}, {what} at {np.round(expected[worst], 6).tolist()} "
            f"(largest difference {dev[worst]:.6g} {obs.units or 'board units'}; {int((per_view > 0).sum())} of "
            f"{len(obs.views)} views disagree)", hint=_HINT_POINTS)
    return obs


def read_observations(path: str | os.PathLike, kind: type | None = None, *,
                      document: dict | None = None) -> Observations | RigObservations:
    """Read an observations file and check it against its own target (:func:`check_target_agreement`).

    Parameters
    ----------
    path
        A ``planecal-observations`` or ``planecal-rig-observations`` file.
    kind
        :class:`~planecal.observations.Observations` or
        :class:`~planecal.observations.RigObservations` to accept only that kind (its ``load``
        names the other), or None for either.
    document
        The file's JSON document, if the caller has parsed it already (it is then not read again).

    Raises
    ------
    FileFormatError
        The file is malformed or contradicts itself; the message names the file (and camera).
    """
    if kind is not None:
        obs = kind.load(path) if document is None else kind.from_document(document, path)
    else:
        obs = _load_either(path, document)
    try:
        if isinstance(obs, RigObservations):
            for name, cam in obs.cameras.items():
                check_target_agreement(cam, f"{path}, camera {name!r}")
            try:
                return RigObservations(obs.cameras)  # (the units taken from the targets must agree)
            except InputError as exc:
                raise InputError(f"{path}: {exc.message}", exc.hint) from None
        return check_target_agreement(obs, str(path))
    except InputError as exc:
        raise FileFormatError(exc.message, exc.hint) from None


def load_observations(path: str | os.PathLike) -> Observations | RigObservations:
    """``planecal.load_observations``: a single-camera or rig observations file, whichever it is,
    checked against its own target (:func:`read_observations`)."""
    return read_observations(path)
