"""mrcal .cameramodel: written, read back by planecal, and by mrcal itself where python3-mrcal is installed."""

from __future__ import annotations

import json
import shutil
import subprocess

import numpy as np
import pytest

from planecal import Camera, FileFormatError, InputError
from planecal.geometry import Pose
from planecal.geometry.rotation import R_from_rotvec
from planecal.io import load, load_camera
from planecal.io.mrcal import read_cameramodel, write_cameramodel

from conftest import confirm_equal

CAMS = [
    Camera("pinhole", [500.0, 501.0, 319.5, 239.5, 0.0], (640, 480)),
    Camera("opencv5", [800.0, 805.0, 320.5, 240.25, 0.0, -0.2, 0.05, 1e-3, -2e-3, 0.0], (640, 480)),  # OPENCV4
    Camera("opencv5", [800.0, 805.0, 320.5, 240.25, 0.0, -0.2, 0.05, 1e-3, -2e-3, 0.01], (640, 480)),
    Camera("opencv8", [700, 702, 330, 250, 0, 0.1, -0.02, 1e-3, 2e-3, 0.001, 0.05, 0.001, 1e-4], (640, 480)),
    Camera("opencv12", [700, 702, 330, 250, 0, 0.1, -0.02, 1e-3, 2e-3, 0.001, 0.05, 0.001, 1e-4, 1e-3, -1e-3, 2e-3,
                        1e-4], (640, 480)),
]
LENSMODELS = ["LENSMODEL_PINHOLE", "LENSMODEL_OPENCV4", "LENSMODEL_OPENCV5", "LENSMODEL_OPENCV8",
              "LENSMODEL_OPENCV12"]
POSE = Pose(R_from_rotvec([0.1, -0.2, 0.05]), [-100.0, 2.0, 3.0])
MRCAL_PYTHON = "/usr/bin/python3"


@pytest.mark.parametrize("cam, lensmodel", list(zip(CAMS, LENSMODELS)), ids=LENSMODELS)
def test_round_trip(tmp_path, cam, lensmodel):
    path = write_cameramodel(tmp_path / "c.cameramodel", cam, cam_from_ref=POSE, units="mm")
    assert f"'lensmodel':  '{lensmodel}'" in path.read_text()
    back, pose = read_cameramodel(path)
    assert back.image_size == cam.image_size
    confirm_equal(back.params, cam.params[: back.lens.n_params], atol=0, what="params")
    confirm_equal(back.project(np.array([0.3, -0.2, 1.0])), cam.project(np.array([0.3, -0.2, 1.0])), atol=1e-9,
                  what="projection")
    confirm_equal(pose.R, POSE.R, atol=1e-14, what="R")
    confirm_equal(pose.t, POSE.t, atol=0, what="t")
    assert isinstance(load(path), Camera) and load_camera(path).model == back.model


def _has_mrcal() -> bool:
    if shutil.which(MRCAL_PYTHON) is None:
        return False
    return subprocess.run([MRCAL_PYTHON, "-c", "import mrcal"], capture_output=True).returncode == 0


@pytest.mark.skipif(not _has_mrcal(), reason="python3-mrcal (Debian) is not installed")
@pytest.mark.parametrize("cam, lensmodel", list(zip(CAMS, LENSMODELS)), ids=LENSMODELS)
def test_mrcal_reads_it_and_projects_the_same(tmp_path, cam, lensmodel):
    path = write_cameramodel(tmp_path / "c.cameramodel", cam, cam_from_ref=POSE)
    X = np.random.default_rng(4).uniform([-1, -0.8, 2], [1, 0.8, 4], (20, 3))
    code = (
        "import json, sys, numpy as np, mrcal\n"
        f"m = mrcal.cameramodel({str(path)!r})\n"
        "lens, intr = m.intrinsics()\n"
        f"X = np.array({X.tolist()})\n"
        "print(json.dumps({'lens': lens, 'size': [int(x) for x in m.imagersize()], "
        "'rt': m.extrinsics_rt_fromref().tolist(), 'uv': mrcal.project(X, lens, intr).tolist()}))\n"
    )
    p = subprocess.run([MRCAL_PYTHON, "-c", code], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    got = json.loads(p.stdout)
    assert got["lens"] == lensmodel and tuple(got["size"]) == cam.image_size
    confirm_equal(got["rt"], np.r_[POSE.rotvec, POSE.t], atol=1e-12, what="rt_fromref")
    confirm_equal(got["uv"], cam.project(X), atol=1e-6, what="mrcal.project vs planecal")


def test_refusals(tmp_path):
    skewed = Camera("opencv5", [800.0, 805.0, 320.5, 240.25, 0.7, -0.2, 0.05, 1e-3, -2e-3, 0.01], (640, 480))
    with pytest.raises(InputError, match="mrcal has no exact form.*skew 0.7"):
        write_cameramodel(tmp_path / "s.cameramodel", skewed)
    assert not (tmp_path / "s.cameramodel").exists()
    bad = tmp_path / "bad.cameramodel"
    bad.write_text("{'lensmodel': 'LENSMODEL_SPLINED_STEREOGRAPHIC_order=3_Nx=16_Ny=12_fov_x_deg=100', "
                   "'intrinsics': [1, 2], 'imagersize': [640, 480]}")
    with pytest.raises(FileFormatError, match="is not one planecal reads") as e:
        read_cameramodel(bad)
    assert "LENSMODEL_OPENCV8" in e.value.hint
    bad.write_text("{'lensmodel': 'LENSMODEL_OPENCV4', 'intrinsics': [500, 500, 320, 240, 0.1], "
                   "'imagersize': [640, 480]}")
    with pytest.raises(FileFormatError, match="intrinsics: expected 8 numbers, got 5"):
        read_cameramodel(bad)


def test_the_header_names_the_model_in_words_that_fit_every_model(tmp_path):
    """The header read 'export of a opencv5 camera'."""
    from planecal.io.mrcal import write_cameramodel

    cam = Camera("opencv5", [600.0, 601.0, 320.0, 240.0, 0.0, -0.1, 0.01, 0.0, 0.0, 0.0], (640, 480))
    head = write_cameramodel(tmp_path / "c.cameramodel", cam).read_text().splitlines()[0]
    assert head.endswith("export of a camera of model opencv5") and " a opencv5" not in head
