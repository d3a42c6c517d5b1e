"""The implicit two-plane camera model (Wei & Ma 1994) and its file format ``planecal-twoplane``.

docs/methods/twoplane.md §1.2, §5. A :class:`TwoPlaneCamera` offers the line-of-sight interface of
every measuring camera (:class:`planecal.models.PosedCamera`): ``rays(pixels)`` and
``project_world(points)`` in the world frame of the observations (the frame of
``View.world_from_board``).

* Line of sight of pixel ``(u, v)`` (§2.6): ``P1 = (A(u, v), 0)`` on plane 1 (frame ``O1``) and
  ``P2 = Rbar (B(u, v), 0) + tbar`` on plane 2; with the perspectivity ``B = C A`` (eq. 30).
* Projection of a 3-D point ``P`` (§2.6, §3.7): intersect the line ``(Cc, P)`` with plane 2 and map
  the intersection to the image with ``Bbar`` (eqs. 12-14, 39). ``Cc`` is the Lemma 3 centre
  (with the perspectivity) or the least-squares centre of the lines of sight (§2.6).
* Validity (the model is an interpolation): pixels outside the image region covered by the
  calibration points (grown by ``margin`` pixels, default 0) are invalid, NaN and a False
  mask, unless ``extrapolate=True``; so are projections whose plane-2 point lies outside the
  domain of ``Bbar``'s fitting points (a rational map folds back far outside its domain).

File format (JSON, versioned)::

    {"format": "planecal-twoplane", "version": 1,
     "image_size": [w, h], "order": 2, "perspectivity": true, "parallel": true,
     "planes": ["Dis36", "Dis71"],                       # names of the calibration views
     "world_from_plane1": {"R": ..., "t": ...},          # O1 -> world (mm)
     "plane1_from_plane2": {"R": ..., "t": ...},         # (Rbar, tbar), eq. 16
     "centre_plane1": [x, y, z],                         # perspective centre in O1 (mm)
     "A": mapping, "B": mapping, "C": 3x3 | null, "Abar": mapping | null, "Bbar": mapping,
     "image_region": [polygon, ...],                     # pixels, convex, counter-clockwise
     "projection_region": [polygon, ...],                # plane-2 (X2, Y2) mm: Bbar's domain
     "margin": 0.0,                                      # pixels the regions are grown by
     "max_iterations": 100,                              # optional: the fit's LM limit,
     "iterations": {"A": 12, ...}, "converged": true,    # its LM runs and whether all converged
     "observations": {...}}                              # optional: the two calibration views
                                                         # (a planecal-observations document)

with ``mapping = {"order", "monomials", "src_transform", "coefficients"}`` (see
:class:`~planecal.solvers.twoplane.mapping.RationalMap`).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from ..._errors import FileFormatError, InputError
from ..._util import format_mismatch, read_json, same_version
from ...geometry.pose import Pose
from ...observations import Observations
from ..results import embedded_observations, write_result_json
from .mapping import RationalMap, ValidRegion

__all__ = ["TwoPlaneCamera", "TWOPLANE_FORMAT", "TWOPLANE_VERSION"]

TWOPLANE_FORMAT = "planecal-twoplane"
TWOPLANE_VERSION = 1


def _pixels(pixels, name: str) -> tuple[np.ndarray, tuple]:
    p = np.asarray(pixels, dtype=np.float64)
    if p.ndim == 0 or p.shape[-1] != 2:
        raise InputError(f"{name}: expected shape (..., 2), got {p.shape}")
    return p.reshape(-1, 2), p.shape[:-1]


def _scalar_fields(d: dict, where: str) -> dict:
    """``image_size``, ``order``, ``perspectivity``, ``parallel``, ``planes`` and ``margin`` of a file, checked
    for their JSON types (a string "false" is not false, "Dis36" is not a list of two names)."""
    hint = "the file was edited or damaged: correct the field, or calibrate again"
    size = d["image_size"]
    if not (isinstance(size, list) and len(size) == 2
            and all(isinstance(x, int) and not isinstance(x, bool) and x > 0 for x in size)):
        raise FileFormatError(f"{where}: field 'image_size' must be [width, height] in pixels, got {size!r}", hint=hint)
    order = d["order"]
    if isinstance(order, bool) or not isinstance(order, int):
        raise FileFormatError(f"{where}: field 'order' must be the integer 1, 2 or 3, got {order!r}", hint=hint)
    for key in ("perspectivity", "parallel"):
        if not isinstance(d[key], bool):
            raise FileFormatError(f"{where}: field {key!r} must be true or false, got {d[key]!r}", hint=hint)
    planes = d["planes"]
    if not (isinstance(planes, list) and len(planes) == 2 and all(isinstance(p, str) for p in planes)
            and planes[0] != planes[1]):
        raise FileFormatError(f"{where}: field 'planes' must name the two calibration views, got {planes!r}",
                              hint=hint)
    margin = d.get("margin", 0.0)
    if isinstance(margin, bool) or not isinstance(margin, int | float):
        raise FileFormatError(f"{where}: field 'margin' must be a number of pixels, got {margin!r}", hint=hint)
    return {"image_size": tuple(size), "order": order, "perspectivity": d["perspectivity"],
            "parallel": d["parallel"], "planes": tuple(planes), "margin": margin}


def _fit_record(d: dict, where: str) -> dict:
    """The optional ``max_iterations``, ``iterations`` and ``converged`` of a file, checked."""
    out = {}
    m = d.get("max_iterations")
    if m is not None:
        if isinstance(m, bool) or not isinstance(m, int) or m < 1:
            raise FileFormatError(f"{where}: field 'max_iterations' must be a positive integer, got {m!r}")
        out["max_iterations"] = m
    it = d.get("iterations")
    if it is not None:
        if not (isinstance(it, dict) and all(isinstance(k, str) and isinstance(v, int) and not isinstance(v, bool)
                                             and v >= 0 for k, v in it.items())):
            raise FileFormatError(f"{where}: field 'iterations' must map estimation names to iteration counts, "
                                  f"got {it!r}")
        out["iterations"] = dict(it)
    c = d.get("converged")
    if c is not None:
        if not isinstance(c, bool):
            raise FileFormatError(f"{where}: field 'converged' must be true or false, got {c!r}")
        out["converged"] = c
    return out


@dataclass
class TwoPlaneCamera:
    """Implicit two-plane camera: n-th order mappings between the image and two planes.

    Frames: ``O1``/``O2`` are the board frames of the two calibration views (``Z = 0`` on each
    plane, mm); ``world`` is the frame of ``View.world_from_board``. Implements
    :class:`~planecal.models.LineOfSight` (:meth:`rays`, :meth:`project_world`).

    Attributes
    ----------
    image_size
        ``(width, height)`` pixels.
    order
        Mapping order n (1, 2, 3).
    perspectivity
        True if the pinhole constraint is imposed (``B = C A``, projection by ``Bbar`` only).
    parallel
        True if the calibration planes are parallel (C1p-C5p), else ordinary (C1-C5).
    world_from_plane1
        Pose of ``O1`` in the world frame.
    plane1_from_plane2
        ``(Rbar, tbar)``: ``X1 = Rbar X2 + tbar`` (eq. 16).
    A, B
        Back-projection mappings: pixels -> ``(X1, Y1)`` and pixels -> ``(X2, Y2)`` (mm).
    Bbar
        Projection mapping ``(X2, Y2)`` (mm) -> pixels.
    Abar
        Projection mapping ``(X1, Y1)`` -> pixels (None with the perspectivity).
    C
        (3, 3) perspectivity ``pi1 -> pi2`` (metric), or None.
    centre_plane1
        (3,) perspective centre in ``O1`` (mm).
    region
        Image region covered by the calibration points (pixels): the convex hull of the image
        points of both planes (with the perspectivity) or the intersection of the two hulls.
    projection_region
        Plane-2 region (mm, ``O2``) covered by the points ``Bbar`` was fitted to.
    planes
        Names of the two calibration views.
    margin
        Pixels by which ``region`` is grown when testing validity (0: strict interpolation);
        ``projection_region`` is grown by the corresponding length on plane 2.
    observations
        The two calibration views (image points, board points, ``world_from_board``) the model was
        fitted to, saved so that its residuals and coverage can be recomputed (docs/report.md);
        None in files written before they were saved.
    max_iterations, iterations, converged
        The fit's LM limit per estimation, its LM linearisations per estimated block and whether
        every estimation converged (``TwoPlaneResult``), saved so that ``planecal show`` prints them
        and the report's re-fits use the same limit; None in files written before they were saved.
    """

    image_size: tuple[int, int]
    order: int
    perspectivity: bool
    parallel: bool
    world_from_plane1: Pose
    plane1_from_plane2: Pose
    A: RationalMap
    B: RationalMap
    Bbar: RationalMap
    centre_plane1: np.ndarray
    region: ValidRegion
    projection_region: ValidRegion
    Abar: RationalMap | None = None
    C: np.ndarray | None = None
    planes: tuple[str, str] = ("plane1", "plane2")
    margin: float = 0.0
    observations: Observations | None = None
    max_iterations: int | None = None
    iterations: dict[str, int] | None = None
    converged: bool | None = None

    def __post_init__(self) -> None:
        # built in Python (files are checked field by field in from_dict): the same rules, as InputError
        size = self.image_size
        if (isinstance(size, str | bytes) or np.ndim(size) != 1 or len(size) != 2
                or not all(isinstance(x, int | np.integer) and not isinstance(x, bool) and x > 0 for x in size)):
            raise InputError(f"image_size must be (width, height) in pixels, got {size!r}")
        self.image_size = (int(size[0]), int(size[1]))
        if isinstance(self.order, bool) or not isinstance(self.order, int | np.integer) or self.order not in (1, 2, 3):
            raise InputError(f"order must be the mapping order 1, 2 or 3, got {self.order!r}")
        self.order = int(self.order)
        for key in ("perspectivity", "parallel"):
            if not isinstance(getattr(self, key), bool | np.bool_):
                raise InputError(f"{key} must be True or False, got {getattr(self, key)!r}")
        self.perspectivity = bool(self.perspectivity)
        self.parallel = bool(self.parallel)
        planes = self.planes
        if (isinstance(planes, str) or np.ndim(planes) != 1 or len(planes) != 2
                or not all(isinstance(p, str) for p in planes) or planes[0] == planes[1]):
            raise InputError(f"planes must name the two calibration views, e.g. ('Dis36', 'Dis71'), got {planes!r}")
        self.planes = (planes[0], planes[1])
        for key in ("world_from_plane1", "plane1_from_plane2"):
            if not isinstance(getattr(self, key), Pose):
                raise InputError(f"{key} must be a planecal Pose, got {type(getattr(self, key)).__name__}")
        for key in ("A", "B", "Bbar") + (() if self.Abar is None else ("Abar",)):
            m = getattr(self, key)
            if not isinstance(m, RationalMap):
                raise InputError(f"{key} must be a RationalMap, got {type(m).__name__}")
            if m.order != self.order:
                raise InputError(f"the mappings' orders differ from 'order' ({self.order}): mapping {key} is of "
                                 f"order {m.order}")
        if self.centre_plane1 is None:
            raise InputError("centre_plane1 must hold the 3 coordinates of the perspective centre in O1 (mm), got None")
        for key, shape in (("centre_plane1", (3,)), ("C", (3, 3))):
            value = getattr(self, key)
            if value is None:
                continue
            try:
                a = np.asarray(value, dtype=np.float64)
            except (TypeError, ValueError):
                raise InputError(f"{key} must hold {int(np.prod(shape))} finite numbers {shape}, "
                                 f"got {value!r}") from None
            if a.size != int(np.prod(shape)) or not np.all(np.isfinite(a)):
                raise InputError(f"{key} must hold {int(np.prod(shape))} finite numbers {shape}, got shape {a.shape}"
                                 f"{'' if np.all(np.isfinite(a)) else ' with non-finite values'}")
            setattr(self, key, a.reshape(shape))
        if self.perspectivity and self.C is None:
            raise InputError("a model with the perspectivity needs the matrix 'C' (pi1 -> pi2)")
        if not self.perspectivity and self.Abar is None:
            raise InputError("a model without the perspectivity needs the mapping 'Abar' (the projection of plane 1)")
        if isinstance(self.margin, bool) or not isinstance(self.margin, int | float | np.integer | np.floating):
            raise InputError(f"margin must be a non-negative number of pixels, got {self.margin!r}")
        self.margin = float(self.margin)
        if not np.isfinite(self.margin) or self.margin < 0:
            raise InputError(f"margin must be a non-negative number of pixels, got {self.margin!r}")

    # ------------------------------------------------------------------ frames
    @property
    def world_from_plane2(self) -> Pose:
        """Pose of ``O2`` in the world frame: ``world_from_plane1 @ plane1_from_plane2``."""
        return self.world_from_plane1 @ self.plane1_from_plane2

    @property
    def centre(self) -> np.ndarray:
        """(3,) perspective centre in the world frame (mm)."""
        return self.world_from_plane1.apply(self.centre_plane1)

    @property
    def valid_region(self) -> ValidRegion:
        """The image region covered by the calibration points (alias of ``region``)."""
        return self.region

    def in_region(self, pixels: ArrayLike, margin: float | None = None) -> np.ndarray:
        """Mask ``(...)``: pixels ``(..., 2)`` inside the calibrated image region.

        The region is grown by ``margin`` pixels (default: the camera's ``margin``).
        """
        p, lead = _pixels(pixels, "pixels")
        return self.region.contains(p, self.margin if margin is None else margin).reshape(lead)

    # ------------------------------------------------------------------ lines of sight
    def plane_points(self, pixels: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """``(X1, Y1)`` and ``(X2, Y2)`` (mm, ``O1`` / ``O2``) of pixels ``(..., 2)`` (eqs. 5, 6, 30)."""
        p, lead = _pixels(pixels, "pixels")
        return self.A(p).reshape(lead + (2,)), self.B(p).reshape(lead + (2,))

    def rays(self, pixels: ArrayLike, *, extrapolate: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Lines of sight of pixels ``(..., 2)`` in the world frame (docs/methods/twoplane.md §1.2).

        Returns
        -------
        origins
            ``(..., 3)`` the point of each line on calibration plane 1 (world, mm).
        dirs
            ``(..., 3)`` unit directions, pointing away from the camera.
        valid
            ``(...)`` False (and NaN rays) outside the calibrated region grown by ``margin``
            (unless ``extrapolate``) or where a mapping is not finite.
        """
        p, lead = _pixels(pixels, "pixels")
        with np.errstate(divide="ignore", invalid="ignore"):
            X1 = self.A(p)
            X2 = self.B(p)
            P1 = np.column_stack([X1, np.zeros(len(p))])
            P2 = self.plane1_from_plane2.apply(np.column_stack([X2, np.zeros(len(p))]))
            d = P2 - P1
            d = d / np.linalg.norm(d, axis=1, keepdims=True)
            d *= np.where(np.einsum("ij,ij->i", P1 - self.centre_plane1, d) < 0, -1.0, 1.0)[:, None]
        valid = np.all(np.isfinite(d), axis=1) & np.all(np.isfinite(P1), axis=1)
        if not extrapolate:
            valid &= self.region.contains(p, self.margin)
        o = self.world_from_plane1.apply(P1)
        dw = d @ self.world_from_plane1.R.T
        o[~valid] = np.nan
        dw[~valid] = np.nan
        return o.reshape(lead + (3,)), dw.reshape(lead + (3,)), valid.reshape(lead)

    def backproject(self, pixels: ArrayLike, *,
                    extrapolate: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Alias of :meth:`rays`: ``(origins (..., 3), dirs (..., 3), valid (...))`` of pixels ``(..., 2)``."""
        return self.rays(pixels, extrapolate=extrapolate)

    # ------------------------------------------------------------------ projection
    def project_plane(self, points_xy: ArrayLike, plane: int = 2) -> np.ndarray:
        """Pixels ``(..., 2)`` of points ``(..., 2)`` on calibration plane 1 or 2 (own frame, mm).

        Raises :class:`InputError` for points of another shape or a ``plane`` other than 1 or 2.
        """
        p, lead = _pixels(points_xy, "points_xy")
        if plane == 2:
            return self.Bbar(p).reshape(lead + (2,))
        if plane != 1:
            raise InputError(f"plane must be 1 or 2, got {plane!r}")
        if self.Abar is not None:
            return self.Abar(p).reshape(lead + (2,))
        x = np.column_stack([p, np.ones(len(p))]) @ self.C.T  # eq. 38
        return self.Bbar(x[:, :2] / x[:, 2:]).reshape(lead + (2,))

    def project_world(self, points: ArrayLike, *, extrapolate: bool = False) -> np.ndarray:

        """Pixels ``(..., 2)`` of world points ``(..., 3)`` (docs/methods/twoplane.md §1.2, §5).

        The line from the centre through the point meets plane 2; ``Bbar`` maps the
        intersection to the image. NaN for points behind the centre, and (unless
        ``extrapolate``) where the plane-2 point lies outside ``projection_region`` (the domain of
        ``Bbar``'s fitting points, grown by ``margin``).
        """
        X = np.asarray(points, dtype=np.float64)
        if X.ndim == 0 or X.shape[-1] != 3:
            raise InputError(f"points: expected shape (..., 3), got {X.shape}")
        lead = X.shape[:-1]
        X = X.reshape(-1, 3)
        p2_from_world = self.world_from_plane2.inverse()
        Q = p2_from_world.apply(X)
        c2 = p2_from_world.apply(self.centre)
        with np.errstate(divide="ignore", invalid="ignore"):
            s = -c2[2] / (Q[:, 2] - c2[2])
            xy = c2[:2] + s[:, None] * (Q[:, :2] - c2[:2])
            uv = self.Bbar(xy)
        ok = np.isfinite(s) & (s > 0) & np.all(np.isfinite(uv), axis=1)
        if not extrapolate:  # (Bbar interpolates; its pixel is not tested against the hull of the *measured*
            # pixels: the model's own calibration points, predicted a noise step outside it, were NaN)
            mm_per_px = self.projection_region.scale / self.region.scale
            ok &= self.projection_region.contains(xy, self.margin * mm_per_px)
        uv[~ok] = np.nan
        return uv.reshape(lead + (2,))

    # ------------------------------------------------------------------ files
    def to_dict(self) -> dict:
        """JSON-ready dictionary of the ``planecal-twoplane`` format (module docstring)."""
        d = {
            "format": TWOPLANE_FORMAT,
            "version": TWOPLANE_VERSION,
            "image_size": list(self.image_size),
            "order": self.order,
            "perspectivity": self.perspectivity,
            "parallel": self.parallel,
            "planes": list(self.planes),
            "world_from_plane1": self.world_from_plane1.to_dict(),
            "plane1_from_plane2": self.plane1_from_plane2.to_dict(),
            "centre_plane1": self.centre_plane1.tolist(),
            "A": self.A.to_dict(),
            "B": self.B.to_dict(),
            "C": None if self.C is None else self.C.tolist(),
            "Abar": None if self.Abar is None else self.Abar.to_dict(),
            "Bbar": self.Bbar.to_dict(),
            "image_region": self.region.to_dict(),
            "projection_region": self.projection_region.to_dict(),
            "margin": self.margin,
        }
        if self.max_iterations is not None:
            d["max_iterations"] = int(self.max_iterations)
        if self.iterations is not None:
            d["iterations"] = {str(k): int(v) for k, v in self.iterations.items()}
        if self.converged is not None:
            d["converged"] = bool(self.converged)
        if self.observations is not None:
            d["observations"] = self.observations.to_dict()
        return d

    @classmethod
    def from_dict(cls, d: dict, where: str = "two-plane camera") -> TwoPlaneCamera:
        """Inverse of :meth:`to_dict`; raises :class:`FileFormatError` naming the bad field."""
        if not isinstance(d, dict):
            raise FileFormatError(f"{where}: expected a JSON object")
        if d.get("format") != TWOPLANE_FORMAT:
            raise format_mismatch(where, d.get("format"), TWOPLANE_FORMAT,
                               hint="planecal.load reads every planecal file as what it is")
        if not same_version(d.get("version"), TWOPLANE_VERSION):
            raise FileFormatError(
                f"{where}: unsupported {TWOPLANE_FORMAT} version {d.get('version')!r} "
                f"(this planecal reads {TWOPLANE_VERSION})"
            )
        need = ("image_size", "order", "perspectivity", "parallel", "planes", "world_from_plane1",
                "plane1_from_plane2", "centre_plane1", "A", "B", "Bbar", "image_region", "projection_region")
        for key in need:
            if key not in d:
                raise FileFormatError(f"{where}: missing field {key!r}")

        def pose(key):
            try:
                return Pose.from_dict(d[key])  # (checks that R is a rotation)
            except InputError as e:
                hint = "the file was edited or damaged: correct the field, or calibrate again"
                raise FileFormatError(f"{where}: {key}: {e.message}", hint=hint) from None

        fields = _scalar_fields(d, where)
        try:
            for key, n in (("C", 9), ("centre_plane1", 3)):
                value = d.get(key)
                if (key == "centre_plane1" or value is not None) and np.size(value) != n:
                    raise FileFormatError(f"{where}: field {key!r} must hold {n} numbers, got {value!r}",
                                          hint="the file was edited or damaged: correct the field, or calibrate again")
            C = None if d.get("C") is None else np.asarray(d["C"], dtype=np.float64).reshape(3, 3)
            centre = np.asarray(d["centre_plane1"], dtype=np.float64).reshape(3)
            for key, value in (("C", C), ("centre_plane1", centre)):
                if value is not None and not np.all(np.isfinite(value)):
                    raise FileFormatError(f"{where}: field {key!r} holds non-finite numbers",
                                          hint="the file was edited or damaged: correct the field, or calibrate again")
            maps = {key: RationalMap.from_dict(d[key], f"{where}: {key}") for key in ("A", "B", "Bbar")}
            maps["Abar"] = None if d.get("Abar") is None else RationalMap.from_dict(d["Abar"], f"{where}: Abar")
            cam = cls(
                **fields,
                **maps,
                world_from_plane1=pose("world_from_plane1"),
                plane1_from_plane2=pose("plane1_from_plane2"),
                centre_plane1=centre,
                region=ValidRegion.from_dict(d["image_region"], f"{where}: image_region"),
                projection_region=ValidRegion.from_dict(d["projection_region"], f"{where}: projection_region"),
                C=C,
                observations=embedded_observations(d, where),
                **_fit_record(d, where),
            )
        except FileFormatError:
            raise
        except InputError as exc:  # (the constructor's own checks)
            hint = "the file was edited or damaged: correct the field, or calibrate again"
            raise FileFormatError(f"{where}: {exc.message}", hint=hint) from None
        except (TypeError, ValueError) as exc:
            raise FileFormatError(f"{where}: invalid value ({exc})") from None
        return cam

    def save(self, path: str | os.PathLike, *, force: bool = False) -> Path:
        """Write the model atomically (refuses to overwrite unless ``force``)."""
        return write_result_json(path, self.to_dict(), force=force)

    @classmethod
    def load(cls, path: str | os.PathLike) -> TwoPlaneCamera:
        """Read a ``planecal-twoplane`` file."""
        return cls.from_dict(read_json(path), str(path))
