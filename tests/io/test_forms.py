"""planecal.io.forms: the hint when a tool has no exact form of a camera."""

from __future__ import annotations

import numpy as np
import pytest

from planecal._errors import InputError
from planecal.io.forms import export_form
from planecal.models.camera import Camera


def test_a_wide_camera_refit_into_another_family_names_the_model_and_the_exact_formats():
    """An omni camera that ROS's equidistant model (planecal's kb4) re-fits too coarsely: the hint
    names the model to calibrate (the terms k1..k4 alone would select opencv8, not kb4) and the
    format that holds the omni camera exactly (Kalibr's omni-radtan)."""
    cam = Camera("omni", np.array([1200.0, 1202.0, 640.0, 400.0, 0.0, 1.2, -0.1, 0.02, 0.001, -0.001]), (1280, 800))
    with pytest.raises(InputError) as e:
        export_form(cam, "ros")
    assert "ros has no exact form of this omni camera" in str(e.value)
    assert 'model="kb4"' in e.value.hint and "k1,k2,k3,k4" not in e.value.hint
    assert "kalibr (omni-radtan)" in e.value.hint



def test_the_fix_of_a_refusal_is_a_calibration_whose_export_is_exact():
    """The fix names what the camera's calibration must leave out: a skewed opencv5 camera in COLMAP
    (FULL_OPENCV is planecal's opencv8) was told 'calibrate with --model opencv8', whose export is
    refused too (the skew was the cause: the model fix replaced the skew fix); an opencv8 camera in
    Kalibr was told 'model="opencv5"' alone (its skew was left). A model change is advised only when
    the camera's own model cannot be exact, and across families it says what it costs."""
    cases = [
        (_skewed(0.5), "colmap", "calibrate with skew=False (the skew fixed at 0) so that the export is exact"),
        (Camera("opencv8", [700.0, 702.0, 330.0, 250.0, 0.5, 0.1, -0.02, 1e-3, 2e-3, 1e-3, 0.05, 1e-3, 1e-4],
                (640, 480)), "kalibr",
         "calibrate with skew=False (the skew fixed at 0) and distortion=k1,k2,p1,p2 (the terms kalibr pinhole-radtan "
         "holds) so that the export is exact"),
        (Camera("omni", [1200.0, 1202.0, 640.0, 400.0, 0.3, 1.2, -0.1, 0.02, 1e-3, -1e-3], (1280, 800)), "ros",
         'calibrate with skew=False (the skew fixed at 0) and model="kb4" (ros equidistant is planecal\'s kb4) so '
         "that the export is exact"),
        (Camera("omni", [1200.0, 1202.0, 640.0, 400.0, 0.0, 1.2, -0.1, 0.02, 1e-3, -1e-3], (1280, 800)), "opencv",
         'calibrate with model="opencv12" (opencv opencv12 is planecal\'s opencv12, a perspective model: it fits this '
         "wide lens about as the re-fit does) so that the export is exact; or export to a format that holds this omni "
         "camera exactly: kalibr (omni-radtan)"),
    ]
    for cam, tool, fix in cases:
        with pytest.raises(InputError) as e:
            export_form(cam, tool)
        assert e.value.hint.startswith(fix + ", or accept the re-fit with max_refit_rms="), (cam.model, tool)
    # following the fix makes the export exact
    cam = _skewed(0.5)
    assert export_form(Camera("opencv5", np.r_[cam.params[:4], 0.0, cam.params[5:]], (640, 480)), "colmap").exact


def _skewed(skew: float) -> Camera:
    return Camera("opencv5", np.array([600.0, 602.0, 320.0, 240.0, skew, -0.2, 0.05, 1e-3, -1e-3, 0.01]), (640, 480))


@pytest.mark.parametrize("fmt", ["opencv-stereo", "kalibr", "colmap", "mrcal"])
def test_a_rig_export_refusal_covers_every_camera(tmp_path, fmt):
    """The hint's max_refit_rms covered only the first camera: following it refused the second. All
    cameras are converted first; one refusal names each, and its value exports the rig."""
    import re

    from planecal.geometry import Pose
    from planecal.io import CameraRig
    from planecal.io.writers import export

    rig = CameraRig({"left": _skewed(0.15), "right": _skewed(-0.6)},
                    {"left": Pose.identity(), "right": Pose(np.eye(3), np.array([-100.0, 0.0, 0.0]))}, "left", "mm")
    out = tmp_path / ("m" if fmt == "mrcal" else "x.txt")
    with pytest.raises(InputError) as e:
        export(rig, fmt, out)
    assert "camera left:" in str(e.value) and "camera right:" in str(e.value)
    rms = [float(v) for v in re.findall(r"off by ([0-9.e-]+) px RMS", str(e.value))]
    value = float(re.search(r"max_refit_rms=([0-9.e-]+)", e.value.hint).group(1))
    assert len(rms) == 2 and rms[0] < rms[1] <= value and "cameras left, right" in e.value.hint
    assert not out.exists()
    notes: list[str] = []
    written = export(rig, fmt, out, max_refit_rms=value, notes=notes)
    assert all(p.is_file() for p in written)
    assert [n.split(":")[0] for n in notes] == ["camera left", "camera right"]


