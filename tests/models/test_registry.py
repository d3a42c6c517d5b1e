"""The registry owns model knowledge: term selection, chains, exact forms in other tools, conversions."""

import warnings

import numpy as np
import pytest

from planecal import InputError
from planecal.models import (
    Camera,
    CameraModel,
    ForeignModel,
    available_models,
    chain,
    exact_form,
    express_in,
    foreign_models,
    get_model,
    model_for_terms,
    register_model,
    to_foreign,
)
from planecal.models.base import default_form
from planecal.solvers.classic import classic_model
from planecal.solvers.single import select_model

from conftest import confirm_equal


@pytest.mark.parametrize(
    "terms, model",
    [
        ((), "pinhole"),
        (("k1",), "opencv5"),
        (("k1", "k2", "p1", "p2", "k3"), "opencv5"),
        (("k4",), "opencv8"),
        (("k1", "s2"), "opencv12"),
        (("K1", "P2"), "photogrammetric"),
        (("k1p",), "radial_correction"),
    ],
)
def test_model_for_terms_picks_the_smallest_holding_model(terms, model):
    assert model_for_terms(terms) == model


def test_model_for_terms_errors_name_the_problem():
    with pytest.raises(InputError, match="unknown distortion term.*zz") as e:
        model_for_terms(("k1", "zz"))
    assert "opencv8: + k4, k5, k6" in e.value.hint
    with pytest.raises(InputError, match="no single model has all the terms k1, K1"):
        model_for_terms(("k1", "K1"))


def test_select_model_defaults_come_from_the_model():
    assert select_model(None) == ("opencv5", ("k1", "k2", "p1", "p2", "k3"))
    assert select_model(None, "photogrammetric") == ("photogrammetric", ("K1", "K2", "P1", "P2"))
    assert select_model(None, "radial_correction") == ("radial_correction", ("k1p",))
    assert select_model(None, "pinhole") == ("pinhole", ())
    assert select_model("none") == ("pinhole", ())
    assert select_model("k1,k2") == ("opencv5", ("k1", "k2"))
    assert select_model("k1p") == ("radial_correction", ("k1p",))
    assert select_model(("k1",), "opencv8") == ("opencv8", ("k1",))


def test_select_model_refuses_terms_of_another_model():
    with pytest.raises(InputError, match="model 'photogrammetric' has no term.*k1") as e:
        select_model("k1,k2", "photogrammetric")
    assert "K1, K2, P1, P2" in e.value.hint
    with pytest.raises(InputError, match="listed twice"):
        select_model("k1,k1")
    with pytest.raises(InputError, match="must name terms"):
        select_model([1, 2])


def test_classic_default_is_k1p_and_a_model_brings_its_own_terms():
    assert classic_model(None) == ("radial_correction", ("k1p",))
    assert classic_model(None, "opencv5") == ("opencv5", ("k1", "k2", "p1", "p2", "k3"))
    assert classic_model("k1,k2") == ("opencv5", ("k1", "k2"))


def test_every_model_declares_what_the_rest_of_planecal_asks():
    for name in available_models():
        m = get_model(name)
        assert m.kind in ("forward", "correction")
        assert m.family in ("perspective", "wide")
        assert set(m.default_terms) <= set(m.distortion_names)
        for f in m.foreign:
            assert set(f.params) <= set(m.param_names)
    assert "opencv5" in available_models("perspective")


def test_chain_links_models_that_share_term_meanings():
    c = chain("opencv8")
    assert {"pinhole", "opencv5", "opencv8", "opencv12", "photogrammetric", "radial_correction"} <= set(c)
    assert c[0] == "pinhole"  # smallest first


def test_express_in_chain_is_exact():
    """docs/conventions.md §5.9: exact re-writing inside a chain."""
    cam = Camera("opencv5", [500.0, 510.0, 320.0, 240.0, 0.5, -0.2, 0.05, 1e-3, -2e-3, 0.0], (640, 480))
    big = express_in(cam, "opencv12")
    X = np.random.default_rng(3).uniform([-0.4, -0.3, 1.0], [0.4, 0.3, 2.0], (50, 3))
    confirm_equal(big.project(X), cam.project(X), atol=1e-12, what="opencv12 == opencv5")
    back = express_in(big, "opencv5")
    confirm_equal(back.params, cam.params, atol=0, what="round trip")
    with pytest.raises(InputError, match="k3 .* cannot be expressed in model 'pinhole'"):
        express_in(Camera("opencv5", [500, 500, 320, 240, 0, 0, 0, 0, 0, 0.1], (640, 480)), "pinhole")
    pg = Camera("photogrammetric", [500, 500, 320, 240, 0, 1e-7, 0, 0, 0], (640, 480))
    with pytest.raises(InputError, match="K1"):
        express_in(pg, "opencv5")
    loose = express_in(pg, "opencv5", strict=False)
    confirm_equal(loose.params[:5], pg.params[:5], atol=0, what="intrinsics carried")
    assert not loose.params[5:].any()


