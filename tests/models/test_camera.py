"""planecal.models.camera.Camera validates what a camera is: one rule for every file and call."""

from __future__ import annotations

import numpy as np
import pytest

from planecal._errors import FileFormatError, InputError
from planecal.io.results import load
from planecal.models import get_model
from planecal.models.camera import Camera

GOOD = [800.0, 805.0, 320.0, 240.0, 0.0]


@pytest.mark.parametrize("i, value, needle", [
    (0, np.nan, "fx"), (0, 0.0, "fx"), (0, -800.0, "fx"), (1, 0.0, "fy"), (1, np.inf, "fy"),
    (2, np.nan, "cx"), (4, np.inf, "skew"),
])
def test_bad_intrinsics_are_refused(i, value, needle):
    p = list(GOOD)
    p[i] = value
    with pytest.raises(InputError, match=needle):
        Camera("pinhole", p, (640, 480))


@pytest.mark.parametrize("size", [(0, 0), (-640, 480), (640, 0), (640.5, 480)])
def test_bad_image_sizes_are_refused(size):
    with pytest.raises(InputError, match="image size"):
        Camera("pinhole", GOOD, size)


def test_a_bad_camera_file_is_a_file_format_error(tmp_path):
    import json

    from planecal.io.opencv import INTRINSICS_FORMAT

    f = tmp_path / "c.json"
    f.write_text(json.dumps({"format": INTRINSICS_FORMAT, "version": 1, "model": "pinhole",
                             "params": [800, -1, 320, 240, 0], "image_size": [640, 480]}))
    with pytest.raises(FileFormatError, match="fy"):
        load(f)


def test_good_camera():
    cam = Camera("pinhole", GOOD, (640, 480))
    assert cam.image_size == (640, 480) and cam.params[0] == 800.0


def test_line_of_sight_protocol_is_what_the_measuring_cameras_offer():
    from planecal.geometry import Pose
    from planecal.models import Camera, LineOfSight, PosedCamera

    cam = PosedCamera(Camera("pinhole", np.array([500.0, 500.0, 320.0, 240.0, 0.0]), (640, 480)),
                      Pose(np.eye(3), np.array([0.0, 0.0, 5.0])))
    assert isinstance(cam, LineOfSight)
    o, d, ok = cam.rays(np.array([[320.0, 240.0]]))
    np.testing.assert_allclose(o, [[0.0, 0.0, -5.0]])
    np.testing.assert_allclose(d, [[0.0, 0.0, 1.0]])
    assert ok.all() and not isinstance(cam.camera, LineOfSight)  # a camera without a pose has no world rays


@pytest.mark.parametrize("model, params, needle", [
    ("ds", [300, 300, 640, 480, 0, 1.5, 0.6], r"'ds': xi = 1.5 is outside its range \[-1, 1\]"),
    ("ds", [300, 300, 640, 480, 0, -1.01, 0.6], r"'ds': xi = -1.01 is outside its range \[-1, 1\]"),
    ("ds", [300, 300, 640, 480, 0, 0.2, 1.2], r"'ds': alpha = 1.2 is outside its range \[0, 1\]"),
    ("ds", [300, 300, 640, 480, 0, 0.2, -0.1], r"'ds': alpha = -0.1 is outside its range \[0, 1\]"),
    ("eucm", [300, 300, 640, 480, 0, 1.5, 1.0], r"'eucm': alpha = 1.5 is outside its range \[0, 1\]"),
    ("eucm", [300, 300, 640, 480, 0, 0.5, -1.0], r"'eucm': beta = -1 is outside its range \[0, inf\]"),
    ("omni", [300, 300, 640, 480, 0, -0.5, 0, 0, 0, 0], r"'omni': xi = -0.5 is outside its range \[0, inf\]"),
])
def test_a_wide_model_parameter_outside_its_range_is_refused(model, params, needle):
    """Outside these ranges every projection of the model is NaN (docs/methods/wide_angle.md)."""
    with pytest.raises(InputError, match=needle) as info:
        Camera(model, params, (1280, 960))
    assert "[" in info.value.hint
    from planecal.sim.scene import wide_camera

    m = get_model(model)
    typical = wide_camera(model, 150.0).params
    for name, (lo, hi) in m.param_ranges.items():  # the ends of each range are cameras
        for end in (lo, hi):
            if np.isfinite(end):
                p = typical.copy()
                p[m.index(name)] = end
                Camera(model, p, (1280, 960))


