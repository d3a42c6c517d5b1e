"""Observations of a planar target: the data every solver consumes.

File format (JSON, versioned; ``planecal detect`` writes it, ``planecal calibrate`` reads it)::

    {
      "format": "planecal-observations",
      "version": 1,
      "image_size": [width, height],          # pixels
      "target": "chessboard:9x6:30mm",        # optional, informative
      "units": "mm",                          # optional unit of the board coordinates
      "skipped": ["img07.jpg"],               # optional: images/views left out
      "skipped_reasons": {"img07.jpg": "..."},  # optional: why
      "views": [
        {"name": "left01.jpg",
         "object_points": [[X, Y, Z], ...],   # N x 3, board frame (Z = 0 on a flat board)
         "image_points": [[u, v], ...],       # N x 2, pixels, (0, 0) = centre of top-left pixel
         "ids": [0, 1, ...],                  # optional: N board-point indices
         "world_from_board": {"R": [[...]], "t": [...]}}  # optional: known plane pose
      ]
    }

``world_from_board`` is given when the planes are at *known* relative positions (e.g. a
board moved by a z-raiser to known depths, Wei & Ma 1994): the transform of that view's
board frame into a common world frame. Methods that need known planes (two-plane model,
Tsai, M-matrix, classic calibration) require it on every view; the planar methods ignore it.

A rig file (``planecal-rig-observations``) holds ``"cameras": {name: {"image_size": ...,
"views": [...]}}``; views with the same name in different cameras are the same board pose
(frame).

Board-point identity (needed when board coordinates are refined, or several cameras see
the same points) comes from ``ids`` when present, else from equal object coordinates.
"""

from __future__ import annotations

import os
import re
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ._errors import FileFormatError, InputError
from ._util import (
    FILE_KINDS,
    MAX_IMAGE_SIDE,
    as_points,
    as_real_array,
    read_json,
    same_version,
    write_json,
    wrong_format,
)
from .geometry.pose import Pose

__all__ = ["View", "Observations", "RigObservations", "check_camera_name", "check_ids", "index_board",
           "load_observations", "pad_views", "view_problem", "view_problems", "MIN_VIEW_POINTS"]

#: A view needs at least this many points (a homography has 8 degrees of freedom; 6 points leave
#: a little redundancy against a wrong corner): ``planecal.solvers.single.check_views`` leaves out a
#: view of fewer, and outlier rejection removes a view whole rather than leave it fewer.
MIN_VIEW_POINTS = 6

#: Units of board coordinates (a target's ``SIZE`` unit, an observations file's ``units``), each
#: with its length in millimetres.
BOARD_UNIT_MM = {"mm": 1.0, "cm": 10.0, "m": 1000.0, "in": 25.4}
BOARD_UNITS = tuple(BOARD_UNIT_MM)

#: The kinds of target string whose lengths carry a unit (``planecal.targets``: ``KIND:...:30mm``).
_LENGTH_KINDS = ("chessboard", "circles", "acircles", "charuco", "aprilgrid")
_LENGTH = re.compile(r"^\s*(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?\s*(" + "|".join(BOARD_UNITS) + r")\s*$",
                     re.IGNORECASE)


def target_unit(target: object) -> str | None:
    """The length unit a target string names (``"chessboard:9x6:30mm"`` -> ``"mm"``), or None.

    Only the unit is read, not the target (that is :func:`planecal.targets.parse_target`, a layer
    above), by its rule: the unit of the first length (a ChArUco's square, whose unit the marker's
    length is converted to), in any case (``30MM``); None for a string of another form, a file name,
    or lengths without a unit.
    :class:`Observations` refuses ``units`` that contradict it, so that observations built in Python
    cannot be calibrated under a unit their own target contradicts (a 10x baseline in a file the
    target check of :func:`planecal.load` later refuses).
    """
    if not isinstance(target, str):
        return None
    parts = target.split(":")
    if parts[0].strip().lower() not in _LENGTH_KINDS:
        return None
    for p in parts[1:]:
        m = _LENGTH.match(p)
        if m:
            return m.group(1).lower()
    return None


FORMAT = "planecal-observations"
RIG_OBSERVATIONS_FORMAT = "planecal-rig-observations"
#: Old name of :data:`RIG_OBSERVATIONS_FORMAT` (``solvers.rig.RIG_RESULT_FORMAT`` is the rig result's).
RIG_FORMAT = RIG_OBSERVATIONS_FORMAT
VERSION = 1
_RENAMED = {
    "objectPoints": "object_points",
    "imagePoints": "image_points",
    "object": "object_points",
    "image": "image_points",
    "size": "image_size",
    "imageSize": "image_size",
}