def test_exact_form_prefers_the_own_model_then_the_smallest():
    cam8 = Camera("opencv8", [500, 500, 320, 240, 0, 0.1, 0.01, 0, 0, 0, 0, 0, 0], (640, 480))
    name, f, values = exact_form(cam8.model, cam8.params, "opencv")
    assert (name, f.name, len(values)) == ("opencv8", "opencv8", 12)
    assert exact_form(cam8.model, cam8.params, "colmap")[1].name == "FULL_OPENCV"  # its own model's form
    cam12 = express_in(cam8, "opencv12")  # no COLMAP form of its own: the smallest exact one
    name, f, values = exact_form(cam12.model, cam12.params, "colmap")
    assert (name, f.name) == ("opencv5", "OPENCV")
    confirm_equal(values, [500, 500, 320, 240, 0.1, 0.01, 0, 0], atol=0, what="COLMAP OPENCV values")
    k3 = Camera("opencv5", [500, 500, 320, 240, 0, 0.1, 0.01, 0, 0, 0.001], (640, 480))
    assert exact_form(k3.model, k3.params, "kalibr") is None  # radtan has no k3
    skewed = Camera("opencv5", [500, 500, 320, 240, 0.3, 0.1, 0, 0, 0, 0], (640, 480))
    assert exact_form(skewed.model, skewed.params, "kalibr") is None  # and no skew
    assert exact_form(skewed.model, skewed.params, "opencv", ignore=("skew",))[1].name == "opencv5"
    pin = Camera("pinhole", [500, 500, 320, 240, 0], (640, 480))
    assert exact_form(pin.model, pin.params, "colmap")[1].name == "PINHOLE"
    assert exact_form(pin.model, pin.params, "kalibr")[1].name == "pinhole-radtan"


def test_to_foreign_exact_and_refit():
    """docs/conventions.md §5.9: exact forms and re-fits with their RMS."""
    cam = Camera("opencv5", [500, 500, 320, 240, 0, -0.2, 0.05, 1e-3, -2e-3, 0.0], (640, 480))
    f = to_foreign(cam, "kalibr")
    assert f.exact and f.name == "pinhole-radtan" and f.fit_rms == 0.0
    assert f.value("k1") == -0.2 and f.value("p2") == -2e-3
    pg = Camera("photogrammetric", [500, 500, 320, 240, 0, 1e-7, 0, 0, 0], (640, 480))
    f = to_foreign(pg, "opencv")
    assert not f.exact and f.name == "opencv5" and 0 < f.fit_rms < 0.01
    grid = np.stack(np.meshgrid(np.linspace(0, 639, 9), np.linspace(0, 479, 7)), -1).reshape(-1, 2)
    rays, ok = pg.unproject(grid)
    assert ok.all()
    err = np.linalg.norm(f.camera.project(rays) - grid, axis=-1)
    assert err.max() <= f.fit_max * (1 + 1e-9) + 1e-9
    skewed = Camera("opencv5", [500, 500, 320, 240, 0.4, 0.1, 0, 0, 0, 0], (640, 480))
    f = to_foreign(skewed, "kalibr")
    assert not f.exact and f.camera.params[4] == 0.0 and f.fit_rms > 0  # K absorbs the skew


def test_to_foreign_refuses_a_tool_without_a_model_of_the_family():
    cam = Camera("pinhole", [500, 500, 320, 240, 0], (640, 480))
    assert default_form("opencv-fisheye", "perspective") is None
    with pytest.raises(InputError, match="opencv-fisheye has no model for a perspective camera"):
        to_foreign(cam, "opencv-fisheye")


def test_register_model_checks_the_declarations():
    class Bad(CameraModel):
        name = "test-bad"
        param_names = ("fx", "fy", "cx", "cy", "skew", "a")
        default_terms = ("b",)

        def project_t(self, params, XT, *, jacobians=False):
            raise NotImplementedError

        def unproject(self, params, pixels, **kw):
            raise NotImplementedError

    with pytest.raises(ValueError, match="unknown parameters"):
        register_model(Bad())

    class BadForm(Bad):
        name = "test-bad-form"
        default_terms = ()
        foreign = (ForeignModel("colmap", "X", ("fx", "zz")),)

    with pytest.raises(ValueError, match="unknown parameters"):
        register_model(BadForm())

    class BadExtends(Bad):
        name = "test-bad-extends"
        default_terms = ()
        extends = "opencv5"

    with pytest.raises(ValueError, match="cannot extend"):
        register_model(BadExtends())
    assert "test-bad" not in available_models()


def test_foreign_models_are_listed_smallest_first():
    forms = [f.name for _, f in foreign_models("mrcal")]
    assert forms[:3] == ["LENSMODEL_PINHOLE", "LENSMODEL_OPENCV4", "LENSMODEL_OPENCV5"]


def test_camera_dist_is_native_and_conversion_is_explicit():
    cam = Camera("opencv8", [500, 500, 320, 240, 0, 0.1, 0.01, 0, 0, 0.001, 0.02, 0, 0], (640, 480))
    assert cam.has_opencv_dist and len(cam.dist) == 8
    pin = Camera("pinhole", [500, 500, 320, 240, 0], (640, 480))
    confirm_equal(pin.dist, np.zeros(5), atol=0, what="pinhole dist")
    pg = Camera("photogrammetric", [500, 500, 320, 240, 0, 1e-7, 0, 0, 0], (640, 480))
    assert not pg.has_opencv_dist
    with pytest.warns(DeprecationWarning, match="to_foreign"):
        d = pg.dist
    confirm_equal(d, to_foreign(pg, "opencv").values[4:], atol=0, what="deprecated dist = explicit conversion")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert "dist" not in pg.to_dict()  # saving never converts


def test_available_models_refuses_an_unknown_family():
    """api #7: available_models("fish") returned [] as if the family were empty."""
    from planecal.models import available_models

    assert available_models("wide") and available_models("perspective")
    assert sorted(available_models("wide") + available_models("perspective")) == available_models()
    with pytest.raises(InputError, match="unknown model family 'fish'; the families are perspective, wide"):
        available_models("fish")