@pytest.mark.parametrize("i, value", [(0, 1e300), (1, 1e12), (2, -1e13), (4, 5e15), (5, 1e300)])
def test_implausible_parameters_are_refused(i, value):
    p = list(GOOD) + [0.1]
    p[i] = value
    with pytest.raises(InputError, match="is not a plausible value"):
        Camera("radial_correction", p, (640, 480))
    p[i] = 9.9e11 if value > 0 else -9.9e11  # (a bound of plausibility, not of physics: far above any camera)
    if i >= 2:
        Camera("radial_correction", p, (640, 480))


def test_an_image_size_as_text_is_named_not_spelled_out():
    with pytest.raises(InputError, match=r"got '640x480'$"):
        Camera("pinhole", GOOD, "640x480")


@pytest.mark.parametrize("edit, needle", [
    (lambda d: d.update(image_size="640x480"),
     "camera image_size must be a list of two positive integers [width, height], got '640x480'"),
    (lambda d: d.update(image_size=[640]), "camera image_size must be a list of two positive integers"),
    (lambda d: d.update(params=[800, 800, 320]), "camera params must be a list of 5 numbers (fx, fy, cx, cy, skew) "
                                                 "for model 'pinhole', got 3 entries"),
    (lambda d: d.update(params={"fx": 800}), "camera params must be a list of 5 numbers"),
    (lambda d: d.update(params=[800, 800, 320, 240, True]), "camera params must be a list of 5 numbers"),
    (lambda d: d.update(model=5), "camera model must be a model name (a text), got 5"),
    (lambda d: d.update(model="fisheye9"), "unknown camera model 'fisheye9'"),
    (lambda d: d.update(model="ds", params=[300, 300, 320, 240, 0, 2.0, 0.5]), "xi = 2 is outside its range"),
])
def test_camera_files_name_the_field_and_the_file(tmp_path, edit, needle):
    import json

    from planecal.io.opencv import INTRINSICS_FORMAT

    d = {"format": INTRINSICS_FORMAT, "version": 1, "model": "pinhole", "params": GOOD, "image_size": [640, 480]}
    edit(d)
    f = tmp_path / "c.json"
    f.write_text(json.dumps(d))
    with pytest.raises(FileFormatError) as info:
        load(f)
    assert info.value.message.startswith(f"{f}: ") and needle in info.value.message, info.value.message
    with pytest.raises(FileFormatError):
        Camera.from_dict([d])


