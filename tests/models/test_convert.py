"""planecal.models.convert: a unified-sphere camera at its perspective limit exports as the perspective
camera it is (docs #7: `--model auto` chose omni at xi = 2.6e-8, which then exported only to Kalibr)."""

from __future__ import annotations

import pytest

from planecal import Camera, InputError
from planecal.models.convert import perspective_limit, share_beyond_90, to_foreign

from conftest import confirm_equal

#: the omni camera `planecal calibrate --model auto` chose for the bundled left camera (xi = 2.6e-8)
AUTO_OMNI = Camera("omni", [533.883115, 534.021151, 342.16499, 234.20831, 0.0, 2.5514066e-08, -0.291178192,
                            0.10811844, 1.11037778e-03, 1.08230855e-04], (640, 480))


def _rays(rng, n=400):
    X = rng.normal(size=(n, 3)) * [0.35, 0.25, 0.05] + [0.0, 0.0, 1.0]
    return X


def test_the_perspective_limit_is_exact(rng):
    """omni at xi = 0 is opencv5 (k3 = 0); eucm at alpha = 0 and ds at xi = alpha = 0 are pinholes."""
    X = _rays(rng)
    for cam, model in ((Camera("omni", [500.0, 502.0, 320.0, 240.0, 0.0, 0.0, -0.2, 0.05, 1e-3, -1e-3], (640, 480)),
                        "opencv5"),
                       (Camera("eucm", [500.0, 502.0, 320.0, 240.0, 0.0, 0.0, 1.3], (640, 480)), "pinhole"),
                       (Camera("ds", [500.0, 502.0, 320.0, 240.0, 0.0, 0.0, 0.0], (640, 480)), "pinhole")):
        persp = perspective_limit(cam)
        assert persp.model == model
        confirm_equal(persp.project(X), cam.project(X), atol=1e-9, what=f"{cam.model} at its limit")
    assert perspective_limit(Camera("kb4", [500.0, 502.0, 320.0, 240.0, 0.0, 0, 0, 0, 0], (640, 480))) is None


@pytest.mark.parametrize("tool, name, model", [("opencv", "opencv5", "opencv5"), ("ros", "plumb_bob", "opencv5"),
                                               ("colmap", "OPENCV", "opencv5"), ("mrcal", "LENSMODEL_OPENCV4",
                                                                                 "opencv5")])
def test_an_omni_camera_at_xi_zero_is_refitted_as_the_perspective_camera_it_is(rng, tool, name, model):
    form = to_foreign(AUTO_OMNI, tool)
    assert not form.exact and form.name == name and form.camera.model == model
    assert form.fit_rms < 1e-4  # (it was refused: opencv has no model; ros/colmap 0.331 px as kb4)
    X = _rays(rng)
    confirm_equal(form.camera.project(X), AUTO_OMNI.project(X), atol=1e-3, what=f"{tool} re-fit")


def test_a_real_omni_camera_is_not_passed_off_as_a_perspective_one(tmp_path):
    """A wide omni camera within 90 degrees is no perspective lens: no perspective form is offered (the
    refusal names the formats with a model for wide cameras; the reviewer
    found a 120 deg ds camera told to 'calibrate with --model pinhole' or accept a 90 px re-fit); one
    beyond 90 degrees has no perspective form at all."""
    from planecal.io.forms import export_form
    from planecal.sim.scene import wide_camera

    inside = Camera("omni", [1200.0, 1202.0, 640.0, 400.0, 0.0, 1.2, -0.1, 0.02, 1e-3, -1e-3], (1280, 800))
    assert share_beyond_90(inside) == 0.0
    for cam in (inside, wide_camera("ds", 120.0, (640, 480)), wide_camera("eucm", 120.0, (640, 480))):
        for tool in ("opencv", "mrcal"):
            with pytest.raises(InputError, match=f"{tool} has no model for a wide camera like this '{cam.model}'"):
                to_foreign(cam, tool, grid=20)  # (its refusal names how far the nearest perspective camera is)
            with pytest.raises(InputError, match=f"{tool} has no model for a wide camera like this '{cam.model}'") as e:
                export_form(cam, tool)
            assert "opencv-fisheye" in e.value.hint and "kalibr" in e.value.hint and "pinhole" not in e.value.hint
    beyond = Camera("omni", [700.0, 702.0, 640.0, 400.0, 0.0, 1.2, -0.1, 0.02, 1e-3, -1e-3], (1280, 800))
    assert perspective_limit(beyond) is None
    with pytest.raises(InputError, match="opencv has no model for a wide camera like this 'omni' camera"):
        export_form(beyond, "opencv")