@dataclass(eq=False)  # identity: ``==`` of the generated comparison was ambiguous on the point arrays
class View:
    """One image of the target.

    Attributes
    ----------
    name
        Image or frame name (unique within an :class:`Observations`).
    object_points
        (N, 3) board coordinates (board frame; length unit of the target, e.g. mm).
    image_points
        (N, 2) measured pixels.
    ids
        (N,) integer board-point indices, or None.
    world_from_board
        Known pose of this view's board frame in a common world frame (planes at known
        relative positions), or None.
    """

    name: str
    object_points: np.ndarray
    image_points: np.ndarray
    ids: np.ndarray | None = None
    world_from_board: Pose | None = None

    def __post_init__(self) -> None:
        self.name = str(self.name)
        where = f"view {self.name!r}"
        # copies: a later in-place edit of the caller's arrays must not reach validated points
        self.object_points = as_points(self.object_points, 3, f"{where}: object_points", copy=True)
        self.image_points = as_points(self.image_points, 2, f"{where}: image_points", copy=True)
        big = np.abs(self.object_points) > MAX_BOARD_COORDINATE
        if big.any():
            k = tuple(int(i) for i in np.argwhere(big)[0])
            raise InputError(
                f"{where}: object_points: value {self.object_points[k]:.3g} at index {k} is beyond "
                f"{MAX_BOARD_COORDINATE:g} board units",
                hint="give the board coordinates in its length unit (e.g. mm)",
            )
        if len(self.object_points) != len(self.image_points):
            raise InputError(
                f"{where}: {len(self.object_points)} object points but "
                f"{len(self.image_points)} image points"
            )
        if self.ids is not None:
            as_real_array(self.ids, f"{where}: ids", "integers")  # no booleans or strings
            ids = np.asarray(self.ids)
            if ids.shape != (len(self.object_points),) or not np.issubdtype(ids.dtype, np.integer):
                n = len(self.object_points)
                got = f"shape {ids.shape}" if ids.shape != (n,) else f"{ids.dtype} values"
                raise InputError(f"{where}: ids must be {n} integers, an array of shape ({n},), got {got}")
            u, count = np.unique(ids, return_counts=True)
            if len(u) != len(ids):  # (which ones: "ids contain duplicates" left the search to the user)
                dup = u[count > 1]
                where_ = [", ".join(map(str, np.flatnonzero(ids == d)[:4])) for d in dup[:3]]
                shown = "; ".join(f"id {int(d)} {int(c)} times (points {w})"
                                  for d, c, w in zip(dup[:3], count[count > 1][:3], where_))
                raise InputError(f"{where}: ids contain duplicates: {shown}"
                                 + (f" and {len(dup) - 3} more" if len(dup) > 3 else ""),
                                 hint="an id names one board point: each may appear once per view")
            self.ids = ids.astype(np.int64)
        if self.world_from_board is not None and not isinstance(self.world_from_board, Pose):
            raise InputError(f"{where}: world_from_board must be a Pose")

    @property
    def world_points(self) -> np.ndarray:
        """(N, 3) object points in the world frame (requires ``world_from_board``)."""
        if self.world_from_board is None:
            raise InputError(
                f"view {self.name!r} has no known plane pose (world_from_board)",
                hint="this method needs planes at known relative positions",
            )
        return self.world_from_board.apply(self.object_points)

    def __len__(self) -> int:
        return len(self.image_points)

    def __repr__(self) -> str:  # a summary: printing a view must not dump every point
        extra = (", ids" if self.ids is not None else "") + (", world_from_board" if self.world_from_board else "")
        return f"View({self.name!r}, {len(self)} points{extra})"

    def to_dict(self) -> dict:
        """The view as the JSON object of an observations file: ``name``, ``object_points`` (N, 3) and
        ``image_points`` (N, 2) as lists, and ``ids`` (N,) / ``world_from_board`` where set."""
        d = {
            "name": self.name,
            "object_points": self.object_points.tolist(),
            "image_points": self.image_points.tolist(),
        }
        if self.ids is not None:
            d["ids"] = self.ids.tolist()
        if self.world_from_board is not None:
            d["world_from_board"] = self.world_from_board.to_dict()
        return d

    @classmethod
    def from_dict(cls, d: dict, where: str) -> View:
        """A view from its JSON object (:meth:`to_dict`); ``where`` names it in the messages.

        Raises
        ------
        FileFormatError
            Not an object, a field renamed since, or points of the wrong shape or not finite.
        """
        if not isinstance(d, dict):
            raise FileFormatError(f"{where}: a view must be an object")
        for old, new in _RENAMED.items():
            if old in d and new not in d:
                raise FileFormatError(f"{where}: field {old!r} is now called {new!r}")
        for key in ("name", "object_points", "image_points"):
            if key not in d:
                raise FileFormatError(f"{where}: missing field {key!r}")
        pose = None
        if d.get("world_from_board") is not None:
            wb = d["world_from_board"]
            try:
                pose = Pose(as_real_array(wb["R"], f"{where}: world_from_board.R"),
                            as_real_array(wb["t"], f"{where}: world_from_board.t"))
            except InputError as exc:  # (Pose checks finiteness and that R is a rotation)
                msg = exc.message if exc.message.startswith(where) else f"{where}: world_from_board: {exc.message}"
                raise FileFormatError(msg, exc.hint) from None
            except (KeyError, TypeError, ValueError):
                raise FileFormatError(f"{where}: world_from_board needs R (3x3) and t (3)") from None
        try:
            return cls(d["name"], d["object_points"], d["image_points"], d.get("ids"), pose)
        except InputError as exc:
            raise FileFormatError(f"{where}: {exc.message}", exc.hint) from None


