"""Renamed geometry names keep working, with a DeprecationWarning (``skew`` -> ``hat``, ``center`` -> ``centre``)."""

from __future__ import annotations

import numpy as np
import pytest

from planecal._errors import InputError
from planecal.geometry import Pose, hat, skew
from planecal.geometry.rotation import R_from_rotvec


def test_hat_is_the_cross_product_matrix_and_skew_its_deprecated_alias():
    rng = np.random.default_rng(3)
    v, w = rng.normal(size=(2, 5, 3))
    assert np.allclose(np.einsum("nij,nj->ni", hat(v), w), np.cross(v, w), atol=1e-14)
    with pytest.warns(DeprecationWarning, match="hat"):
        old = skew(v)
    assert np.array_equal(old, hat(v))


def test_pose_centre_and_its_deprecated_spelling():
    rng = np.random.default_rng(4)
    pose = Pose(R_from_rotvec(rng.normal(size=3)), rng.normal(size=3))
    assert np.allclose(pose.apply(pose.centre), 0.0, atol=1e-14)
    with pytest.warns(DeprecationWarning, match="centre"):
        old = pose.center
    assert np.array_equal(old, pose.centre)


def test_old_format_constant_names_stay_importable():
    from planecal.observations import RIG_FORMAT as OLD_OBS
    from planecal.observations import RIG_OBSERVATIONS_FORMAT
    from planecal.solvers.rig import RIG_FORMAT as OLD_RIG
    from planecal.solvers.rig import RIG_RESULT_FORMAT

    assert (RIG_OBSERVATIONS_FORMAT, RIG_RESULT_FORMAT) == ("planecal-rig-observations", "planecal-rig")
    assert (OLD_OBS, OLD_RIG) == (RIG_OBSERVATIONS_FORMAT, RIG_RESULT_FORMAT)
    import planecal.sim.scene as scene

    with pytest.warns(DeprecationWarning, match="PAPER_CENTRES"):
        assert scene.PAPER_CENTERS is scene.PAPER_CENTRES


def test_a_pose_refuses_a_matrix_that_is_not_a_rotation():
    from planecal import InputError
    from planecal.geometry.pose import ROTATION_TOL

    rng = np.random.default_rng(5)
    R = R_from_rotvec(rng.normal(size=3))
    for bad, needle in ((2.0 * R, "not orthonormal"), (R @ np.diag([1.0, 1.0, -1.0]), "a reflection"),
                        (np.diag([1.0, 1.0, 0.0]), "not orthonormal"), (R + 1e-4, "not orthonormal"),
                        (np.full((3, 3), np.nan), "finite numbers")):
        with pytest.raises(InputError, match=needle):
            Pose(bad, np.zeros(3))
    with pytest.raises(InputError, match="finite numbers"):
        Pose(R, [0.0, np.inf, 0.0])
    # a rotation printed with 6 decimals (C's %f: a text file, a printout) is a rotation; kept as given
    rounded = np.round(R, 6)
    assert np.abs(rounded.T @ rounded - np.eye(3)).max() <= ROTATION_TOL
    assert np.array_equal(Pose(rounded, np.zeros(3)).R, rounded)
    # composition and inversion of checked poses stay rotations
    p = Pose(R, rng.normal(size=3))
    q = p
    for _ in range(1000):
        q = q @ p.inverse() @ p
    assert np.abs(q.R.T @ q.R - np.eye(3)).max() < 1e-12


def test_a_pose_from_a_file_names_what_it_must_be():
    from planecal import InputError

    for d in ([1, 2], {"R": np.eye(3).tolist()}, {"R": [[1, 0], [0, 1]], "t": [0, 0, 0]},
              {"R": np.eye(3).tolist(), "t": ["0", 0, 0]}, {"R": np.eye(3).tolist(), "t": [0, 0, None]}):
        with pytest.raises(InputError, match=r'a pose must be an object \{"R": 3 x 3 numbers, "t": 3 numbers\}'):
            Pose.from_dict(d)
    back = Pose.from_dict({"R": np.eye(3).tolist(), "t": [1, 2, 3]})
    assert np.array_equal(back.R, np.eye(3)) and np.array_equal(back.t, [1.0, 2.0, 3.0])


# ------------------------------------------------------------------ third round of probes (api #4, #5, #6)
T_GOOD = Pose.from_rotvec([0.1, 0.2, 0.3], [10.0, 20.0, 30.0]).matrix()


def test_from_matrix_takes_a_rigid_transform_and_removes_rounding():
    p = Pose.from_matrix(T_GOOD)
    np.testing.assert_allclose(p.matrix(), T_GOOD, atol=1e-15)
    assert Pose.from_matrix(T_GOOD[:3]) == p
    rounded = np.round(T_GOOD, 4)  # a matrix printed with 4 decimals: max |R^T R - I| ~ 1e-4
    q = Pose.from_matrix(rounded)
    np.testing.assert_allclose(q.R.T @ q.R, np.eye(3), atol=1e-14)  # the nearest rotation
    np.testing.assert_allclose(q.R, T_GOOD[:3, :3], atol=1e-4)
    # rounding in the last row too (a float32 product, 1 - 6e-8), as in R; a real entry is refused
    single = (T_GOOD.astype(np.float32) @ np.eye(4, dtype=np.float32)).astype(np.float64)
    single[3] = [1e-8, -2e-8, 0.0, np.float32(1.0) - np.float32(6e-8)]
    np.testing.assert_allclose(Pose.from_matrix(single).t, T_GOOD[:3, 3], rtol=1e-6)
    off = T_GOOD.copy()
    off[3, 0] = 9e-4  # a projective part of 9e-4 per unit length, not rounding (R's 1e-3 is another scale)
    with pytest.raises(InputError, match="last row"):
        Pose.from_matrix(off)


