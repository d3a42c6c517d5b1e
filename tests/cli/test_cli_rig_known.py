"""`planecal calibrate-rig --intrinsics NAME=FILE` with other tools' files, and its bad input."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from planecal.io.readers import load_intrinsics
from planecal.sim.ring import ring_rig

from conftest import no_traceback
from conftest import run_cli as run


@pytest.fixture(scope="module")
def ring_files(tmp_path_factory):
    d = tmp_path_factory.mktemp("ring")
    rr = ring_rig(7, n_frames=60)
    rr.observations.save(d / "obs.json")
    for n, close in rr.closeup.items():
        fs = cv2.FileStorage(str(d / f"{n}.yml"), cv2.FILE_STORAGE_WRITE)  # as a user's script writes it
        fs.write("image_width", close.camera.image_size[0])
        fs.write("image_height", close.camera.image_size[1])
        fs.write("camera_matrix", close.K)
        fs.write("distortion_coefficients", close.dist.reshape(1, -1))
        fs.release()
    return d, rr


def test_opencv_yaml_written_by_filestorage_reads_back_exactly(ring_files):
    d, rr = ring_files
    for n, close in rr.closeup.items():
        k = load_intrinsics(d / f"{n}.yml")
        assert np.array_equal(k.camera.K, close.K) and np.array_equal(k.camera.dist[:5], close.dist[:5])
        assert k.camera.image_size == (1280, 720) and k.covariance is None


def test_calibrate_rig_with_intrinsics_files(ring_files, tmp_path):
    d, rr = ring_files
    close0 = rr.closeup["cam0"].save(tmp_path / "cam0.json")  # planecal's result: with covariance
    camchain = tmp_path / "camchain.yaml"
    code, _, err = run("export", d / "cam3.yml", "--format", "kalibr", "-o", camchain)
    assert code == 0, err
    out = tmp_path / "rig.json"
    code, stdout, err = run("calibrate-rig", d / "obs.json", "--intrinsics", f"cam0={close0}", "--intrinsics",
                            f"cam1={d / 'cam1.yml'}", "--intrinsics", f"cam2={d / 'cam2.yml'}",
                            "--intrinsics", f"cam3={camchain}:cam0", "--no-skew", "-o", out)
    assert code == 0, err
    res = json.loads(out.read_text())
    info = res["options"]["intrinsics"]
    assert all(info[n]["fixed"] for n in rr.scene.names) and info["cam0"]["covariance"]
    assert info["cam3"]["source"] == f"{camchain}:cam0"
    for n in ("cam1", "cam2"):  # kept exactly as read from the OpenCV file
        assert np.array_equal(np.array(res["cameras"][n]["K"]), rr.closeup[n].K)
    assert f"camera cam1: intrinsics given ({d / 'cam1.yml'}), kept fixed\n" in stdout  # the summary says so
    # (cam0's covariance is propagated into the poses'; the OpenCV files have none: said, with the flag)
    assert f"camera cam0: intrinsics given ({close0}), kept fixed, their covariance included in the poses'" in stdout
    (w,) = [w for w in stdout.splitlines() if "carry no covariance" in w]
    assert w.startswith("WARNING: the intrinsics given for camera(s) 'cam1'") and "'cam3'" in w and "'cam0'" not in w
    assert "(--refine-intrinsics)" in w and "refine_intrinsics" not in w
    code, stdout, err = run("calibrate-rig", d / "obs.json", "--intrinsics", f"cam0={close0}", "--intrinsics",
                       f"cam1={d / 'cam1.yml'}", "--refine-intrinsics", "--no-skew", "-o", tmp_path / "r2.json")
    assert code == 0, err
    info = json.loads((tmp_path / "r2.json").read_text())["options"]["intrinsics"]
    assert info["cam0"]["prior"] and not info["cam1"]["prior"] and not info["cam0"]["fixed"]
    assert "camera cam0: intrinsics given" in stdout and "with the file's covariance as a prior" in stdout


def _bad(args, tmp_path, match):
    out = tmp_path / "rig.json"
    code, _, err = run("calibrate-rig", *args, "-o", out)
    assert code == 2, err
    no_traceback(err)
    assert match in err, err
    assert len([ln for ln in err.strip().splitlines() if ln.startswith("error")]) == 1
    assert not out.exists()


def test_bad_intrinsics(ring_files, tmp_path):
    d, rr = ring_files
    small = tmp_path / "small.yml"
    fs = cv2.FileStorage(str(small), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", 640)
    fs.write("image_height", 480)
    fs.write("camera_matrix", np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]]))
    fs.write("distortion_coefficients", np.zeros((1, 5)))
    fs.release()
    _bad([d / "obs.json", "--intrinsics", f"cam0={small}"], tmp_path, "images of 640x480 px, but its observations")
    _bad([d / "obs.json", "--intrinsics", f"left={d / 'cam0.yml'}"], tmp_path, "'left' is not a camera of the rig")
    _bad([d / "obs.json", "--intrinsics", f"cam0={d / 'obs.json'}"], tmp_path, "holds no camera")
    _bad([d / "obs.json", "--intrinsics", "cam0"], tmp_path, "--intrinsics needs NAME=FILE")
    _bad([d / "obs.json", "--refine-intrinsics"], tmp_path, "--refine-intrinsics refines the cameras")
    _bad([d / "obs.json", "--intrinsics", f"cam0={d / 'cam0.yml'}", "--refine-intrinsics", "--refine", "poses"],
         tmp_path, "--refine-intrinsics has no effect with --method factorization --refine poses")
