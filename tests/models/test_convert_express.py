"""planecal.models.express_in across chains: exact only where the two models are one camera (the
unified-sphere models at their perspective limit), never between kb4 and the perspective models."""

from __future__ import annotations

import numpy as np
import pytest

from planecal import Camera, InputError
from planecal.models.convert import express_in

from conftest import confirm_equal

SIZE = (640, 480)


def _rays(rng, n=500):
    """Rays through the whole 640 x 480 image of a ~555 px focal length (corners 35 deg off the axis)."""
    return np.c_[rng.uniform(-0.6, 0.6, n), rng.uniform(-0.45, 0.45, n), np.ones(n)]


def test_express_in_crosses_chains_only_where_the_cameras_are_one(rng):
    """A pinhole was 'expressed' as a kb4 with zero coefficients (the equidistant lens r = f theta,
    53.5 px off at the corners) and a zero kb4 as a pinhole: express_in checked only the non-zero
    parameters, not that the target is the same lens."""
    X = _rays(rng)
    pin = Camera("pinhole", [554.86, 558.92, 359.5, 236.3, 0.0], SIZE)
    for model in ("ds", "eucm", "omni", "opencv5", "opencv8", "radial_decentering", "photogrammetric"):
        cam = express_in(pin, model)
        assert cam.model == model
        confirm_equal(cam.project(X), pin.project(X), atol=1e-9, what=f"pinhole as {model}")
    kb0 = Camera("kb4", [554.86, 558.92, 359.5, 236.3, 0.0, 0, 0, 0, 0], SIZE)
    assert np.abs(kb0.project(X) - pin.project(X)).max() > 40.0  # (the two lenses the bug made one)
    for cam, model in ((pin, "kb4"), (kb0, "pinhole"), (kb0, "opencv5"), (kb0, "ds"),
                       (Camera("opencv5", [554.86, 558.92, 359.5, 236.3, 0.0, 0, 0, 0, 0, 0], SIZE), "kb4")):
        with pytest.raises(InputError, match=f"is another lens than model '{model}'"):
            express_in(cam, model)
    # the perspective limits are one camera, both ways, with the terms that carry
    omni = Camera("omni", [500.0, 501.0, 320.0, 240.0, 0.2, 0.0, -0.1, 0.01, 1e-3, 2e-3], SIZE)
    o5 = express_in(omni, "opencv5")
    confirm_equal(o5.params, [500, 501, 320, 240, 0.2, -0.1, 0.01, 1e-3, 2e-3, 0.0], atol=0, what="omni at xi 0")
    confirm_equal(o5.project(X), omni.project(X), atol=1e-9, what="omni as opencv5")
    confirm_equal(express_in(o5, "omni").params, omni.params, atol=0, what="opencv5 as omni")
    eucm = Camera("eucm", [500.0, 501.0, 320.0, 240.0, 0.0, 0.0, 0.7], SIZE)  # (beta means nothing at alpha 0)
    for model in ("pinhole", "ds", "opencv8"):
        confirm_equal(express_in(eucm, model).project(X), eucm.project(X), atol=1e-9, what=f"eucm as {model}")
    with pytest.raises(InputError, match="k1 = -0.1 .* cannot be expressed in model 'pinhole'.*omni camera at xi = 0"):
        express_in(omni, "pinhole")
    with pytest.raises(InputError, match="k3"):
        express_in(Camera("opencv5", [500, 501, 320, 240, 0, -0.1, 0, 0, 0, 1e-3], SIZE), "omni")
    with pytest.raises(InputError, match="another lens"):  # off its limit, an eucm is no ds
        express_in(Camera("eucm", [500.0, 501.0, 320.0, 240.0, 0.0, 0.5, 1.0], SIZE), "ds")
    # strict=False (starting values) carries fx fy cx cy skew and drops the rest, as before
    loose = express_in(kb0, "pinhole", strict=False)
    confirm_equal(loose.params, kb0.params[:5], atol=0, what="kb4 start for a pinhole")


def test_a_refusal_names_the_model_asked_for():
    """express_in(opencv5 with k1, 'eucm') was refused as 'cannot be expressed in model pinhole' (the model
    eucm passes through at alpha = 0), naming a model nobody asked for."""
    import pytest

    from planecal import InputError
    from planecal.models import Camera
    from planecal.models.convert import express_in

    cam = Camera("opencv5", [500.0, 500.0, 320.0, 240.0, 0.0, -0.1, 0.0, 0.0, 0.0, 0.0], (640, 480))
    with pytest.raises(InputError, match=r"cannot be expressed in model 'eucm': eucm is a pinhole camera only at "
                                         r"alpha = 0.*k1 = -0.1"):
        express_in(cam, "eucm")
