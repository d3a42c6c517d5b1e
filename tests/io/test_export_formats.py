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
