"""Rigid transforms named by direction (``cam_from_world``, ``cam_from_board``, ...).

A :class:`Pose` ``a_from_b`` maps coordinates of frame *b* into frame *a*:
``X_a = R X_b + t``. Composition reads like the names: ``a_from_b @ b_from_c == a_from_c``.
With ``cam_from_world`` the camera centre in the world frame is ``C = -R^T t``
(docs/conventions.md §2).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from .._errors import InputError
from .._util import as_coords, as_real_array
from .rotation import R_from_rotvec, nearest_rotation, rotvec_from_R

__all__ = ["Pose", "ROTATION_TOL", "FROM_MATRIX_TOL"]

#: Largest ``max |R^T R - I|`` a :class:`Pose` accepts. A rotation computed in float64 is
#: orthonormal to ~1e-15; one printed with 6 decimals (C's ``%f``, ``std::cout``) to ~1.5e-6 (1e-6
#: refused 22 % of random rotations so printed), so 1e-5 admits text files and printouts and still
#: refuses any matrix that is not a rotation (a scale, a shear, a typo).
ROTATION_TOL = 1e-5

#: Largest ``max |M^T M - I|`` of the rotation part ``M`` that :meth:`Pose.from_matrix` projects onto
#: the nearest rotation: rounding (a matrix printed with 4 decimals departs by up to ~3e-4), not a
#: scale (a similarity of scale s departs by ``|s^2 - 1|``: refused beyond ``|s - 1| ~ 5e-4``), a shear
#: or a transposed matrix.
FROM_MATRIX_TOL = 1e-3


_EYE = np.eye(3)
_LAST_ROW = np.array([0.0, 0.0, 0.0, 1.0])
#: Rounding accepted in the last row of a homogeneous matrix: float32's (1 - 6e-8), not R's 1e-3 (a
#: last-row entry has units of 1/length: 9e-4 per mm is a projective part, not rounding).
LAST_ROW_TOL = 1e-6


@dataclass(frozen=True, eq=False)
class Pose:
    """Rigid transform ``X_a = R X_b + t`` (frame *b* to frame *a*).

    Attributes
    ----------
    R
        (3, 3) rotation matrix: orthonormal to :data:`ROTATION_TOL` with determinant +1 (it is
        kept as given, not re-orthonormalised; :meth:`from_matrix` projects onto the rotations).
    t
        (3,) translation, in the length unit of the data (e.g. mm).

    Raises
    ------
    InputError
        ``R`` or ``t`` of the wrong size, a non-finite entry, or ``R`` not a rotation (a
        reflection, a scale, a shear). The check costs ~5 us: a solver builds one pose per view,
        not per point or iteration.
    """

    R: np.ndarray
    t: np.ndarray

    def __post_init__(self) -> None:
        # copies (the caller's arrays, edited later, must not move a frozen pose); real numbers only
        R = np.array(as_real_array(self.R, "a pose's R", "a 3 x 3 rotation matrix"))
        t = np.array(as_real_array(self.t, "a pose's t", "3 translation values"))
        if R.size != 9 or t.size != 3:
            raise InputError(f"a pose needs a 3 x 3 rotation and 3 translation values, got shapes {R.shape} and "
                             f"{t.shape}")
        R, t = R.reshape(3, 3), t.reshape(3)
        if not (np.isfinite(R).all() and np.isfinite(t).all()):
            raise InputError(f"a pose needs finite numbers, got R = {R.tolist()}, t = {t.tolist()}")
        G = R.T @ R
        G -= _EYE
        err = float(np.abs(G).max())
        if err > ROTATION_TOL or np.linalg.det(R) <= 0:
            what = "a reflection (det R < 0)" if np.linalg.det(R) < 0 and err <= ROTATION_TOL else (
                f"not orthonormal: max |R^T R - I| = {err:.2g} > {ROTATION_TOL:g}")
            raise InputError(f"a pose's R must be a rotation matrix; this one is {what}",
                             hint="give an orthonormal R with det +1 (Pose.from_rotvec; Pose.from_matrix takes the "
                             "nearest rotation of a rounded one)")
        R.flags.writeable = False  # (a frozen pose, hashed by value: its arrays cannot change either)
        t.flags.writeable = False
        object.__setattr__(self, "R", R)
        object.__setattr__(self, "t", t)

    def __eq__(self, other: object) -> bool:
        """Value equality: the same ``R`` and ``t`` entries (``np.array_equal``; a pose computed
        another way differs by rounding: compare those with a tolerance)."""
        if not isinstance(other, Pose):
            return NotImplemented
        return bool(np.array_equal(self.R, other.R) and np.array_equal(self.t, other.t))

    def __hash__(self) -> int:  # consistent with __eq__ (hash(0.0) == hash(-0.0))
        return hash((*self.R.ravel().tolist(), *self.t.tolist()))

    @classmethod
    def identity(cls) -> Pose:
        """The identity transform (``R = I``, ``t = 0``): frame *a* is frame *b*."""
        return cls(np.eye(3), np.zeros(3))

    @classmethod
    def from_rotvec(cls, rotvec: ArrayLike, t: ArrayLike) -> Pose:
        """Pose from a Rodrigues vector (3,) (rad) and a translation (3,) (the data's length unit).

        Raises
        ------
        InputError
            ``rotvec`` not 3 finite real numbers; ``t`` not 3 finite real numbers.
        """
        r = as_real_array(rotvec, "rotvec", "3 numbers (a Rodrigues vector, rad)")
        if r.shape != (3,) or not np.isfinite(r).all():
            raise InputError(f"rotvec must be 3 finite numbers (a Rodrigues vector, rad), got "
                             f"{r.tolist() if r.size <= 9 else f'shape {r.shape}'}")
        return cls(R_from_rotvec(r), t)

    @classmethod
    def from_matrix(cls, T: ArrayLike) -> Pose:
        """Pose from a 4x4 (or 3x4) homogeneous matrix ``[[R, t], [0, 0, 0, 1]]``.

        Rounding in ``R`` (up to :data:`FROM_MATRIX_TOL` in ``max |R^T R - I|``, e.g. a matrix
        printed with few decimals) is removed by taking the nearest rotation; rounding in the last
        row (up to :data:`LAST_ROW_TOL` off ``[0, 0, 0, 1]``, e.g. a float32 product) is ignored.
        Anything else is not a rigid transform and is refused rather than silently changed into one.

        Raises
        ------
        InputError
            Not a 4x4 or 3x4 array of finite real numbers; a last row other than ``[0, 0, 0, 1]``
            beyond :data:`LAST_ROW_TOL` (e.g. a transposed matrix, whose translation sits in that
            row, or a projective one);
            ``R`` a reflection (det < 0, a left-handed frame); ``R`` farther from orthonormal than
            :data:`FROM_MATRIX_TOL` (a scale or shear: a similarity, or a transposed 3x4).
        """
        T = as_real_array(T, "T", "a 4 x 4 (or 3 x 4) homogeneous matrix")
        if T.shape not in ((4, 4), (3, 4)):
            raise InputError(f"T must be a 4 x 4 (or 3 x 4) homogeneous matrix [[R, t], [0, 0, 0, 1]], got shape "
                             f"{T.shape}", hint="for a rotation matrix alone use Pose(R, t)" if T.shape == (3, 3)
                             else None)
        if not np.isfinite(T).all():
            raise InputError("T must hold finite numbers, got a NaN or infinite entry")
        if T.shape == (4, 4) and np.abs(T[3] - _LAST_ROW).max() > LAST_ROW_TOL:  # (rounding accepted, as in R)
            transposed = np.abs(T[:, 3] - _LAST_ROW).max() <= LAST_ROW_TOL
            raise InputError(f"T is not a rigid transform: its last row is {T[3].tolist()}, not [0, 0, 0, 1]",
                             hint="the translation is in the last row: pass T.T (row/column-major mix-up?)"
                             if transposed else "a projective matrix has no rigid pose; give [[R, t], [0, 0, 0, 1]]")
        M = T[:3, :3]
        det = float(np.linalg.det(M))
        if det < 0:
            raise InputError(f"T's rotation part is a reflection (det {det:.3g} < 0): a left-handed frame, not a "
                             "rigid transform", hint="flip the sign of one axis of the frame to make it right-handed")
        err = float(np.abs(M.T @ M - _EYE).max())
        if err > FROM_MATRIX_TOL:
            scale = abs(det) ** (1 / 3)
            what = (f"a rotation scaled by {scale:.6g} (a similarity)"
                    if np.abs(M.T @ M / scale**2 - _EYE).max() <= FROM_MATRIX_TOL else "not orthonormal")
            raise InputError(f"T's rotation part is {what}: max |R^T R - I| = {err:.2g} > {FROM_MATRIX_TOL:g}",
                             hint="divide out the scale (and keep it apart)" if "scaled" in what else
                             "give a rotation matrix (transposed, or a shear?); rounding is accepted, a scale is not")
        return cls(nearest_rotation(M), T[:3, 3])

    @property
    def rotvec(self) -> np.ndarray:
        """Rodrigues vector of ``R`` (rad)."""
        return rotvec_from_R(self.R)

    @property
    def centre(self) -> np.ndarray:
        """Origin of frame *a* expressed in frame *b*: ``-R^T t`` (the camera centre for cam_from_world)."""
        return -self.R.T @ self.t

    @property
    def center(self) -> np.ndarray:
        """Deprecated spelling of :attr:`centre`."""
        warnings.warn("Pose.center is deprecated; use Pose.centre", DeprecationWarning, stacklevel=2)
        return self.centre

    def matrix(self) -> np.ndarray:
        """(4, 4) homogeneous matrix ``[[R, t], [0, 0, 0, 1]]`` (a new array)."""
        T = np.eye(4)
        T[:3, :3] = self.R
        T[:3, 3] = self.t
        return T

    def inverse(self) -> Pose:
        """``b_from_a`` for this ``a_from_b``."""
        return Pose(self.R.T, -self.R.T @ self.t)

    # numpy hands ``array @ pose`` to :meth:`__rmatmul__` (else its matmul failed on the pose as an object)
    __array_ufunc__ = None

    def __matmul__(self, other: Pose) -> Pose:
        """``a_from_b @ b_from_c -> a_from_c``; a Pose times an array is refused (:meth:`apply` moves points)."""
        if not isinstance(other, Pose):
            if isinstance(other, np.ndarray | list | tuple):
                raise InputError(_NOT_ARRAYS.format(f"Pose @ {type(other).__name__}"),
                                 hint="transform points (..., 3) with pose.apply(X); pose.matrix() is its 4 x 4 matrix")
            return NotImplemented
        return Pose(self.R @ other.R, self.R @ other.t + self.t)

    def __rmatmul__(self, other):
        if isinstance(other, np.ndarray | list | tuple):
            raise InputError(_NOT_ARRAYS.format(f"{type(other).__name__} @ Pose"),
                             hint="transform points (..., 3) with pose.apply(X); pose.matrix() is its 4 x 4 matrix")
        return NotImplemented

    def apply(self, X: ArrayLike) -> np.ndarray:
        """Transform points ``(..., 3)`` from frame *b* to frame *a*: ``X @ R.T + t``, ``(..., 3)``.

        Raises :class:`InputError` for points of another shape (a (3, N) array: transpose it) or
        not real numbers.
        """
        X = as_coords(X, 3, "points")
        return X @ self.R.T + self.t

    def to_dict(self) -> dict:
        """The file form ``{"R": 3 x 3 nested list, "t": 3 numbers}`` (read back by :meth:`from_dict`)."""
        return {"R": self.R.tolist(), "t": self.t.tolist()}

    @classmethod
    def from_dict(cls, d: dict) -> Pose:
        """The pose of a file's ``{"R": 3 x 3, "t": 3}`` (see :meth:`to_dict`), checked as the constructor does.

        Raises
        ------
        InputError
            Not such an object, entries that are not numbers, or ``R`` not a rotation.
        """
        if not isinstance(d, dict) or "R" not in d or "t" not in d:
            raise InputError(f"a pose must be an object {{\"R\": 3 x 3 numbers, \"t\": 3 numbers}}, got "
                             f"{repr(d)[:60]}")
        R, t = d["R"], d["t"]
        try:
            R = np.array(R, dtype=np.float64) if _all_numbers(R) else None
            t = np.array(t, dtype=np.float64) if _all_numbers(t) else None
        except ValueError:  # a ragged list
            R = t = None
        if R is None or t is None or R.shape != (3, 3) or t.shape != (3,):
            raise InputError(f"a pose must be an object {{\"R\": 3 x 3 numbers, \"t\": 3 numbers}}, got "
                             f"{repr(d)[:60]}")
        return cls(R, t)


_NOT_ARRAYS = "{}: the @ of poses composes two poses (a_from_b @ b_from_c); it does not multiply an array"


def _all_numbers(v) -> bool:
    """True if ``v`` is a list (of lists) of JSON numbers only (no text, boolean or null)."""
    if isinstance(v, list):
        return all(_all_numbers(x) for x in v)
    return isinstance(v, int | float) and not isinstance(v, bool)
