"""planecal.io.export_formats: the formats a refusal's hint names are those that write the camera."""

from __future__ import annotations

import pytest

from planecal import Camera, InputError
from planecal.io.export_formats import formats_holding
from planecal.io.writers import export

#: ``planecal calibrate --model omni`` of OpenCV's fisheye set (left.xml corners): xi = 2.11, which
#: every format but Kalibr re-fits (kb4 1.25 px RMS) or cannot hold
FE_OMNI = Camera("omni", [1742.37635, 1747.50113, 616.941492, 377.955967, 0.0, 2.11240125, 0.0368412032, 0.555159613,
                          0.00375997018, 0.00259545979], (1280, 800))
#: ``--model eucm`` of the bundled left camera: an ordinary lens, which every format holds (opencv as opencv8)
L_EUCM = Camera("eucm", [533.98232288, 534.2836913, 342.02694252, 233.50988346, 0.0, 0.71316136, 0.82916307],
                (640, 480))
_OUT = {"mrcal": "m.cameramodel", "ros": "r.yaml", "colmap": "cameras.txt", "kalibr": "camchain.yaml",
        "opencv": "o.yml", "opencv-fisheye": "f.yml", "json": "k.json"}


def test_the_hint_names_only_formats_that_write_the_camera(tmp_path):
    """The 'no model for a wide camera' hint of the omni fisheye sent the user to opencv-fisheye, colmap
    and ros, each of which then refused it (re-fit 1.25 px RMS): formats_holding took any re-fit form
    without its RMS."""
    assert formats_holding(FE_OMNI) == {"kalibr": "omni-radtan"}
    for fmt in ("mrcal", "opencv"):
        with pytest.raises(InputError, match=f"{fmt} has no model for a wide camera like this 'omni'") as e:
            export(FE_OMNI, fmt, tmp_path / _OUT[fmt])
        assert e.value.hint == "export it with format kalibr (omni-radtan)"
    for fmt in ("opencv-fisheye", "colmap", "ros"):  # (the formats the hint named before)
        with pytest.raises(InputError, match=r"off by 1\.2\d* px RMS"):
            export(FE_OMNI, fmt, tmp_path / _OUT[fmt])
    # with a larger limit the re-fits are taken, and listed
    loose = formats_holding(FE_OMNI, max_refit_rms=2.0)
    assert {"opencv-fisheye", "colmap", "ros"} <= set(loose) and loose["ros"] is None
    for cam in (FE_OMNI, L_EUCM):
        for limit in (0.01, 2.0):
            for fmt in formats_holding(cam, max_refit_rms=limit):
                export(cam, fmt, tmp_path / f"{cam.model}{limit}_{_OUT[fmt]}", max_refit_rms=limit)  # writes it
    assert set(formats_holding(L_EUCM)) == {"opencv", "opencv-fisheye", "kalibr", "mrcal", "colmap", "ros"}


#: ``planecal calibrate`` of the bundled left*.jpg (README quick start): k3 0.185, which Kalibr's radtan lacks
L_CAM = Camera("opencv5", [533.58342838, 533.71366566, 342.17343439, 234.18021162, 0.0, -0.28091812, 0.02325443,
                           0.00111743, 0.00013067, 0.18469165], (640, 480))


def test_a_hint_never_offers_a_format_that_refuses_the_camera(tmp_path):
    """(Docs probe F6) the opencv-fisheye refusal of the quick start's camera offered 'format kalibr
    (re-fitted)', which then refused it (0.503 px); fixed by formats_holding's re-fit check: every format
    the hint names writes the camera."""
    with pytest.raises(InputError, match="opencv-fisheye has no model for a perspective camera") as e:
        export(L_CAM, "opencv-fisheye", tmp_path / "f.yml")
    assert e.value.hint == ("export it with format opencv (opencv5), or format mrcal (LENSMODEL_OPENCV5), "
                            "or format colmap (FULL_OPENCV), or format ros (plumb_bob)")
    with pytest.raises(InputError, match=r"kalibr has no exact form .* off by 0\.503 px RMS"):
        export(L_CAM, "kalibr", tmp_path / "camchain.yaml")
    for fmt in formats_holding(L_CAM):
        export(L_CAM, fmt, tmp_path / _OUT[fmt])


def test_the_hint_holds_every_camera_of_a_rig_at_the_users_limit(tmp_path):
    """The hint judged one camera of a rig at the default limit: a 3-camera rig with a fisheye camera
    refused by mrcal was sent to opencv-stereo (two cameras of one kind only) and ros (a pair), and a
    refusal under --max-refit-rms 2 named only the formats within 0.01 px."""
    import numpy as np

    from planecal.geometry import Pose
    from planecal.io import CameraRig

    kb4 = Camera("kb4", [300.0, 300.0, 320.0, 240.0, 0.0, 0.01, -0.002, 0.0, 0.0], (640, 480))
    o5 = Camera("opencv5", [600.0, 600.0, 320.0, 240.0, 0.0, -0.1, 0.01, 0.0, 0.0, 0.0], (640, 480))
    poses = {n: Pose(np.eye(3), [-100.0 * i, 0.0, 0.0]) for i, n in enumerate("abc")}
    rig = CameraRig({"a": o5, "b": kb4, "c": o5}, poses, "a", "mm")
    with pytest.raises(InputError, match="camera b: mrcal has no model for a wide camera like this 'kb4'") as e:
        export(rig, "mrcal", tmp_path / "models")
    assert e.value.hint == ("export it with format kalibr (pinhole-radtan, pinhole-equidistant), "
                            "or format colmap (OPENCV, OPENCV_FISHEYE)")
    export(rig, "kalibr", tmp_path / "camchain.yaml")
    export(rig, "colmap", tmp_path / "cameras.txt")
    pair = CameraRig({"a": o5, "b": kb4}, {"a": poses["a"], "b": poses["b"]}, "a", "mm")
    assert formats_holding([o5, kb4], rig=True) == {"kalibr": "pinhole-radtan, pinhole-equidistant",
                                                    "colmap": "OPENCV, OPENCV_FISHEYE",
                                                    "ros": "plumb_bob, equidistant"}  # (no opencv-stereo)
    export(pair, "ros", tmp_path / "ros")
    with pytest.raises(InputError) as e:
        export(FE_OMNI, "mrcal", tmp_path / "m.cameramodel", max_refit_rms=2.0)
    assert e.value.hint == ("export it with format opencv-fisheye (re-fitted), or format kalibr (omni-radtan), "
                            "or format colmap (re-fitted), or format ros (re-fitted)")
