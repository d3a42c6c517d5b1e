"""What a target looks like: the dark areas of its printed sheet, in board coordinates.

One description serves both the simulator (:mod:`planecal.sim.render` samples :meth:`Pattern.dark`
at millions of board points) and the printable targets (:mod:`planecal.targets.printable`
draws :meth:`Pattern.rectangles` and :attr:`Pattern.discs`), so what is rendered is what is
printed.

A :class:`Pattern` is a set of *cell grids* — rectangular arrays of equal cells, each cell dark
or light (chessboard squares, the bit cells of an ArUco marker or an AprilTag, the corner
squares of an AprilGrid) — plus dark discs (circle grids), on a light sheet. Coordinates are the
target's board frame (``Z = 0``) in the target's unit; row ``r`` of a grid lies along board
``+Y`` and column ``c`` along ``+X``: cell ``(r, c)`` covers
``[x0 + c dx, x0 + (c + 1) dx] x [y0 + r dy, y0 + (r + 1) dy]``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["CellGrid", "Pattern", "chessboard_pattern", "circles_pattern", "target_pattern"]


@dataclass(frozen=True)
class CellGrid:
    """Equal cells ``dx x dy`` from ``origin`` (board units); ``dark`` (rows, cols) bool."""

    origin: tuple[float, float]
    cell: tuple[float, float]
    dark: np.ndarray

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """``(x0, y0, x1, y1)`` of the grid."""
        r, c = self.dark.shape
        x0, y0 = self.origin
        return (x0, y0, x0 + c * self.cell[0], y0 + r * self.cell[1])


@dataclass
class Pattern:
    """Dark cell grids and discs on a light sheet (board units).

    Attributes
    ----------
    grids
        The :class:`CellGrid` s (they must not overlap).
    discs
        (M, 3) ``[x, y, radius]`` of dark discs.
    sheet
        ``(x0, y0, x1, y1)``: the light area the pattern is printed on (pattern plus its quiet
        margin); everything outside is not part of the target.
    """

    grids: list[CellGrid]
    discs: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    sheet: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        self.discs = np.asarray(self.discs, dtype=np.float64).reshape(-1, 3)
        self._tables = None

    # ------------------------------------------------------------------ evaluation
    def _build(self):
        """Bucket tables: per group of equally shaped grids, the grids that may hold a point."""
        groups: dict[tuple, list[CellGrid]] = {}
        for g in self.grids:
            groups.setdefault((g.dark.shape, tuple(np.round(g.cell, 12))), []).append(g)
        tables = []
        for (_shape, _cell), gs in groups.items():
            org = np.array([g.origin for g in gs], dtype=np.float64)
            ext = np.array(gs[0].extent[2:]) - np.array(gs[0].origin)
            bits = np.stack([g.dark for g in gs]).astype(bool)
            tables.append(("grid", org, ext, np.array(gs[0].cell, dtype=np.float64), bits) + _buckets(org, ext))
        if len(self.discs):
            r = self.discs[:, 2:3]
            org = self.discs[:, :2] - r
            ext = np.array([2 * r.max(), 2 * r.max()])
            tables.append(("disc", org, ext, None, None) + _buckets(org, ext))
        self._tables = tables

    def dark(self, xy: np.ndarray) -> np.ndarray:
        """Whether board points ``xy (..., 2)`` are dark (vectorised; False off the pattern)."""
        if self._tables is None:
            self._build()
        xy = np.asarray(xy, dtype=np.float64)
        shape = xy.shape[:-1]
        p = xy.reshape(-1, 2)
        out = np.zeros(len(p), dtype=bool)
        for kind, org, ext, cell, bits, lo, table in self._tables:
            b = np.floor((p - lo) / ext).astype(np.int64)
            ok = (b >= 0).all(1) & (b[:, 0] < table.shape[0]) & (b[:, 1] < table.shape[1])
            idx = np.flatnonzero(ok)
            cand = table[b[idx, 0], b[idx, 1]]  # (n, K) grid indices or -1
            for k in range(cand.shape[1]):
                gi = cand[:, k]
                has = gi >= 0
                ii, g = idx[has], gi[has]
                q = p[ii] - org[g]
                if kind == "grid":
                    c = np.floor(q / cell).astype(np.int64)
                    inside = (c >= 0).all(1) & (c[:, 0] < bits.shape[2]) & (c[:, 1] < bits.shape[1])
                    hit = np.zeros(len(ii), dtype=bool)
                    hit[inside] = bits[g[inside], c[inside, 1], c[inside, 0]]
                else:
                    r = self.discs[g, 2]
                    hit = np.sum((q - r[:, None]) ** 2, axis=1) <= r * r
                out[ii] |= hit
        return out.reshape(shape)

    def on_sheet(self, xy: np.ndarray) -> np.ndarray:
        """Whether board points ``xy (..., 2)`` lie on the printed sheet."""
        x0, y0, x1, y1 = self.sheet
        xy = np.asarray(xy, dtype=np.float64)
        return (xy[..., 0] >= x0) & (xy[..., 0] <= x1) & (xy[..., 1] >= y0) & (xy[..., 1] <= y1)

    # ------------------------------------------------------------------ drawing
    def rectangles(self) -> np.ndarray:
        """The dark cells as (M, 4) ``[x0, y0, x1, y1]`` rectangles (runs of a row merged)."""
        out = []
        for g in self.grids:
            d = g.dark.astype(np.int8)
            pad = np.pad(d, ((0, 0), (1, 1)))
            diff = np.diff(pad, axis=1)
            rs, cs = np.nonzero(diff == 1)
            _, ce = np.nonzero(diff == -1)
            x0, y0 = g.origin
            dx, dy = g.cell
            out.append(np.stack([x0 + cs * dx, y0 + rs * dy, x0 + ce * dx, y0 + (rs + 1) * dy], axis=1))
        return np.concatenate(out) if out else np.zeros((0, 4))

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """``(x0, y0, x1, y1)`` of the dark parts."""
        boxes = [g.extent for g in self.grids]
        boxes += [(x - r, y - r, x + r, y + r) for x, y, r in self.discs]
        b = np.array(boxes)
        return (b[:, 0].min(), b[:, 1].min(), b[:, 2].max(), b[:, 3].max())


def _buckets(org: np.ndarray, ext: np.ndarray):
    """Table (nbx, nby, K) of the items whose box ``[org, org + ext]`` meets each bucket of size ``ext``."""
    lo = org.min(axis=0)
    b = np.floor((org - lo) / ext + 1e-9).astype(np.int64)
    nb = b.max(axis=0) + 2
    lists: dict[tuple[int, int], list[int]] = {}
    for i, (bx, by) in enumerate(b):
        for ox in (0, 1):
            for oy in (0, 1):
                lists.setdefault((bx + ox, by + oy), []).append(i)
    K = max(len(v) for v in lists.values())
    table = np.full((nb[0], nb[1], K), -1, dtype=np.int64)
    for (bx, by), v in lists.items():
        table[bx, by, : len(v)] = v
    return lo, table


def chessboard_pattern(cols: int, rows: int, size: float, *, margin: float | None = None) -> Pattern:
    """A chessboard of ``cols x rows`` inner corners (``(cols + 1) x (rows + 1)`` squares).

    Inner corner ``(i, j)`` is at ``(j s, i s)``; the squares run from ``-s`` to ``cols s``
    (``rows s``); square ``(a, b)`` (column ``a``, row ``b``, from -1) is dark iff ``a + b`` is
    odd, so the board-corner square diagonally outside corner 0 is light (the canonical order of
    :func:`planecal.targets.detect`). ``margin``: light border around the squares (default one
    square).
    """
    a = np.arange(-1, cols)
    b = np.arange(-1, rows)
    dark = ((a[None, :] + b[:, None]) % 2) == 1
    m = size if margin is None else margin
    sheet = (-size - m, -size - m, cols * size + m, rows * size + m)
    return Pattern([CellGrid((-size, -size), (size, size), dark)], sheet=sheet)


def circles_pattern(centres: np.ndarray, radius: float, margin: float) -> Pattern:
    """Dark discs of ``radius`` at board ``centres (N, 2)`` with a light ``margin`` beyond them."""
    c = np.asarray(centres, dtype=np.float64)
    discs = np.column_stack([c, np.full(len(c), radius)])
    lo, hi = c.min(0) - radius - margin, c.max(0) + radius + margin
    return Pattern([], discs, (lo[0], lo[1], hi[0], hi[1]))


def target_pattern(target) -> Pattern:
    """The printed pattern of any target: its own ``pattern()`` (ChArUco, AprilGrid), else that of a
    chessboard or circle grid (:class:`planecal.targets.Target`).

    Circle radii: a third of the centre spacing for symmetric grids, ``0.35 s`` (a quarter of the
    nearest, diagonal, centre distance ``s sqrt(2)``) for asymmetric ones.
    """
    own = getattr(target, "pattern", None)
    if callable(own):
        return own()
    s = float(target.size)
    if target.kind == "chessboard":
        return chessboard_pattern(target.cols, target.rows, s)
    xy = np.asarray(target.object_points(), dtype=np.float64)[:, :2]
    radius = s / 3.0 if target.kind == "circles" else 0.35 * s
    return circles_pattern(xy, radius, s)
