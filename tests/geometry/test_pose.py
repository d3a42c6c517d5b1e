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