@dataclass(eq=False)  # identity: ``==`` of the generated comparison was ambiguous on the point arrays
class Observations:
    """Views of a planar target by one camera.

    Attributes
    ----------
    image_size
        ``(width, height)`` pixels.
    views
        The views, in order.
    target
        Target description (e.g. ``chessboard:9x6:30mm``), informative.
    units
        Length unit of the board coordinates, informative.
    skipped
        Names of images in which the target was not found (filled by detection).
    skipped_reasons
        Name -> why that image or view was skipped (file field ``skipped_reasons``).
    """

    image_size: tuple[int, int]
    views: list[View]
    target: str | None = None
    units: str | None = None
    skipped: list[str] = field(default_factory=list)
    skipped_reasons: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.image_size = check_image_size(self.image_size)
        if not isinstance(self.views, list | tuple) or not all(isinstance(v, View) for v in self.views):
            what = type(self.views).__name__ if not isinstance(self.views, list | tuple) else \
                f"a list holding {type(next(v for v in self.views if not isinstance(v, View))).__name__}"
            raise InputError(f"views must be a list of View, got {what}",
                             hint="build them with Observations.from_arrays(object_points, image_points, image_size)")
        self.views = list(self.views)  # (a copy: appending to the caller's list does not change these)
        self.skipped = [] if self.skipped is None else list(self.skipped)
        self.skipped_reasons = {} if self.skipped_reasons is None else dict(self.skipped_reasons)
        if self.units is not None and self.units not in BOARD_UNITS:
            raise InputError(f"the board unit {self.units!r} is not one of {', '.join(BOARD_UNITS)}",
                             hint="give the unit of the board coordinates (e.g. \"units\": \"mm\"), or leave it out")
        unit = target_unit(self.target)
        if unit is not None and self.units is not None and self.units != unit:
            raise InputError(f"units {self.units!r} contradicts its target {self.target}, whose lengths are in {unit}",
                             hint=f"drop 'units' or give \"units\": \"{unit}\" (the object points are in the "
                                  "target's unit)")
        names = [v.name for v in self.views]
        dup = {n for n, k in Counter(names).items() if k > 1}  # (list.count was quadratic in the views)
        if dup:
            raise InputError(f"duplicate view names: {sorted(dup)}")
        check_inside_image(self.views, self.image_size)
        check_ids(self.views, lambda: [f"view {n!r}" for n in names])

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_arrays(
        cls,
        object_points: Sequence,
        image_points: Sequence,
        image_size: tuple[int, int],
        names: Sequence[str] | None = None,
        ids: Sequence | None = None,
        **kw: object,
    ) -> Observations:
        """Build from per-view lists of (N, 3) object and (N, 2) image points (OpenCV style).

        Per view, object points (N, 3) or OpenCV's (N, 1, 3), or (N, 2) board XY (Z = 0); image
        points (N, 2) or (N, 1, 2). ``object_points`` may also be a single (N, 3) array shared
        by all views. ``names`` defaults to ``view000``, ``view001``, ...; ``names`` and ``ids``
        (per view an (N,) array of point ids, or OpenCV's (N, 1) ``charucoIds``, or None) have one
        entry per view. ``image_size`` is ``(width, height)`` in pixels; the object points are in the
        board's unit (e.g. mm). The keywords ``kw`` are the constructor's: ``target`` (the target
        string), ``units``, ``skipped`` (names of views left out) and ``skipped_reasons`` (name -> why).

        Raises
        ------
        InputError
            Lists of different lengths, points of the wrong shape or not finite, a single array
            where a list of views is expected.
        """
        if isinstance(image_points, np.ndarray) and image_points.ndim == 2:
            raise InputError(f"image_points: a list of per-view arrays is expected, got one array of shape "
                             f"{image_points.shape}", hint="pass [points] for a single view")
        image_points = _per_view(image_points, "image_points", 2)
        if isinstance(object_points, np.ndarray) and object_points.ndim == 2:
            object_points = [object_points] * len(image_points)
        object_points = _per_view(object_points, "object_points", 3)
        if len(object_points) != len(image_points):
            raise InputError(
                f"{len(object_points)} object-point arrays but {len(image_points)} image-point arrays"
            )
        if names is None:
            names = [f"view{i:03d}" for i in range(len(image_points))]
        if isinstance(names, str | bytes | dict) or not hasattr(names, "__iter__"):
            raise InputError(f"names must be a list of one name per view, got {_type_name(names)}")
        names = list(names)
        if len(names) != len(image_points):
            raise InputError(f"{len(names)} names for {len(image_points)} views")
        if ids is not None and (isinstance(ids, str | bytes | dict) or not hasattr(ids, "__iter__")):
            raise InputError(f"ids must be a list of one id array (or None) per view, got {_type_name(ids)}")
        ids = list(ids) if ids is not None else [None] * len(image_points)
        if len(ids) != len(image_points):
            raise InputError(f"{len(ids)} id arrays for {len(image_points)} views",
                             hint="give one id array (or None) per view")
        views = [View(n, _opencv_points(o, 3, f"view {k} ({n!r}): object_points"),
                      _opencv_points(i, 2, f"view {k} ({n!r}): image_points"), _opencv_ids(d))
                 for k, (n, o, i, d) in enumerate(zip(names, object_points, image_points, ids))]
        return cls(image_size, views, **kw)

    # ------------------------------------------------------------------ access
    def __len__(self) -> int:
        return len(self.views)

    def __repr__(self) -> str:  # a summary: printing observations must not dump every point
        w, h = self.image_size
        extra = "".join(f", {k}={v!r}" for k, v in (("target", self.target), ("units", self.units)) if v)
        skipped = f", {len(self.skipped)} skipped" if self.skipped else ""
        return f"Observations({w}x{h} px, {len(self)} views, {self.n_points} points{extra}{skipped})"

    @property
    def names(self) -> list[str]:
        """The views' names, in order."""
        return [v.name for v in self.views]

    @property
    def n_points(self) -> int:
        """The number of points over all views."""
        return int(sum(len(v) for v in self.views))

    @property
    def has_known_planes(self) -> bool:
        """True if every view carries ``world_from_board`` (planes at known positions)."""
        return bool(self.views) and all(v.world_from_board is not None for v in self.views)

    def subset(self, indices: Sequence[int] | slice) -> Observations:
        """Observations restricted to the views at ``indices`` (in that order): integers (negative
        ones count from the end) or a ``slice``."""
        if isinstance(indices, slice):
            indices = range(len(self.views))[indices]
        if isinstance(indices, str | bytes) or not hasattr(indices, "__iter__"):
            raise InputError(f"indices must be a sequence of view indices or a slice, got {indices!r}")
        indices = list(indices)  # (a generator is read once)
        bad = [i for i in indices if isinstance(i, bool) or not isinstance(i, int | np.integer)
               or not -len(self.views) <= i < len(self.views)]
        if bad:
            raise InputError(f"view index {bad[0]!r} is not one of the {len(self.views)} views (0 to "
                             f"{len(self.views) - 1})")
        return Observations(
            self.image_size, [self.views[i] for i in indices], self.target, self.units, list(self.skipped),
            dict(self.skipped_reasons),
        )

    def board_index(self) -> tuple[np.ndarray, list[np.ndarray]]:
        """Unique board points and, per view, the index of each observed point in them.

        Uses ``ids`` when every view has them (and checks that an id has the same object
        coordinates in every view); otherwise identifies points by equal object coordinates
        (to 1e-9 relative). See :func:`index_board`.

        Returns
        -------
        board
            (M, 3) board points.
        index
            list of (N_v,) integer arrays.

        Raises
        ------
        InputError
            The same id with different object coordinates in two views (named).
        """
        return index_board(self.views, [f"view {v.name!r}" for v in self.views])

    def padded(self, *, with_index: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
        """Views padded to a common point count.

        Returns
        -------
        obj (V, P, 3), img (V, P, 2), mask (V, P) bool, point_index (V, P) int
            ``point_index`` indexes :meth:`board_index`'s board (-1 on padding); None unless
            ``with_index``.
        """
        return pad_views(self.views, self.board_index()[1] if with_index else None)

    # ------------------------------------------------------------------ files
    def to_dict(self, *, header: bool = True) -> dict:
        """The observations as the JSON document of a ``planecal-observations`` file (``header``: with its
        ``format`` and ``version``; a rig file holds each camera's without them)."""
        d: dict = {}
        if header:
            d["format"] = FORMAT
            d["version"] = VERSION
        d["image_size"] = list(self.image_size)
        if self.target:
            d["target"] = self.target
        if self.units:
            d["units"] = self.units
        if self.skipped:
            d["skipped"] = list(self.skipped)
        if self.skipped_reasons:
            d["skipped_reasons"] = dict(self.skipped_reasons)
        d["views"] = [v.to_dict() for v in self.views]
        return d

    @classmethod
    def from_dict(cls, d: dict, where: str = "observations") -> Observations:
        """Observations from a JSON document (:meth:`to_dict`, header not checked: :meth:`from_document`
        checks it); ``where`` names the file (and camera) in the messages.

        Raises
        ------
        FileFormatError
            A malformed document (the message names the field and the view).
        """
        if not isinstance(d, dict):
            raise FileFormatError(f"{where}: expected a JSON object")
        for old, new in _RENAMED.items():
            if old in d and new not in d:
                raise FileFormatError(f"{where}: field {old!r} is now called {new!r}")
        if "image_size" not in d or "views" not in d:
            raise FileFormatError(f"{where}: needs the fields 'image_size' and 'views'")
        if not isinstance(d["views"], list):
            raise FileFormatError(f"{where}: 'views' must be a list")
        views = [View.from_dict(v, f"{where}, view {i}") for i, v in enumerate(d["views"])]
        try:
            reasons = d.get("skipped_reasons", {})
            if not isinstance(reasons, dict):
                raise FileFormatError(f"{where}: 'skipped_reasons' must be an object (name -> reason)")
            return cls(tuple(d["image_size"]), views, d.get("target"), d.get("units"), list(d.get("skipped", [])),
                       {str(k): str(v) for k, v in reasons.items()})
        except InputError as exc:
            raise FileFormatError(f"{where}: {exc.message}", exc.hint) from None

    def save(self, path: str | os.PathLike, *, force: bool = False) -> Path:
        """Write the observations file atomically (refuses to overwrite unless ``force``)."""
        return write_json(path, self.to_dict(), force=force)

    @classmethod
    def load(cls, path: str | os.PathLike) -> Observations:
        """Read a single-camera observations file (see the module docstring for the format)."""
        return cls.from_document(read_json(path), path)

    @classmethod
    def from_document(cls, d: dict, path: str | os.PathLike) -> Observations:
        """:meth:`load` of a file already parsed: ``d`` its JSON document, ``path`` its name (for the
        messages). A large file is parsed once (a 51 MB file takes 4.7 s to parse here)."""
        fmt = d.get("format")
        if fmt == RIG_OBSERVATIONS_FORMAT:
            raise FileFormatError(
                f"{path} holds rig observations (several cameras)",
                hint="use planecal calibrate-rig, or RigObservations.load",
            )
        _check_header(d, FORMAT, path)
        return cls.from_dict(d, str(path))


def _opencv_ids(d):
    """One view's ids: OpenCV's (N, 1) column (``CharucoDetector.detectBoard``'s ``charucoIds``, as its
    corners are (N, 1, 2)) as (N,); anything else as given (:class:`View` checks it)."""
    if isinstance(d, np.ndarray) and d.ndim == 2 and d.shape[1] == 1:
        return d[:, 0]
    return d


def _per_view(a, name: str, dim: int) -> list:
    """``from_arrays``'s per-view sequence as a list; anything that is not a sequence of views (None, a
    number, a dict, a string) is refused by its type (``list(None)`` was a TypeError, a dict's keys were
    counted as views: "1 object-point arrays but 13 image-point arrays")."""
    if isinstance(a, dict | str | bytes | set | frozenset) or not hasattr(a, "__iter__"):
        raise InputError(f"{name} must be a list with one array of points per view (OpenCV's "
                         f"{'imagePoints' if dim == 2 else 'objectPoints'}: (N, {dim}) or (N, 1, {dim}) each), got "
                         f"{_type_name(a)}", hint=f"e.g. [points_view0, points_view1, ...], each an (N, {dim}) array")
    return list(a)


def _type_name(a) -> str:
    t = type(a).__name__
    return "None" if a is None else f"{'an' if t[0] in 'aeiou' else 'a'} {t}"


def _opencv_points(a, dim: int, name: str) -> np.ndarray:
    """One view's points as (N, dim): (N, dim) or OpenCV's (N, 1, dim); object points (N, 2) are
    board XY with Z = 0. Any other shape (a transposed (dim, N) array, a flat list) is refused,
    not reshaped."""
    if isinstance(a, dict | str | bytes | set | frozenset) or a is None:  # (the message printed a dict whole)
        raise InputError(f"{name}: expected a numeric array of shape (N, {dim}) or (N, 1, {dim}), got {_type_name(a)}",
                         hint="one row per point" + (": a dict of columns is np.column_stack([u, v])" if
                                                     isinstance(a, dict) else ""))
    arr = as_real_array(a, name, f"a numeric array of shape (N, {dim}) or (N, 1, {dim})")
    if arr.ndim == 3 and arr.shape[1] == 1:
        arr = arr[:, 0]
    if dim == 3 and arr.ndim == 2 and arr.shape[1] == 2:
        arr = np.c_[arr, np.zeros(len(arr))]
    if arr.ndim != 2 or arr.shape[1] != dim:
        raise InputError(f"{name}: expected shape (N, {dim}) or (N, 1, {dim}), got {arr.shape}",
                         hint="one row per point (a transposed array has one row per coordinate)")
    return arr


#: Characters a rig camera's name cannot hold: they separate the name from what follows it in
#: ``rig.json:NAME``, ``--camera NAME=INPUT``, ``--cameras A,B`` and file paths.
_NAME_SEPARATORS = ":=,/\\"


def check_camera_name(name: object, where: str = "camera name") -> str:
    """``name`` as a rig camera's name, or an :class:`InputError` naming the problem.

    A name is a non-empty string without ``: = , / \\`` (see :data:`_NAME_SEPARATORS`) and
    without leading or trailing spaces, so that ``rig.json:NAME`` and ``--camera NAME=...``
    address it.
    """
    text = str(name)
    bad = sorted({c for c in text if c in _NAME_SEPARATORS})
    if not text.strip() or text != text.strip() or bad:
        why = ("is empty" if not text.strip() else "has spaces at an end" if text != text.strip()
               else f"holds {' '.join(repr(c) for c in bad)}")
        raise InputError(f"{where} {text!r} {why}: the camera could not be named by it afterwards (as in "
                         "rig.json:NAME, NAME=INPUT or A,B)",
                         hint="name cameras with letters, digits, '-', '_' or '.', e.g. cam0, left")
    return text


@dataclass(eq=False)  # identity: ``==`` of the generated comparison was ambiguous on the point arrays
class RigObservations:
    """Observations of the same target poses by several cameras.

    ``cameras`` maps camera name to :class:`Observations`; views with equal names are the
    same board pose (frame).
    """

    cameras: dict[str, Observations]

    def __post_init__(self) -> None:
        if not self.cameras:
            raise InputError("a rig needs at least one camera")
        if not isinstance(self.cameras, dict):
            raise InputError(f"cameras must be a dict camera name -> Observations, got {type(self.cameras).__name__}")
        self.cameras = {str(k): v for k, v in self.cameras.items()}  # (names are checked where a rig is
        for n, o in self.cameras.items():                            # calibrated: files of older versions load)
            if not isinstance(o, Observations):
                raise InputError(f"camera {n!r}: expected Observations, got {type(o).__name__}")
            dup = {f for f, k in Counter(v.name for v in o.views).items() if k > 1}  # (a view renamed since)
            if dup:
                raise InputError(f"camera {n!r}: duplicate view names: {sorted(dup)}",
                                 hint="a view's name is its frame: give each frame of a camera once")
        units = {n: getattr(o, "units", None) for n, o in self.cameras.items()}
        if len({u for u in units.values() if u is not None}) > 1:
            raise InputError("the cameras' board coordinates are in different units ("
                             + ", ".join(f"{n}: {u}" for n, u in units.items() if u is not None) + ")",
                             hint="give every camera's board points in one unit")
        check_ids([v for o in self.cameras.values() for v in o.views],
                  lambda: [f"camera {c!r}, view {v.name!r}" for c, o in self.cameras.items() for v in o.views])

    def __repr__(self) -> str:  # a summary: printing observations must not dump every point
        cams = ", ".join(f"{k}: {len(v)} views" for k, v in self.cameras.items())
        return f"RigObservations({len(self.cameras)} cameras ({cams}), {len(self.frames)} frames)"

    @property
    def frames(self) -> list[str]:
        """Names of all frames seen by at least one camera, sorted naturally."""
        names = {n for obs in self.cameras.values() for n in obs.names}
        return sorted(names, key=_natural_key)

    def board_index(self) -> tuple[np.ndarray, list[np.ndarray]]:
        """Unique board points over every camera and view, and per view (cameras in order, then
        their views) the index of each point; checks that the cameras agree on the board
        (:func:`index_board`, the messages name camera, view and id).

        Returns
        -------
        board
            (M, 3) board points (the board's unit).
        index
            One (N_v,) integer array per view, indices into ``board``.
        """
        views = [v for obs in self.cameras.values() for v in obs.views]
        labels = [f"camera {c!r}, view {v.name!r}" for c, obs in self.cameras.items() for v in obs.views]
        return index_board(views, labels)

    def to_dict(self) -> dict:
        """The rig observations as the JSON document of a ``planecal-rig-observations`` file."""
        return {
            "format": RIG_OBSERVATIONS_FORMAT,
            "version": VERSION,
            "cameras": {k: v.to_dict(header=False) for k, v in self.cameras.items()},
        }

    def save(self, path: str | os.PathLike, *, force: bool = False) -> Path:
        """Write a ``planecal-rig-observations`` file (atomically; an existing file only with ``force``).
        Returns the path written."""
        return write_json(path, self.to_dict(), force=force)

    @classmethod
    def load(cls, path: str | os.PathLike) -> RigObservations:
        """Read a rig observations file (``planecal-rig-observations``)."""
        return cls.from_document(read_json(path), path)

    @classmethod
    def from_document(cls, d: dict, path: str | os.PathLike) -> RigObservations:
        """:meth:`load` of a file already parsed (``d`` its JSON document, ``path`` its name)."""
        _check_header(d, RIG_OBSERVATIONS_FORMAT, path)
        cams = d.get("cameras")
        if not isinstance(cams, dict) or not cams:
            raise FileFormatError(f"{path}: 'cameras' must be a non-empty object")
        cameras = {k: Observations.from_dict(v, f"{path}, camera {k!r}") for k, v in cams.items()}
        try:
            return cls(cameras)
        except InputError as exc:
            raise FileFormatError(f"{path}: {exc.message}", exc.hint) from None


MAX_BOARD_COORDINATE = 1e12
"""Largest accepted magnitude of a board coordinate (a million km in mm): larger values are a
unit error, and their squares overflow in the solvers."""


IMAGE_MARGIN_PX = 0.5
IMAGE_MARGIN_FRACTION = 0.1
"""A point may lie outside the image area ``[-0.5, W - 0.5] x [-0.5, H - 0.5]`` (pixel centres
at integers) by at most ``IMAGE_MARGIN_PX + IMAGE_MARGIN_FRACTION * W`` (resp. ``H``). Detected
corners are inside the image; the margin admits the papers' simulations, which do not clip to
the image (the Ueshiba-Tomita replica puts points up to 7 % of the width outside its 512 x 512
image, docs/experiments/ueshiba2003.md). A wrong ``image_size`` (images declared at half their
resolution, points in other units) puts points 100 % or more outside."""


def check_image_size(value) -> tuple[int, int]:
    """``(width, height)`` as two positive integers (pixels), or :class:`InputError`.

    Booleans, strings, fractions and sizes above :data:`MAX_IMAGE_SIDE` are refused.
    """
    msg = f"image_size must be (width, height): two positive integers (pixels), got {value!r}"
    if isinstance(value, str | bytes | dict) or value is None:
        raise InputError(msg)
    try:
        size = as_real_array(list(value), "image_size", "(width, height)")
    except InputError:
        raise InputError(msg) from None
    except TypeError:
        raise InputError(msg) from None
    if size.shape != (2,) or not np.all(np.isfinite(size)) or np.any(size != np.round(size)) or np.any(size <= 0):
        raise InputError(msg)
    if np.any(size > MAX_IMAGE_SIDE):
        raise InputError(f"image_size {value!r} is larger than {MAX_IMAGE_SIDE} pixels on a side",
                         hint="give the image size in pixels")
    return int(size[0]), int(size[1])


def outside_image(points, image_size) -> np.ndarray:
    """(N,) mask of the pixels ``(N, 2)`` outside the image with the margin of
    :data:`IMAGE_MARGIN_FRACTION` (NaN rows are not outside: they are missing)."""
    size = np.asarray(image_size, dtype=np.float64)
    margin = IMAGE_MARGIN_PX + IMAGE_MARGIN_FRACTION * size
    pts = np.asarray(points, dtype=np.float64)
    return np.any((pts < -0.5 - margin) | (pts > size - 0.5 + margin), axis=1)


def check_inside_image(views: Sequence[View], image_size: tuple[int, int]) -> None:
    """Every image point lies inside the image (with the margin of :data:`IMAGE_MARGIN_FRACTION`).

    Raises
    ------
    InputError
        Naming the first view with a point outside, the point and the image size.
    """
    if not views:
        return
    out = outside_image(np.concatenate([v.image_points for v in views]), image_size)
    if out.any():
        offsets = np.cumsum([len(v) for v in views])
        first = int(np.argmax(out))
        i = int(np.searchsorted(offsets, first, side="right"))
        v = views[i]
        k = first - (int(offsets[i - 1]) if i else 0)
        n_out = int(out[offsets[i] - len(v) : offsets[i]].sum())
        u, w = v.image_points[k]
        raise InputError(
            f"view {v.name!r}: image point {k} ({u:.6g}, {w:.6g}) lies outside the declared "
            f"{image_size[0]} x {image_size[1]} image ({n_out} of its {len(v)} points do)",
            hint="check image_size (width, height in pixels) and that the image points are pixels",
        )


def pad_views(views: Sequence[View], index: Sequence[np.ndarray] | None = None):
    """Views padded to a common point count (the arrays of a bundle problem).

    Parameters
    ----------
    views
        The views, in the order of the rows.
    index
        Per view the index of each point in a board (:func:`index_board`), or None.

    Returns
    -------
    obj (V, P, 3), img (V, P, 2), mask (V, P) bool, point_index (V, P) int
        ``point_index`` is ``index`` padded with -1; None without ``index``.
    """
    V = len(views)
    P = max((len(v) for v in views), default=0)
    obj = np.zeros((V, P, 3))
    img = np.zeros((V, P, 2))
    mask = np.zeros((V, P), dtype=bool)
    idx = None if index is None else np.full((V, P), -1, dtype=np.int64)
    for i, v in enumerate(views):
        n = len(v)
        obj[i, :n] = v.object_points
        img[i, :n] = v.image_points
        mask[i, :n] = True
        if idx is not None:
            idx[i, :n] = index[i]
    return obj, img, mask, idx


#: Relative tolerance of board coordinates that must be equal (the same id in two views, a file's
#: points and its target's): coordinates round-trip exactly through JSON, so any difference above
#: rounding is a contradiction, not noise.
BOARD_RTOL = 1e-9


def board_scale(points: np.ndarray) -> float:
    """The board's extent for :data:`BOARD_RTOL`: its largest coordinate magnitude (board units), at least 1."""
    return max(float(np.abs(points).max(initial=0.0)), 1.0)


def _id_groups(ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(first, pos)``: the index of each distinct id's first occurrence, in increasing id order, and
    per entry the rank of its id (``ids[first][pos] == ids``); O(n) for small non-negative ids."""
    n = len(ids)
    if n and ids.min() >= 0 and ids.max() < 4 * n + 1024:  # small ids: a lookup table
        table = np.full(int(ids.max()) + 1, n, dtype=np.int64)
        np.minimum.at(table, ids, np.arange(n))
        used = np.flatnonzero(table < n)
        rank = np.zeros(len(table), dtype=np.int64)
        rank[used] = np.arange(len(used))
        return table[used], rank[ids]
    _, first, pos = np.unique(ids, return_index=True, return_inverse=True)
    return first, pos.reshape(-1)


def _stack(views: Sequence[View]) -> tuple[np.ndarray, np.ndarray]:
    """All object points of ``views`` (M, 3) and the offsets (V + 1,) of each view's rows."""
    offsets = np.concatenate([[0], np.cumsum([len(v) for v in views], dtype=np.int64)])
    pts = np.concatenate([v.object_points for v in views]) if views else np.zeros((0, 3))
    return pts, offsets


def check_ids(views: Sequence[View], labels: Sequence[str] | Callable[[], Sequence[str]]) -> None:
    """Every id of the views that have ``ids`` names one board point: its object coordinates are the
    same (to :data:`BOARD_RTOL` of the board's extent) wherever it occurs.

    ``labels`` name the views in the message (e.g. ``"camera 'left', view '03'"``), or is a function
    returning them (called only for the message). Checked by :class:`Observations` (within one
    camera) and :class:`RigObservations` (across the cameras), so a file or an API call that
    contradicts itself is refused before any solver runs. O(n) for ids below ~4 n; about 1 ms for
    2000 views of 54 points.

    Raises
    ------
    InputError
        Naming the id, both coordinates and both views, and how many ids disagree.
    """
    keep = [i for i, v in enumerate(views) if v.ids is not None]
    if len(keep) == 0:
        return
    sub = [views[i] for i in keep]
    pts, offsets = _stack(sub)
    ids = np.concatenate([v.ids for v in sub])
    n = len(ids)
    if n and ids.min() >= 0 and ids.max() < 4 * n + 1024:  # any one occurrence of each id, compared with all
        table = np.empty(int(ids.max()) + 1, dtype=np.int64)
        table[ids] = np.arange(n)
        diff = np.take(pts, table[ids], axis=0)
        diff -= pts
        if np.abs(diff).max(initial=0.0) <= BOARD_RTOL * board_scale(pts):
            return
    first, pos = _id_groups(ids)  # (the first occurrences, for the message)
    every = labels() if callable(labels) else labels
    _check_groups(pts, ids, first, pos, offsets, [every[i] for i in keep])


def _check_groups(pts, ids, first, pos, offsets, labels) -> None:
    dev = np.abs(pts[first][pos] - pts).max(1, initial=0.0)
    bad = np.flatnonzero(dev > BOARD_RTOL * board_scale(pts))
    if len(bad):
        k = int(bad[0])
        k0 = int(first[pos[k]])
        v0, v1 = (int(np.searchsorted(offsets, i, side="right")) - 1 for i in (k0, k))
        raise InputError(
            f"board point id {int(ids[k])} has object coordinates {np.round(pts[k0], 6).tolist()} "
            f"in {labels[v0]} but {np.round(pts[k], 6).tolist()} in {labels[v1]} "
            f"({len(np.unique(ids[bad]))} id(s) disagree)",
            hint="an id names one board point: correct the ids or object_points of the wrong view, so that every "
            "view (and every camera of a rig) describes the same board",
        )


def index_board(views: Sequence[View], labels: Sequence[str]) -> tuple[np.ndarray, list[np.ndarray]]:
    """Unique board points of ``views`` and, per view, the index of each point in them.

    With ``ids`` on every view, a point is identified by its id, and every occurrence of an id
    must have the same object coordinates (:func:`check_ids`); otherwise points are identified
    by equal object coordinates (to :data:`BOARD_RTOL` of the board's extent). ``labels`` name
    the views in the message (e.g. ``"camera 'left', view '03'"``). Used for one camera
    (:meth:`Observations.board_index`) and for a rig (:meth:`RigObservations.board_index`).

    Raises
    ------
    InputError
        The same id with different object coordinates in two views, naming the id, both views
        and both coordinates.
    """
    views = list(views)
    all_pts, offsets = _stack(views)
    if views and all(v.ids is not None for v in views):
        all_ids = np.concatenate([v.ids for v in views])
        first, pos = _id_groups(all_ids)
        _check_groups(all_pts, all_ids, first, pos, offsets, labels)
        board = all_pts[first]
    else:
        q = np.round(all_pts / (board_scale(all_pts) * BOARD_RTOL)).astype(np.int64)
        _, first, pos = np.unique(q, axis=0, return_index=True, return_inverse=True)
        pos = pos.reshape(-1)
        board = all_pts[first]
    return board, [pos[offsets[i] : offsets[i + 1]] for i in range(len(views))]


def _natural_key(s: str):
    import re

    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", s)]


_HEADER_HINTS = {
    FORMAT: "calibrate, detect and calibrate-twoplane read an observations file (what planecal detect "
            "writes) or images",
    RIG_OBSERVATIONS_FORMAT: "calibrate-rig reads a rig observations file (what calibrate-rig "
                             "--save-observations writes) or --camera NAME=IMAGES for each camera",
}


def _check_header(d: dict, fmt: str, path) -> None:
    got = d.get("format")
    if got != fmt:
        raise wrong_format(path, got, fmt, hint=_HEADER_HINTS[fmt])
    ver = d.get("version")
    if not same_version(ver, VERSION):
        raise FileFormatError(f"{path}: unsupported {fmt} version {ver!r} (this planecal reads {VERSION})")


def load_observations(path: str | os.PathLike, document: dict | None = None) -> Observations | RigObservations:
    """Read a single-camera or rig observations file, whichever it is (``document``: the file's JSON
    document if already parsed; the file is then not read again)."""
    d = read_json(path) if document is None else document
    fmt = d.get("format")
    if fmt == RIG_OBSERVATIONS_FORMAT:
        return RigObservations.from_document(d, path)
    if fmt != FORMAT and isinstance(fmt, str) and fmt in FILE_KINDS:  # (either kind is read here)
        raise FileFormatError(f"{path} is {FILE_KINDS[fmt]} ({fmt}), not an observations file (of one camera or "
                              "of a rig)", hint=_HEADER_HINTS[FORMAT])
    return Observations.from_document(d, path)


def view_problem(view) -> str | None:
    """Why a view cannot enter a planar calibration (None if it can).

    Fewer than :data:`MIN_VIEW_POINTS` points, or board points that span less than two
    directions (one row of a partly seen board: the homography, hence the pose, is then
    undetermined). The board points are exact design coordinates, so the test is strict: the
    second singular value of the centred board XY below 1e-6 of the first.
    """
    xy = np.asarray(view.object_points, dtype=np.float64)[:, :2]
    return view_problems(xy, np.array([len(xy)]))[0]


def view_problems(xy: np.ndarray, sizes: np.ndarray) -> list[str | None]:
    """:func:`view_problem` of every view at once: ``xy`` (N, 2) the board XY of all views
    concatenated, ``sizes`` (V,) the points per view (each >= 1).

    The singular values of a view's centred XY are the square roots of the eigenvalues of its
    2 x 2 scatter matrix of the coordinates scaled by the view's extent, computed in closed form
    per view (the smaller one as det / larger, free of cancellation).
    """
    sizes = np.asarray(sizes, dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    mean = np.add.reduceat(xy, starts) / sizes[:, None]
    d = xy - np.repeat(mean, sizes, axis=0)
    extent = np.maximum.reduceat(np.abs(d).max(1), starts)  # per view: O(1) coordinates, no underflow
    d = d / np.repeat(np.where(extent > 0, extent, 1.0), sizes)[:, None]
    sxx, syy, sxy = (np.add.reduceat(a, starts) for a in (d[:, 0] ** 2, d[:, 1] ** 2, d[:, 0] * d[:, 1]))
    lmax = 0.5 * (sxx + syy) + np.sqrt((0.5 * (sxx - syy)) ** 2 + sxy**2)
    with np.errstate(invalid="ignore", divide="ignore"):
        lmin = (sxx * syy - sxy**2) / lmax
    line = ~(lmin > 1e-12 * lmax)  # sigma_2 <= 1e-6 sigma_1 (also all points equal: lmax = 0)
    return [f"{n} points, at least {MIN_VIEW_POINTS} needed" if n < MIN_VIEW_POINTS
            else "the points lie on one line of the board" if ln else None
            for n, ln in zip(sizes.tolist(), line.tolist())]
