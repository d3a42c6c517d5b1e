"""Kalibr camchain: written, read back by planecal and by PyYAML (the structure Kalibr reads); refusals."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from planecal import Camera, FileFormatError, InputError
from planecal.geometry import Pose
from planecal.geometry.rotation import R_from_rotvec
from planecal.io import CameraRig, load, load_camera
from planecal.io.kalibr import read_kalibr, write_kalibr
from planecal.models import foreign_models, get_model

from conftest import confirm_equal


def _rig(rng):
    cams, poses = {}, {}
    for i, n in enumerate(("a", "b", "c")):
        cams[n] = Camera("opencv5", [600 + 10 * i, 602 + 10 * i, 320 + i, 240 - i, 0.0, -0.1 * (i + 1), 0.01,
                                     1e-3, -1e-3, 0.0], (640, 480))
        poses[n] = Pose.identity() if i == 0 else Pose(R_from_rotvec(rng.normal(0, 0.05, 3)), rng.normal(0, 100, 3))
    return CameraRig(cams, poses, "a", "mm", "test rig")


def test_round_trip_three_cameras_in_metres(tmp_path, rng):
    rig = _rig(rng)
    path = write_kalibr(tmp_path / "camchain.yaml", rig)
    y = yaml.safe_load(path.read_text())  # the structure Kalibr's parser reads
    assert list(y) == ["cam0", "cam1", "cam2"]
    assert y["cam0"]["camera_model"] == "pinhole" and y["cam0"]["distortion_model"] == "radtan"
    T = np.asarray(y["cam2"]["T_cn_cnm1"])
    expect = rig.relative_pose("c", "b").matrix()
    expect[:3, 3] *= 1e-3
    confirm_equal(T, expect, atol=1e-15, what="T_cn_cnm1 in metres")
    back = read_kalibr(path)
    assert back.camera_names == ["cam0", "cam1", "cam2"] and back.units == "m"
    for k, n in zip(back.camera_names, rig.camera_names):
        confirm_equal(back.camera(k).params, rig.camera(n).params, atol=0, what=k)
        confirm_equal(back.pose(k).t, rig.pose(n).t * 1e-3, atol=1e-12, what=f"{k} t")
        confirm_equal(back.pose(k).R, rig.pose(n).R, atol=1e-12, what=f"{k} R")
    assert isinstance(load(path), CameraRig)
    confirm_equal(load_camera(f"{path}:cam1").params, rig.camera("b").params, atol=0, what="camchain.yaml:cam1")


def test_every_kalibr_form_of_the_registry_round_trips(tmp_path):
    """Models other helpers register (kb4 as pinhole-equidistant, ...) appear here without a change."""
    for model, form in foreign_models("kalibr"):
        m = get_model(model)
        p = m.default_params(500.0, 501.0, 320.0, 240.0)
        for j, n in enumerate(form.params):
            if n not in ("fx", "fy", "cx", "cy"):
                v = 1e-3 * (j + 1) * (-1) ** j
                lo, hi = m.param_ranges.get(n, (-np.inf, np.inf))
                p[m.index(n)] = v if lo <= v <= hi else -v  # (the ds's alpha >= 0: a camera only in its range)
        cam = Camera(model, p, (640, 480))
        path = write_kalibr(tmp_path / f"{form.name}.yaml", cam)
        back = read_kalibr(path).camera("cam0")
        assert back.model == model, form.name
        confirm_equal(back.params, cam.params, atol=0, what=form.name)


def test_refusals(tmp_path, rng):
    rig = _rig(rng)
    with pytest.raises(InputError, match="Kalibr needs translations in metres"):
        write_kalibr(tmp_path / "x.yaml", CameraRig(rig.cameras, rig.cam_from_ref, "a", None))
    k3 = Camera("opencv5", [600, 600, 320, 240, 0, -0.1, 0.01, 0, 0, 0.05], (640, 480))
    with pytest.raises(InputError, match="cannot hold k3 0.05") as e:
        write_kalibr(tmp_path / "x.yaml", k3)
    assert "distortion=k1,k2,p1,p2" in e.value.hint
    assert not (tmp_path / "x.yaml").exists()
    bad = tmp_path / "bad.yaml"
    bad.write_text("cam0:\n  camera_model: omni\n  intrinsics: [1, 500, 500, 320, 240]\n  distortion_model: fov\n"
                   "  distortion_coeffs: [0.1]\n  resolution: [640, 480]\n")
    with pytest.raises(FileFormatError, match="kalibr model 'omni-fov' is not one planecal reads") as e:
        read_kalibr(bad)
    assert "pinhole-radtan" in e.value.hint
    bad.write_text("cam0:\n  camera_model: pinhole\n  intrinsics: [500, 500, 320]\n  distortion_model: radtan\n"
                   "  distortion_coeffs: [0, 0, 0, 0]\n  resolution: [640, 480]\n")
    with pytest.raises(FileFormatError, match="intrinsics: expected 4 numbers, got 3"):
        read_kalibr(bad)
    bad.write_text("cam1:\n  camera_model: pinhole\n")
    with pytest.raises(FileFormatError, match="without gaps"):
        read_kalibr(bad)


def _chain(tmp_path, name: str, camera_model: str, intrinsics, distortion_model: str, coeffs) -> str:
    path = tmp_path / name
    path.write_text(f"cam0:\n  camera_model: {camera_model}\n  intrinsics: {[float(v) for v in intrinsics]}\n"
                    f"  distortion_model: {distortion_model}\n  distortion_coeffs: {[float(v) for v in coeffs]}\n"
                    "  resolution: [1280, 800]\n  rostopic: /cam0/image_raw\n")
    return path


def test_fisheye_camchains_use_kalibrs_own_names(tmp_path):
    """Kalibr's camchain reader (kalibr_common/ConfigReader.py, CameraParameters.checkDistortion) takes
    radtan, equidistant, fov and none: planecal wrote 'equi' (refused by Kalibr) and refused Kalibr's
    'equidistant'; 'pinhole'/'omni' with 'none' were refused although planecal holds them exactly."""
    kb4 = Camera("kb4", [560.0, 561.0, 640.0, 400.0, 0.0, 0.02, -0.005, 1e-3, -1e-4], (1280, 800))
    path = write_kalibr(tmp_path / "fish.yaml", kb4)
    y = yaml.safe_load(path.read_text())
    assert (y["cam0"]["camera_model"], y["cam0"]["distortion_model"]) == ("pinhole", "equidistant")
    for dist in ("equidistant", "equi"):  # Kalibr's file, and one planecal wrote before
        got = load_camera(_chain(tmp_path, f"{dist}.yaml", "pinhole", kb4.params[:4], dist, kb4.params[5:]))
        assert got.model == "kb4", dist
        confirm_equal(got.params, kb4.params, atol=0, what=dist)
    pin = load_camera(_chain(tmp_path, "pn.yaml", "pinhole", [500.0, 501.0, 320.0, 240.0], "none", []))
    assert pin.model == "pinhole"
    confirm_equal(pin.params, [500.0, 501.0, 320.0, 240.0, 0.0], atol=0, what="pinhole-none")
    omni = load_camera(_chain(tmp_path, "on.yaml", "omni", [0.8, 700.0, 701.0, 640.0, 400.0], "none", []))
    assert omni.model == "omni"
    confirm_equal(omni.params, Camera("omni", [700.0, 701.0, 640.0, 400.0, 0.0, 0.8, 0, 0, 0, 0],
                                      (1280, 800)).params, atol=0, what="omni-none")
    with pytest.raises(FileFormatError, match="distortion_coeffs: expected 0 numbers, got 1"):
        load_camera(_chain(tmp_path, "bad.yaml", "pinhole", [500.0, 501.0, 320.0, 240.0], "none", [0.1]))
    with pytest.raises(FileFormatError, match="'pinhole-fov' is not one planecal reads") as e:
        load_camera(_chain(tmp_path, "fov.yaml", "pinhole", [500.0, 501.0, 320.0, 240.0], "fov", [0.9]))
    assert "pinhole-equidistant" in e.value.hint and "omni-none" in e.value.hint
