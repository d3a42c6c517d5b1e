"""`planecal export` to every format, and foreign files as inputs, run as the real command."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from planecal.io import load_camera, load_rig

from .conftest import refused
from conftest import confirm_equal
from conftest import run_cli as run

FORMATS = {"opencv": "c.yml", "kalibr": "k.yaml", "mrcal": "c.cameramodel", "colmap": "cameras.txt",
           "ros": "c.yaml", "json": "c.json"}


@pytest.fixture(scope="module")
def camera_json(zhang_obs):
    cam = zhang_obs.parent / "camera_formats.json"
    code, _, err = run("calibrate", zhang_obs, "--distortion", "k1,k2", "-o", cam, "-q")
    assert code == 0, err
    return cam


@pytest.mark.parametrize("fmt", list(FORMATS))
def test_export_every_format_and_read_it_back(tmp_path, camera_json, fmt):
    out = tmp_path / FORMATS[fmt]
    code, stdout, err = run("export", camera_json, "--format", fmt, "-o", out)
    assert code == 0, err
    assert f"-> {out}" in stdout and "note:" not in err  # an opencv5 camera without skew is exact everywhere
    ref = json.loads(camera_json.read_text())["camera"]
    cam = load_camera(out)
    X = np.array([[0.2, -0.1, 1.0], [-0.3, 0.25, 1.0]])
    from planecal import Camera

    confirm_equal(cam.project(X), Camera.from_dict(ref).project(X), atol=1e-9, what=fmt)


def test_foreign_files_are_inputs(tmp_path, camera_json):
    yml = tmp_path / "c.yml"
    assert run("export", camera_json, "--format", "opencv", "-o", yml)[0] == 0
    chain = tmp_path / "camchain.yaml"
    code, _, err = run("export", yml, "--format", "kalibr", "-o", chain)
    assert code == 0, err
    code, _, err = run("export", f"{chain}:cam0", "--format", "mrcal", "-o", tmp_path / "c.cameramodel")
    assert code == 0, err
    confirm_equal(load_camera(tmp_path / "c.cameramodel").params, load_camera(yml).params, atol=1e-12,
                  what="OpenCV -> Kalibr -> mrcal")


def test_rig_exports_to_folders_and_stereo(tmp_path, measuring_rig):
    rig, names, _ = measuring_rig  # Ueshiba's synthetic cameras have a skew of about 1 px
    args = ("--cameras", ",".join(names), "--units", "mm", "-o", tmp_path / "ros")
    refused("export", rig, "--format", "ros", *args, needles=("skew", "--max-refit-rms"))
    assert not (tmp_path / "ros").exists()
    code, stdout, err = run("export", rig, "--format", "ros", *args, "--max-refit-rms", "0.5")
    assert code == 0 and err.count("note:") == 2, err
    for n in names:
        assert (tmp_path / "ros" / f"{n}.yaml").is_file() and f"{n}.yaml" in stdout
    code, _, err = run("export", rig, "--format", "mrcal", "-o", tmp_path / "mrcal", "--max-refit-rms", "0.5")
    assert code == 0, err
    assert sorted(p.name for p in (tmp_path / "mrcal").iterdir()) == sorted(f"{n}.cameramodel" for n in names)
    code, _, err = run("export", rig, "--format", "opencv-stereo", "-o", tmp_path / "s.xml", "--max-refit-rms", "0.5",
                       "--units", "mm")  # (the synthetic rig records no unit; the file states the unit of T)
    assert code == 0, err
    r = load_rig(tmp_path / "s.xml")
    assert r.camera_names == names and r.units == "mm"
    code, _, err = run("export", f"{rig}:{names[1]}", "--format", "opencv", "-o", tmp_path / "one.yml",
                       "--max-refit-rms", "0.5")
    assert code == 0, err


def _K(tmp_path, K):
    p = str(tmp_path / "k2.yml")
    fs = cv2.FileStorage(p, cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", 640)
    fs.write("image_height", 480)
    fs.write("camera_matrix", K)
    fs.write("distortion_coefficients", np.zeros((1, 5)))
    fs.release()
    return p


def test_bad_input(tmp_path, camera_json, zhang_obs):
    p = _K(tmp_path, np.eye(2))
    err = refused("export", p, "--format", "kalibr", "-o", tmp_path / "x.yaml",
                  needles=("camera_matrix is 2x2, expected a 3x3 camera matrix",))
    assert len(err.strip().splitlines()) <= 2  # error and hint lines only
    skewed = tmp_path / "skewed.json"
    assert run("calibrate", zhang_obs, "--distortion", "k1,k2", "--skew", "-o", skewed, "-q")[0] == 0
    refused("export", skewed, "--format", "mrcal", "-o", tmp_path / "x.cameramodel",
            needles=("skew", "--no-skew", "--max-refit-rms"))
    refused("export", camera_json, "--format", "opencv", "-o", tmp_path / "nope" / "c.yml", needles=("does not exist",))
    refused("export", camera_json, "--format", "opencv-stereo", "-o", tmp_path / "x.yml",
            needles=("needs a rig result",))
    refused("export", camera_json, "--format", "ros", "--max-refit-rms", "-1", "-o", tmp_path / "x.yml",
            needles=("--max-refit-rms",))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["k2.yml", "skewed.json"]


def test_a_rig_folder_export_creates_its_folder_and_refuses_a_file(tmp_path, measuring_rig):
    """The user guide's `-o models/` and `-o ros/` were refused ('ends with /: it names a folder') when
    the folder did not exist; a regular file as the folder asked for --force, then said it is no folder."""
    rig, names, _ = measuring_rig
    code, stdout, err = run("export", rig, "--format", "mrcal", "-o", f"{tmp_path / 'models'}/",
                            "--max-refit-rms", "0.5")
    assert code == 0, err
    assert sorted(p.name for p in (tmp_path / "models").iterdir()) == sorted(f"{n}.cameramodel" for n in names)
    refused("export", rig, "--format", "mrcal", "-o", f"{tmp_path / 'models'}/", "--max-refit-rms", "0.5",
            needles=("left.cameramodel exists" if "left" in names else "cameramodel exists", "--force"))
    (tmp_path / "afile").write_text("x")
    refused("export", rig, "--format", "mrcal", "-o", tmp_path / "afile", "--force", "--max-refit-rms", "0.5",
            needles=(f"-o {tmp_path / 'afile'} is a file, but --format mrcal of a rig writes a folder",))
    assert (tmp_path / "afile").read_text() == "x"
    refused("export", rig, "--format", "mrcal", "-o", f"{tmp_path / 'no' / 'models'}/", "--max-refit-rms", "0.5",
            needles=("does not exist",))


def test_a_single_camera_to_a_stereo_format_gets_a_hint_that_fits(tmp_path):
    from conftest import DATA

    cam = tmp_path / "cam.json"
    left = sorted(str(p) for p in (DATA / "opencv_stereo_chessboard").glob("left*.jpg"))[:5]
    code, _, err = run("calibrate", *left, "--target", "chessboard:9x6:30mm", "-o", cam, "-q")
    assert code == 0, err
    err = refused("export", cam, "--format", "opencv-stereo", "-o", tmp_path / "s.yml",
                  needles=("needs a rig result", "use --format opencv (or json) for one camera"))
    assert "export the whole rig" not in err


@pytest.mark.parametrize("first", ["kalibr", "colmap"])
def test_a_one_camera_export_exports_again_to_every_format(tmp_path, camera_json, first):
    """A one-camera camchain or cameras.txt is a camera (docs/file_formats.md), so planecal exports
    its own one-camera export to every one-camera format (it was a rig: 'is a rig', 'the rig has 1
    cameras', and mrcal made a folder)."""
    src = tmp_path / FORMATS[first]
    assert run("export", camera_json, "--format", first, "-o", src)[0] == 0
    ref = load_camera(camera_json)
    X = np.array([[0.2, -0.1, 1.0], [-0.3, 0.25, 1.0]])
    for fmt, name in FORMATS.items():
        out = tmp_path / f"again_{name}"
        code, stdout, err = run("export", src, "--format", fmt, "-o", out)
        assert code == 0, (fmt, err)
        assert out.is_file(), fmt  # one file, never a folder of one camera
        confirm_equal(load_camera(out).project(X), ref.project(X), atol=1e-6, what=fmt)
    named = {"kalibr": ":cam0", "colmap": ":1"}[first]  # the file's own name of its camera still picks it
    code, _, err = run("export", f"{src}{named}", "--format", "opencv", "-o", tmp_path / "named.yml")
    assert code == 0, err
