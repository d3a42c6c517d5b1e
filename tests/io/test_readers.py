"""load_camera / load_rig / planecal.load: one entry for every camera file, PATH:NAME for one camera of a rig."""

from __future__ import annotations

import numpy as np
import pytest

import planecal
from planecal import Camera, FileFormatError, InputError
from planecal.geometry import Pose
from planecal.io import CameraRig, export, load, load_camera, load_rig
from planecal.io.readers import split_spec
from planecal.io.results import sniff

from conftest import confirm_equal

CAM = Camera("opencv5", [800.0, 805.0, 320.5, 240.25, 0.0, -0.2, 0.05, 1e-3, -2e-3, 0.0], (640, 480))
RIG = CameraRig({"left": CAM, "right": CAM}, {"left": Pose.identity(), "right": Pose(np.eye(3), [-100.0, 0, 0])},
                "left", "mm")


@pytest.mark.parametrize("fmt, name, kind", [
    ("opencv", "c.yml", "opencv"), ("opencv", "c.xml", "opencv"), ("mrcal", "c.cameramodel", "mrcal"),
    ("ros", "c.yaml", "ros"), ("kalibr", "k.yaml", "kalibr"), ("colmap", "cameras.txt", "colmap"),
    ("json", "c.json", "planecal"),
])
def test_every_camera_format_loads_as_a_camera(tmp_path, fmt, name, kind):
    path = export(CAM, fmt, tmp_path / name)[0]
    assert sniff(path) == kind  # by content, not by the file name
    other = tmp_path / "renamed.dat"
    other.write_bytes(path.read_bytes())
    for p in (path, other):
        cam = planecal.load_camera(p)
        assert cam.image_size == CAM.image_size
        confirm_equal(cam.project(np.array([0.3, -0.2, 1.0])), CAM.project(np.array([0.3, -0.2, 1.0])),
                      atol=1e-9, what=f"{fmt} camera")


@pytest.mark.parametrize("fmt, name", [("opencv-stereo", "s.yml"), ("kalibr", "k.yaml"), ("colmap", "cameras.txt")])
def test_rig_files_and_path_name(tmp_path, fmt, name):
    path = export(RIG, fmt, tmp_path / name)[0]
    rig = load_rig(path)
    assert isinstance(rig, CameraRig) and len(rig.cameras) == 2
    second = rig.camera_names[1]
    confirm_equal(load_camera(f"{path}:{second}").params[:5], CAM.params[:5], atol=1e-12, what=f"{name}:{second}")
    with pytest.raises(InputError, match="holds 2 cameras") as e:
        load_camera(path)
    assert f"{path}:{rig.camera_names[0]}" in e.value.hint
    with pytest.raises(InputError, match="no camera 'nope'"):
        load_camera(f"{path}:nope")


def test_planecal_results_and_errors(tmp_path):
    p = export(CAM, "opencv", tmp_path / "c.yml")[0]
    with pytest.raises(InputError, match="holds one camera"):
        load_camera(f"{p}:left")
    with pytest.raises(InputError, match="single camera, not a rig"):
        load_rig(p)
    (tmp_path / "junk.txt").write_text("hello world\n")
    with pytest.raises(FileFormatError, match="not a file planecal reads") as e:
        load(tmp_path / "junk.txt")
    assert "Kalibr camchain" in e.value.hint and "COLMAP" in e.value.hint
    with pytest.raises(FileFormatError, match="no such file"):
        load_camera(tmp_path / "missing.yml:left")
    weird = tmp_path / "a:b.yml"  # an existing file with a colon is the file
    weird.write_bytes(p.read_bytes())
    assert split_spec(weird) == (weird, None)
    assert isinstance(load_camera(weird), Camera)


def test_load_measuring_camera_gives_lines_of_sight(tmp_path):
    from planecal.io.readers import load_measuring_camera
    from planecal.models import LineOfSight, PosedCamera
    from planecal.sim.experiments.weima1994 import simulate_replica
    from planecal.solvers.tsai import tsai
    from planecal.solvers.twoplane import TwoPlaneCamera, calibrate_twoplane

    obs = simulate_replica(rng=np.random.default_rng(3)).observations["left"]
    tp = tmp_path / "tp.json"
    calibrate_twoplane(obs, planes=("Dis36", "Dis71"), order=1).camera.save(tp)
    cam = load_measuring_camera(tp)
    assert isinstance(cam, TwoPlaneCamera) and isinstance(cam, LineOfSight)
    ts = tmp_path / "tsai.json"
    tsai(obs.subset([obs.names.index("Dis36"), obs.names.index("Dis71")])).save(ts)
    posed = load_measuring_camera(str(ts))
    assert isinstance(posed, PosedCamera) and isinstance(posed, LineOfSight)
    with pytest.raises(InputError, match="selects a camera of a rig, but .* is a two-plane model"):
        load_measuring_camera(f"{tp}:left")
    o = tmp_path / "obs.json"
    obs.save(o)
    with pytest.raises(InputError, match="is not a camera that can measure") as e:
        load_measuring_camera(o)
    assert "rig.json:NAME" in e.value.hint
