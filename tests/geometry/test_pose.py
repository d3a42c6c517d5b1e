"""Renamed geometry names keep working, with a DeprecationWarning (``skew`` -> ``hat``, ``center`` -> ``centre``)."""

from __future__ import annotations

import numpy as np
import pytest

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
