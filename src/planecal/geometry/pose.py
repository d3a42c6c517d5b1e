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

from .._errors import InputError
from .rotation import R_from_rotvec, nearest_rotation, rotvec_from_R

__all__ = ["Pose", "ROTATION_TOL"]

#: Largest ``max |R^T R - I|`` a :class:`Pose` accepts. A rotation computed in float64 is
#: orthonormal to ~1e-15; one printed with 6 decimals (C's ``%f``, ``std::cout``) to ~1.5e-6 (1e-6
#: refused 22 % of random rotations so printed), so 1e-5 admits text files and printouts and still
#: refuses any matrix that is not a rotation (a scale, a shear, a typo).
ROTATION_TOL = 1e-5


_EYE = np.eye(3)


@dataclass(frozen=True)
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
        R, t = np.asarray(self.R, dtype=np.float64), np.asarray(self.t, dtype=np.float64)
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
                             hint="give an orthonormal R with det +1 (Pose.from_rotvec, or Pose.from_matrix, which "
                             "takes the nearest rotation)")
        object.__setattr__(self, "R", R)
        object.__setattr__(self, "t", t)

    @classmethod
    def identity(cls) -> Pose:
        return cls(np.eye(3), np.zeros(3))

    @classmethod
    def from_rotvec(cls, rotvec, t) -> Pose:
        """Pose from a Rodrigues vector (rad) and a translation."""
        return cls(R_from_rotvec(np.asarray(rotvec, dtype=np.float64)), t)

    @classmethod
    def from_matrix(cls, T) -> Pose:
        """Pose from a 4x4 (or 3x4) homogeneous matrix; the rotation is re-orthonormalised."""
        T = np.asarray(T, dtype=np.float64)
        return cls(nearest_rotation(T[:3, :3]), T[:3, 3])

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
        """4x4 homogeneous matrix."""
        T = np.eye(4)
        T[:3, :3] = self.R
        T[:3, 3] = self.t
        return T

    def inverse(self) -> Pose:
        """``b_from_a`` for this ``a_from_b``."""
        return Pose(self.R.T, -self.R.T @ self.t)

    def __matmul__(self, other: Pose) -> Pose:
        """``a_from_b @ b_from_c -> a_from_c``."""
        if not isinstance(other, Pose):
            return NotImplemented
        return Pose(self.R @ other.R, self.R @ other.t + self.t)

    def apply(self, X) -> np.ndarray:
        """Transform points ``(..., 3)`` from frame *b* to frame *a*."""
        X = np.asarray(X, dtype=np.float64)
        return X @ self.R.T + self.t

    def to_dict(self) -> dict:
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


def _all_numbers(v) -> bool:
    """True if ``v`` is a list (of lists) of JSON numbers only (no text, boolean or null)."""
    if isinstance(v, list):
        return all(_all_numbers(x) for x in v)
    return isinstance(v, int | float) and not isinstance(v, bool)
