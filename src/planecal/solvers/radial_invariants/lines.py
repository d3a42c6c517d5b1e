"""The collinear sets of the method: grid rows and columns, explicit lines, their quadruples
(step A) and triplets (step B).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..._errors import InputError
from ...models import radial_correction as _radial_correction  # noqa: F401  (registers the model)
from ...observations import Observations


@dataclass
class CollinearSet:
    """Image points of collinear world points, ordered along the line.

    Attributes
    ----------
    view
        Name of the view the points come from.
    kind
        ``"row"`` (points sharing a board Y), ``"column"`` (sharing a board X) or ``"given"``.
    image_points
        (n, 2) measured pixels, ordered by ``t``.
    t
        (n,) increasing positions along the world line (board units).
    index
        (n,) indices of the points in the view.
    """

    view: str
    kind: str
    image_points: np.ndarray
    t: np.ndarray
    index: np.ndarray

    def __len__(self) -> int:
        return len(self.t)

    @property
    def label(self) -> str:
        return f"{self.view}:{self.kind}"


def _group(keys: np.ndarray) -> list[np.ndarray]:
    """Indices of the rows of ``keys`` (N, k) that are equal, one array per group."""
    if len(keys) == 0:
        return []
    _, inv = np.unique(keys, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    order = np.argsort(inv, kind="stable")
    bounds = np.flatnonzero(np.diff(inv[order])) + 1
    return np.split(order, bounds)


def grid_lines(observations: Observations, *, min_points: int = 3) -> list[CollinearSet]:
    """Rows and columns of a grid target in every view, from the board coordinates.

    Points of a view that share a board ``Y`` (and ``Z``) form a row, ordered by ``X``; points
    sharing ``X`` (and ``Z``) form a column, ordered by ``Y``. Only lines with at least
    ``min_points`` points are returned.
    """
    out: list[CollinearSet] = []
    for v in observations.views:
        P = v.object_points
        scale = max(float(np.abs(P).max(initial=0.0)), 1.0)
        q = np.round(P / (scale * 1e-9)).astype(np.int64)
        for kind, key_cols, t_col in (("row", [1, 2], 0), ("column", [0, 2], 1)):
            for idx in _group(q[:, key_cols]):
                if len(idx) < min_points:
                    continue
                t = P[idx, t_col]
                o = np.argsort(t, kind="stable")
                idx = idx[o]
                t = t[o]
                if np.any(np.diff(t) <= 0):
                    continue  # repeated points: not a proper line
                out.append(CollinearSet(v.name, kind, v.image_points[idx].copy(), t.copy(), idx))
    return out


def _explicit_lines(observations: Observations, lines) -> list[CollinearSet]:
    out: list[CollinearSet] = []
    names = observations.names
    for j, item in enumerate(lines):
        if isinstance(item, CollinearSet):
            out.append(item)
            continue
        try:
            view, idx = item
        except (TypeError, ValueError):
            raise InputError(
                f"line {j}: expected a CollinearSet or a (view, point indices) pair, got {item!r}"
            ) from None
        if isinstance(view, str | np.str_):
            if view not in names:
                raise InputError(f"line {j}: no view named {view!r}")
            v = observations.views[names.index(view)]
        else:
            v = observations.views[int(view)]
        idx = np.asarray(idx, dtype=np.int64).reshape(-1)
        if len(idx) < 3 or idx.min() < 0 or idx.max() >= len(v):
            raise InputError(f"line {j}: needs at least 3 valid point indices of view {v.name!r}")
        P = v.object_points[idx]
        c = P.mean(0)
        _, s, Vt = np.linalg.svd(P - c)
        if s[0] <= 0 or s[1] > 1e-9 * s[0]:
            raise InputError(f"line {j}: the board points of view {v.name!r} are not collinear")
        t = (P - c) @ Vt[0]
        o = np.argsort(t)
        t = t[o] - t[o][0]
        if np.any(np.diff(t) <= 0):
            raise InputError(f"line {j}: repeated points")
        out.append(CollinearSet(v.name, "given", v.image_points[idx[o]].copy(), t, idx[o]))
    return out


def quadruples(lines: Sequence[CollinearSet], mode: str = "spread", min_points: int = 4):
    """Point quadruples for the cross ratio and their world cross ratios.

    ``mode="spread"``: one quadruple per line, indices ``0, n//3, 2n//3, n-1`` (the paper's
    "as distant as possible"); ``"strided"``: ``n//4`` disjoint quadruples
    ``j, j+s, j+2s, j+3s`` with ``s = (n - n//4)//3``.

    Returns
    -------
    P
        (Q, 4, 2) image points.
    c
        (Q,) cross ratios ``(t3 - t1)(t4 - t2)/((t4 - t3)(t2 - t1))``.
    line
        (Q,) index of the line of each quadruple.
    """
    if mode not in ("spread", "strided"):
        raise InputError(f"unknown quadruple mode {mode!r}; use spread or strided")
    Ps, cs, ls = [], [], []
    for i, ln in enumerate(lines):
        n = len(ln)
        if n < max(4, min_points):
            continue
        if mode == "spread":
            sel = np.array([[0, n // 3, (2 * n) // 3, n - 1]])
        else:
            m = n // 4
            s = (n - m) // 3
            sel = np.arange(m)[:, None] + s * np.arange(4)[None, :]
        t = ln.t[sel]
        c = (t[:, 2] - t[:, 0]) * (t[:, 3] - t[:, 1]) / ((t[:, 3] - t[:, 2]) * (t[:, 1] - t[:, 0]))
        Ps.append(ln.image_points[sel])
        cs.append(c)
        ls.append(np.full(len(sel), i))
    if not Ps:
        return np.zeros((0, 4, 2)), np.zeros(0), np.zeros(0, dtype=np.int64)
    return np.concatenate(Ps), np.concatenate(cs), np.concatenate(ls)


def triplets(lines: Sequence[CollinearSet], mode: str = "all"):
    """Point triplets for the collinearity condition.

    ``mode="all"``: ``(0, i, n-1)`` for every interior ``i``; ``"middle"``: ``(0, n//2, n-1)``.

    Returns
    -------
    P
        (T, 3, 2) image points.
    line
        (T,) index of the line of each triplet.
    """
    if mode not in ("all", "middle"):
        raise InputError(f"unknown triplet mode {mode!r}; use all or middle")
    Ps, ls = [], []
    for i, ln in enumerate(lines):
        n = len(ln)
        if n < 3:
            continue
        mid = np.arange(1, n - 1) if mode == "all" else np.array([n // 2])
        sel = np.stack([np.zeros_like(mid), mid, np.full_like(mid, n - 1)], 1)
        Ps.append(ln.image_points[sel])
        ls.append(np.full(len(sel), i))
    if not Ps:
        return np.zeros((0, 3, 2)), np.zeros(0, dtype=np.int64)
    return np.concatenate(Ps), np.concatenate(ls)