@pytest.mark.parametrize("make, needle", [
    (lambda T: T.T, r"last row is \[10.0, 20.0, 30.0, 1.0\].*\n.*pass T.T"),
    (lambda T: np.r_[T[:3], [[0.1, 0.2, 0.3, 1.0]]], r"last row is \[0.1, 0.2, 0.3, 1.0\].*\n.*projective"),
    (lambda T: np.c_[np.r_[T[:3, :3] * 1000, [[0, 0, 0]]], T[:, 3]], "scaled by 1000 .a similarity."),
    (lambda T: np.c_[np.r_[T[:3, :3] @ np.diag([1, 1, -1]), [[0, 0, 0]]], T[:, 3]], r"reflection \(det -1 < 0\)"),
    (lambda T: np.c_[np.r_[T[:3, :3] @ [[1, 0.1, 0], [0, 1, 0], [0, 0, 1]], [[0, 0, 0]]], T[:, 3]],
     "not orthonormal"),
    (lambda T: T[:3, :3], r"shape \(3, 3\).*\n.*Pose\(R, t\)"),
    (lambda T: np.full((4, 4), np.nan), "finite"),
    (lambda T: None, "got None"),
    (lambda T: T + 0j, "complex"),
])
def test_from_matrix_refuses_what_is_not_a_rigid_transform(make, needle):
    """api #4: the transposed matrix lost its translation, a similarity and a projective matrix were
    taken, a reflection became another proper rotation; api #6: eye(3) and NaN raised IndexError and
    LinAlgError."""
    with pytest.raises(InputError, match=needle):
        Pose.from_matrix(make(T_GOOD))


def test_pose_arguments_are_checked():
    """api #6: from_rotvec([0, 0]) raised IndexError, apply of (N, 2) points numpy's matmul error."""
    with pytest.raises(InputError, match=r"rotvec must be 3 finite numbers .*got \[0.0, 0.0\]"):
        Pose.from_rotvec([0, 0], [0, 0, 0])
    with pytest.raises(InputError, match="rotvec.*True"):
        Pose.from_rotvec([True, 0, 0], [0, 0, 0])
    with pytest.raises(InputError, match=r"points must have shape \(\.\.\., 3\), got \(4, 2\)"):
        Pose.identity().apply(np.zeros((4, 2)))
    with pytest.raises(InputError, match="t: .*strings"):
        Pose(np.eye(3), ["a", "b", "c"])


def test_pose_equality_hash_and_copies():
    """api #5: == raised numpy's ambiguous-truth error. A pose is frozen: it copies its arrays."""
    import copy

    R, t = R_from_rotvec(np.array([0.1, 0.2, 0.3])), np.array([1.0, 2.0, 3.0])
    a = Pose(R, t)
    b = Pose(R.copy(), t.tolist())
    assert a == b and not a != b and a in [Pose.identity(), b] and copy.deepcopy(a) == a
    assert a != Pose(R, t + 1e-12) and a != Pose.identity() and a != "pose"
    assert hash(a) == hash(b) and len({a, b, Pose.identity()}) == 2
    assert hash(Pose(np.eye(3), [0.0, 0.0, 0.0])) == hash(Pose(np.eye(3), [-0.0, 0.0, 0.0]))
    t[0] = 99.0  # the caller edits its array afterwards
    R[0, 0] = 5.0
    assert a.t[0] == 1.0 and a == b and abs(np.linalg.det(a.R) - 1) < 1e-12


def test_a_pose_s_arrays_are_read_only():
    """A pose is frozen and hashed by value: writing into its R or t would make it no rotation and move
    it out of a dict it is a key of (review, third round)."""
    p = Pose(np.eye(3), np.zeros(3))
    d = {p: 1}
    with pytest.raises(ValueError, match="read-only"):
        p.R[0, 0] = 5.0
    with pytest.raises(ValueError, match="read-only"):
        p.t += 1.0
    assert d[Pose(np.eye(3), np.zeros(3))] == 1
    q = Pose(p.R, p.t)  # (built from another pose's arrays: its own copies, writable ones inside the pose)
    assert q == p and q.R is not p.R


def test_a_pose_times_an_array_is_refused_with_the_way_to_move_points():
    """``pose @ X`` / ``X @ pose`` (as with a 4 x 4 matrix) failed inside numpy's matmul
    ("Input operand 0 does not have enough dimensions") or as an unsupported operand; it names
    apply and matrix()."""
    P = Pose.from_rotvec([0.1, 0.2, 0.3], [1.0, 2.0, 3.0])
    X = np.ones((5, 3))
    for f in (lambda: P @ X, lambda: X @ P, lambda: P @ [1.0, 2.0, 3.0], lambda: P @ np.eye(4)):
        with pytest.raises(InputError, match="composes two poses") as e:
            f()
        assert "pose.apply(X)" in e.value.hint and "pose.matrix()" in e.value.hint
    np.testing.assert_allclose((P @ P.inverse()).t, 0.0, atol=1e-14)
    assert np.array([P, P], dtype=object).shape == (2,)