def test_a_camera_seeing_90_degrees_is_refused_by_every_format_that_projects_through_the_pinhole(tmp_path):
    """cv2.fisheye (theta = atan r), COLMAP's OPENCV_FISHEYE and Kalibr's pinhole-equidistant divide
    by z: the 17 % of a 190-degree image beyond 90 degrees were written without a word and read as
    other rays (ROS already refused). Every such format refuses, naming the share; the hints name
    only formats that hold the camera; Kalibr's ds-none holds a ds camera beyond 90 degrees."""
    import re

    from planecal.io.export_formats import share_beyond_90
    from planecal.io.writers import export

    kb4 = Camera("kb4", np.array([350.0, 352.0, 640.0, 400.0, 0.0, -0.02, 0.004, -0.001, 2e-4]), (1280, 800))
    uu, vv = np.meshgrid(np.arange(1280.0), np.arange(800.0))  # every pixel
    rays, _ = kb4.backproject(np.stack([uu.ravel(), vv.ravel()], -1))
    truth = float(np.mean(rays[:, 2] <= 0.0))
    assert 0.2 < truth < 0.35 and abs(share_beyond_90(kb4) - truth) < 0.01
    for fmt, name in (("opencv-fisheye", "fisheye"), ("colmap", "OPENCV_FISHEYE"), ("kalibr", "pinhole-equidistant")):
        with pytest.raises(InputError, match=f"{fmt} cannot hold this kb4 camera: ") as e:
            export(kb4, fmt, tmp_path / "x.txt")
        share = float(re.search(r"([0-9.]+) % of its image sees 90 degrees", e.value.message).group(1)) / 100
        assert abs(share - truth) < 0.01 and name in e.value.message
        assert e.value.hint.startswith("export it with format json") and 'model="ds"' in e.value.hint
    with pytest.raises(InputError, match="opencv has no model for a wide camera") as e:
        export(kb4, "opencv", tmp_path / "x.txt")
    assert "ros" not in e.value.hint and "opencv-fisheye" not in e.value.hint  # (they refuse it too)
    assert list(tmp_path.iterdir()) == []
    inside = Camera("kb4", np.array([560.0, 562.0, 640.0, 400.0, 0.0, -0.02, 0.004, -0.001, 2e-4]), (1280, 800))
    with pytest.raises(InputError) as e:
        export(inside, "opencv", tmp_path / "x.txt")
    assert e.value.hint == ("export it with format opencv-fisheye (fisheye), or format kalibr (pinhole-equidistant), "
                            "or format colmap (OPENCV_FISHEYE), or format ros (equidistant)")
    for fmt in ("opencv-fisheye", "colmap", "kalibr", "ros"):
        assert export(inside, fmt, tmp_path / f"in_{fmt}.txt")[0].is_file()
    ds = Camera("ds", [300.0, 301.0, 640.0, 400.0, 0.0, -0.2, 0.6], (1280, 800))
    with pytest.raises(InputError, match="opencv-fisheye cannot hold this ds camera") as e:
        export(ds, "opencv-fisheye", tmp_path / "ds.yml")
    assert e.value.hint == "export it with format kalibr (ds-none)"
    assert export(ds, "kalibr", tmp_path / "ds.yaml")[0].is_file()


def test_every_importer_reads_its_cameras_through_one_step():
    """camera_from_form gives the file's camera in the smallest model that holds its numbers, or in the
    model the file names where it is the same camera: the readers (OpenCV, Kalibr, COLMAP, mrcal, ROS)
    each called smallest_model after it, each in its own way."""
    from planecal.io.forms import camera_from_form
    from planecal.models.base import form_by_name

    model, form = form_by_name("colmap", "FULL_OPENCV")
    zeros = [500.0, 501.0, 320.0, 240.0] + [0.0] * 8
    assert camera_from_form(model, form, zeros, (640, 480)).model == "pinhole"
    assert camera_from_form(model, form, zeros, (640, 480), prefer="opencv5").model == "opencv5"
    k3 = zeros[:8] + [0.01] + [0.0] * 3
    assert camera_from_form(model, form, k3, (640, 480)).model == "opencv5"
    assert camera_from_form(model, form, k3, (640, 480), prefer="pinhole").model == "opencv5"  # (not that camera)
    model, form = form_by_name("ros", "equidistant")
    assert camera_from_form(model, form, [300.0, 300.0, 320.0, 240.0, 0.0, 0.0, 0.0, 0.0], (640, 480)).model == "kb4"


def test_the_refit_limit_is_one_number_in_its_three_places():
    """The export's default re-fit limit, the limit the refusal hints apply and the fit that stops the search
    for richer forms: three modules that cannot import each other (layers, start-up), one number (a hint that
    named a format its export then refused came from such a mismatch)."""
    from planecal.io import export_formats, forms
    from planecal.models import convert

    assert forms.MAX_REFIT_RMS == export_formats._MAX_REFIT_RMS == convert.GOOD_FIT_PX
