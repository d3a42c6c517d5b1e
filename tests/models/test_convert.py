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


#: ``planecal calibrate --model omni`` of OpenCV's fisheye set (left.xml corners): a real fisheye, xi = 2.11
FE_OMNI = Camera("omni", [1742.37635, 1747.50113, 616.941492, 377.955967, 0.0, 2.11240125, 0.0368412032, 0.555159613,
                          0.00375997018, 0.00259545979], (1280, 800))


def test_a_real_omni_camera_is_not_passed_off_as_a_perspective_one(tmp_path):
    """A fisheye within 90 degrees is no perspective lens: every perspective form folds over its image
    (the rational model's best fit maps two rays to one pixel), so none is offered and the refusal
    names the formats with a model for wide cameras (the reviewer found a camera told to 'calibrate
    with --model pinhole' or accept a 90 px re-fit); a wide omni lens whose perspective re-fit is one
    to one but coarse is refused with that re-fit's RMS; one beyond 90 degrees has no perspective form
    at all."""
    from planecal.io.forms import export_form

    assert share_beyond_90(FE_OMNI) == 0.0
    for tool in ("opencv", "mrcal"):
        with pytest.raises(InputError, match=f"{tool} has no model for a wide camera like this 'omni'"):
            to_foreign(FE_OMNI, tool)
        with pytest.raises(InputError, match=f"{tool} has no model for a wide camera like this 'omni'") as e:
            export_form(FE_OMNI, tool)
        assert "kalibr" in e.value.hint and "pinhole" not in e.value.hint
    inside = Camera("omni", [1200.0, 1202.0, 640.0, 400.0, 0.0, 1.2, -0.1, 0.02, 1e-3, -1e-3], (1280, 800))
    assert share_beyond_90(inside) == 0.0
    with pytest.raises(InputError, match="opencv has no exact form of this omni camera: the re-fit as opencv12 is "
                       r"off by 0\.1\d+ px RMS"):
        export_form(inside, "opencv")
    beyond = Camera("omni", [700.0, 702.0, 640.0, 400.0, 0.0, 1.2, -0.1, 0.02, 1e-3, -1e-3], (1280, 800))
    assert perspective_limit(beyond) is None
    with pytest.raises(InputError, match="opencv has no model for a wide camera like this 'omni' camera"):
        export_form(beyond, "opencv")


#: ``planecal calibrate --model eucm`` of OpenCV's stereo sample (left camera): an ordinary lens, 44 deg
#: off the axis at the image corners
L_EUCM = Camera("eucm", [533.98232288, 534.2836913, 342.02694252, 233.50988346, 0.0, 0.71316136, 0.82916307],
                (640, 480))


@pytest.mark.parametrize("cam, tool, name, rms", [
    (L_EUCM, "opencv", "opencv8", 1e-6), (L_EUCM, "mrcal", "LENSMODEL_OPENCV8", 1e-6),
    (Camera("eucm", [500.0, 501.0, 320.0, 240.0, 0.0, 0.01, 1.0], (640, 480)), "opencv", "opencv5", 1e-4),
    (None, "opencv", "opencv8", 0.005)], ids=["eucm-opencv", "eucm-mrcal", "eucm-alpha-0.01", "ds-120deg"])
def test_an_eucm_or_ds_camera_within_reach_is_refitted_as_a_richer_perspective_camera(rng, cam, tool, name, rms):
    """The perspective limit of eucm and ds is a pinhole, whose re-fit cannot absorb alpha (10.3 px RMS
    for L_EUCM, 0.377 px at alpha = 0.01): such a camera was called 'a wide camera' and refused by
    opencv and mrcal, which --max-refit-rms could not change; the richer forms of the chain hold it
    (L_EUCM as opencv8 to 2.6e-8 px, alpha = 0.01 as opencv5 to 2e-5 px, a 120 deg ds lens as opencv8 to
    0.002 px), one to one over the image. (The RMS bounds are 40 to 2.5 times the measured ones.)"""
    from planecal.io.forms import export_form
    from planecal.sim.scene import wide_camera

    cam = wide_camera("ds", 120.0, (640, 480)) if cam is None else cam
    notes = []
    form = export_form(cam, tool, notes=notes)
    assert not form.exact and form.name == name and form.fit_rms < rms and len(notes) == 1
    w, h = cam.image_size
    pix = rng.uniform([0.0, 0.0], [w - 1.0, h - 1.0], (500, 2))
    rays, ok = cam.unproject(pix)
    assert ok.all()
    confirm_equal(form.camera.project(rays), pix, atol=30 * rms, what=f"{tool} {name} re-fit")


def test_a_wide_camera_refusal_says_why_no_perspective_camera_is_offered():
    """'opencv has no model for a wide camera like this 'omni' camera' is now said only of a lens no
    perspective camera holds (an eucm camera of an ordinary lens is re-fitted as opencv8): the message
    says which reason it is, and the exporters pass it on with their own hint."""
    from planecal.io.forms import export_form

    beyond = Camera("omni", [700.0, 702.0, 640.0, 400.0, 0.0, 1.2, -0.1, 0.02, 1e-3, -1e-3], (1280, 800))
    for cam, why in [(FE_OMNI, "(no perspective model of opencv re-fits it one to one over its image: it is no "
                               "perspective lens)"),
                     (beyond, f"({100 * share_beyond_90(beyond):.3g} % of its image sees 90 degrees or more from the "
                              "axis, where no perspective camera sees)")]:
        with pytest.raises(InputError) as e:
            to_foreign(cam, "opencv")
        assert e.value.message == f"opencv has no model for a wide camera like this 'omni' camera {why}"
        with pytest.raises(InputError) as e:
            export_form(cam, "opencv")
        assert e.value.message == f"opencv has no model for a wide camera like this 'omni' camera {why}"
        assert e.value.hint == "export it with format kalibr (omni-radtan)"


def test_refit_to_a_perspective_model_of_a_camera_beyond_90_degrees_is_refused():
    """refit_camera(kb4 camera whose image reaches 116 degrees, "opencv5") came back with an RMS of NaN
    and zero distortion, without a word (the grid's rays at or beyond 90 degrees cost 1e6 px each);
    it names the angle and the way out (a wide model, or margin=), which works."""
    import numpy as np

    from planecal.models import refit_camera

    cam = Camera("kb4", [350, 352, 640.3, 400.2, 0.0, 0.02, -0.01, 0.002, -0.0005], (1280, 800))
    with pytest.raises(InputError, match=r"images only rays within 90 degrees .* reaches 116\.\d degrees") as e:
        refit_camera(cam, "opencv5")
    assert "margin=" in e.value.hint and "kb4, ds, eucm, omni" in e.value.hint
    fit, stats = refit_camera(cam, "opencv5", margin=0.3)
    assert np.isfinite(fit.params).all() and stats["rms"] < 0.1