@pytest.mark.parametrize("model", ["kb4", "ds", "eucm", "omni"])
def test_dist_of_a_wide_camera_does_not_exist_and_hasattr_says_so(model):
    """(was: an InputError after a DeprecationWarning, also from hasattr, which only catches
    AttributeError; the docstring promised an answer)"""
    import warnings

    from planecal.models.camera import NoOpenCVDistortion
    from planecal.sim.scene import wide_camera

    cam = wide_camera(model, 150.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no DeprecationWarning either
        assert not hasattr(cam, "dist") and getattr(cam, "dist", None) is None
        with pytest.raises(InputError) as e:
            cam.dist  # noqa: B018
    assert isinstance(e.value, AttributeError) and isinstance(e.value, NoOpenCVDistortion)
    assert f"a {model!r} camera has no dist" in e.value.message and "params[5:]" in e.value.message
    assert "to_foreign(camera, 'opencv-fisheye')" in e.value.hint


def test_dist_of_a_perspective_model_without_opencv_terms_is_still_a_refit():
    cam = Camera("photogrammetric", [500.0, 500.0, 320.0, 240.0, 0.0, -1e-7, 0.0, 0.0, 0.0], (640, 480))
    with pytest.warns(DeprecationWarning):
        d = cam.dist
    assert len(d) >= 5 and np.isfinite(d).all()


# ------------------------------------------------------------------ third round of probes (api #1, #5, #6, #7)
def _default_camera(name: str) -> Camera:
    m = get_model(name)
    return Camera(name, m.default_params(800.0, 805.0, 640.0, 480.0), (1280, 960))


@pytest.mark.parametrize("name", sorted(__import__("planecal").available_models()))
def test_unproject_refuses_pixels_of_another_shape(name):
    """api #1: a transposed (2, N) array gave 2 valid rays (the perspective models) or a bare
    numpy error (photogrammetric, the wide models); (N, 3) dropped a column. Every model refuses
    them as project refuses points that are not (..., 3)."""
    from planecal.geometry import Pose
    from planecal.models.camera import PosedCamera

    cam = _default_camera(name)
    pix = np.array([[100.0, 200.0], [300.0, 400.0], [500.0, 600.0], [700.0, 800.0]])
    rays, ok = cam.unproject(pix)
    assert rays.shape == (4, 3) and ok.shape == (4,)
    for bad, shape in ((pix.T, r"\(2, 4\)"), (np.c_[pix, pix[:, :1]], r"\(4, 3\)"), (np.arange(5.0), r"\(5,\)"),
                       (np.float64(3.0), r"\(\)")):
        for f in (cam.unproject, cam.backproject, PosedCamera(cam, Pose.identity()).rays,
                  lambda p: cam.lens.unproject(cam.params, p)):
            with pytest.raises(InputError, match=rf"pixels must have shape \(\.\.\., 2\), got {shape}"):
                f(bad)
    for bad, needle in ((None, "got None"), ("abc", "strings"), (pix + 0j, "complex"), (pix > 0, "booleans")):
        with pytest.raises(InputError, match=f"pixels: .*{needle}"):
            cam.unproject(bad)


def test_camera_equality_is_by_value():
    """api #5: == raised numpy's ambiguous-truth ValueError (so did in, list.index and !=)."""
    import copy

    from planecal.geometry import Pose
    from planecal.models.camera import PosedCamera

    a = Camera("pinhole", [900, 905, 640.3, 479.1, 0], (1280, 960))
    b = Camera("pinhole", np.array([900, 905, 640.3, 479.1, 0.0]), (1280, 960))
    assert a == b and not a != b and copy.deepcopy(a) == a
    assert a in [Camera("pinhole", [901, 905, 640.3, 479.1, 0], (1280, 960)), b]
    assert [Camera("pinhole", [901, 905, 640.3, 479.1, 0], (1280, 960)), b].index(a) == 1
    assert a != Camera("pinhole", [900, 905, 640.3, 479.1, 0], (1280, 961))
    assert a != Camera("opencv5", [900, 905, 640.3, 479.1, 0, 0, 0, 0, 0, 0], (1280, 960))
    assert a != "pinhole" and a != None  # noqa: E711 (not an error either)
    with pytest.raises(TypeError):  # a camera is mutable: not hashable
        hash(a)
    assert PosedCamera(a, Pose.identity()) == PosedCamera(b, Pose.identity())


@pytest.mark.parametrize("params, needle", [
    ("abc", "strings"), ([True, True, 0, 0, 0], "True"), (np.array([900 + 1j, 900, 0, 0, 0]), "complex"),
    (None, "None"), ([900, 900, 0, 0], r"shape \(4,\)"),
])
def test_camera_params_must_be_real_numbers(params, needle):
    """api #6/#7: "abc" raised numpy's ValueError; True became fx = 1 and complex values lost their
    imaginary part without a word."""
    with pytest.raises(InputError, match=needle):
        Camera("pinhole", params, (1280, 960))


def test_project_refuses_points_and_flags_that_are_not_what_it_takes():
    """api #6/#7: project(None) raised IndexError, complex points were cut to their real part
    (a ComplexWarning only), booleans became 0/1 and jacobians="no" returned the Jacobians."""
    cam = Camera("pinhole", [900, 905, 640.3, 479.1, 0], (1280, 960))
    X = np.array([[0.1, 0.0, 1.0]])
    for bad, needle in ((None, "got None"), ("abc", "strings"), (X + 5j, "complex"), (X > 0, "booleans"),
                        (X.T, r"shape \(\.\.\., 3\), got \(3, 1\)")):
        with pytest.raises(InputError, match=f"points.*{needle}"):
            cam.project(bad)
        with pytest.raises(InputError, match=f"points.*{needle}"):
            cam.lens.valid(cam.params, bad)
    for flag in ("no", 1, None):
        with pytest.raises(InputError, match="jacobians must be True or False"):
            cam.project(X, jacobians=flag)
    assert len(cam.project(X, jacobians=np.bool_(True))) == 3
