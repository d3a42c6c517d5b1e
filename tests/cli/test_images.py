"""planecal.cli.images: rectify refuses a rig file whose two cameras stand in one place."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from .conftest import refused


def _stereo_file(path, T, units):
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("camera1", "left")
    fs.write("camera2", "right")
    K = np.array([[60.0, 0.0, 32.0], [0.0, 60.0, 24.0], [0.0, 0.0, 1.0]])
    for i in (1, 2):
        fs.write(f"image_width{i}", 64)
        fs.write(f"image_height{i}", 48)
        fs.write(f"K{i}", K)
        fs.write(f"D{i}", np.zeros((1, 5)))
    fs.write("R", np.eye(3))
    fs.write("T", np.asarray(T, dtype=np.float64).reshape(3, 1))
    if units:
        fs.write("units", units)
    fs.release()
    return path


@pytest.mark.parametrize("T, units, words", [
    ([1e-9, 0.0, 0.0], "mm", "are 1e-09 mm apart, less than the 0.1 mm a stereo pair needs: the direction of their "
                             "baseline is undetermined and Q's 1/baseline entry would be 1e+09"),
    ([0.0, 0.0, 0.0], None, "are 0 apart, less than the 0.0001 a stereo pair needs"),  # no unit: taken as metres
    ([5e-5, 0.0, 0.0], "m", "are 5e-05 m apart, less than the 0.0001 m"),
])
def test_rectify_refuses_a_baseline_of_about_zero_and_writes_nothing(tmp_path, T, units, words):
    rig = _stereo_file(tmp_path / "stereo.yml", T, units)
    images = []
    for n in ("left01.png", "right01.png"):
        cv2.imwrite(str(tmp_path / n), np.zeros((48, 64), np.uint8))
        images.append(tmp_path / n)
    out = tmp_path / "rect"
    err = refused("rectify", rig, "--cameras", "left,right", *images, "-o", out,
                  needles=(f"error: cameras left and right of {rig} {words}", "hint: check the rig's translation (T)"))
    assert len(err.strip().splitlines()) == 2 and not out.exists()
    # the ROS stereo export rectifies the pair too
    refused("export", rig, "--format", "ros", "--units", units or "mm", "-o", tmp_path / "ros",
            needles=("cameras left and right of", "apart, less than"))
    assert not (tmp_path / "ros").exists()


def test_maps_larger_than_the_pixel_limit_are_refused_before_any_allocation(tmp_path, monkeypatch):
    """A camera file with image_size 100000 x 100000 ended in a MemoryError (37 GiB) after the first maps;
    the maps are bounded by the decoder's limit (PLANECAL_MAX_IMAGE_PIXELS), for rectify too."""
    import json

    cam = tmp_path / "big.json"
    cam.write_text(json.dumps({"format": "planecal-intrinsics", "version": 1, "model": "pinhole",
                               "params": [500.0, 500.0, 320.0, 240.0, 0.0], "image_size": [100000, 100000]}))
    cv2.imwrite(str(tmp_path / "a.png"), np.zeros((48, 64), np.uint8))
    out = tmp_path / "und"
    refused("undistort", cam, tmp_path / "a.png", "-o", out,
            needles=(f"error: {cam}: images of 100000 x 100000 px (1e+04 MP) are larger than the limit of 268.4 MP "
                     "(PLANECAL_MAX_IMAGE_PIXELS)",))
    assert not out.exists()
    rig = _stereo_file(tmp_path / "stereo.yml", [100.0, 0.0, 0.0], "mm")
    images = []
    for n in ("left01.png", "right01.png"):
        cv2.imwrite(str(tmp_path / n), np.zeros((48, 64), np.uint8))
        images.append(tmp_path / n)
    monkeypatch.setenv("PLANECAL_MAX_IMAGE_PIXELS", "1000")
    refused("rectify", rig, "--cameras", "left,right", *images, "-o", out,
            needles=("camera left images of 64 x 48 px (0.003072 MP) are larger than the limit of 0.001 MP",))
    assert not out.exists()


def _pair_images(folder, names):
    out = []
    for n in names:
        p = folder / n
        p.parent.mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(p), np.full((48, 64), 100, np.uint8))
        out.append(p)
    return out


def test_rectify_writes_the_images_of_camera_folders_to_camera_folders(tmp_path):
    """``rectify --help`` documents left/03.jpg, right/03.jpg, whose names always collide: it refused
    them ("two outputs would be DIR/03.jpg", hint "undistort images ..."). An image matched by its folder
    goes to DIR/CAMERA/NAME; one named after its camera keeps its name in DIR."""
    from conftest import run_cli as run

    rig = _stereo_file(tmp_path / "stereo.yml", [-50.0, 0.0, 0.0], "mm")
    images = _pair_images(tmp_path, ["pair/left/03.png", "pair/right/03.png", "pair/right04.png"])
    out = tmp_path / "rect"
    code, stdout, err = run("rectify", rig, "--cameras", "left,right", *images, "-o", out)
    assert code == 0, err
    assert sorted(str(p.relative_to(out)) for p in out.rglob("*.png")) == ["left/03.png", "right/03.png",
                                                                          "right04.png"]
    assert "-> " in stdout and "(in left/, right/)" in stdout
    assert cv2.imread(str(out / "left" / "03.png")).shape[:2] == (48, 64)
    # a second run checks the files in the camera folders before any work
    err = refused("rectify", rig, "--cameras", "left,right", *images, "-o", out,
                  needles=(f"output file {out / 'left' / '03.png'} exists", "--force"))
    # two images of one camera and one name still collide: the hint names rectify
    more = _pair_images(tmp_path, ["other/left/03.png"])
    refused("rectify", rig, "--cameras", "left,right", images[0], *more, "-o", tmp_path / "r2",
            needles=(f"two outputs would be {tmp_path / 'r2' / 'left' / '03.png'}", "hint: rectify images of one name"))
    # a file where a camera folder goes is refused before any work
    (tmp_path / "r3").mkdir()
    (tmp_path / "r3" / "left").write_text("not a folder")
    refused("rectify", rig, "--cameras", "left,right", *images[:2], "-o", tmp_path / "r3",
            needles=(f"output {tmp_path / 'r3' / 'left'} is not a folder",))
    assert sorted(p.name for p in (tmp_path / "r3").iterdir()) == ["left"]


def test_undistort_collision_hint_names_undistort(tmp_path):
    cam = tmp_path / "cam.json"
    cam.write_text('{"format": "planecal-intrinsics", "version": 1, "model": "pinhole", '
                   '"params": [60.0, 60.0, 32.0, 24.0, 0.0], "image_size": [64, 48]}')
    images = _pair_images(tmp_path, ["a/01.png", "b/01.png"])
    refused("undistort", cam, *images, "-o", tmp_path / "u",
            needles=("two outputs would be", "hint: undistort images of one name in separate runs"))


def test_alpha_refused_for_a_190_degree_lens_names_what_the_command_line_can_do(tmp_path):
    """``--alpha 0|1`` on a 190 deg lens: the hint said "give the new camera matrix explicitly", which
    no option of undistort or rectify does; the command line drops --alpha (its default works)."""
    import json

    from planecal.sim.scene import wide_camera

    from conftest import run_cli as run

    cam = wide_camera("kb4", 190.0, (320, 240))
    f = tmp_path / "fish.json"
    f.write_text(json.dumps({"format": "planecal-intrinsics", "version": 1, "model": "kb4",
                             "params": cam.params.tolist(), "image_size": list(cam.image_size)}))
    img = tmp_path / "fish00.png"
    cv2.imwrite(str(img), np.full((240, 320), 100, np.uint8))
    for alpha in ("0", "1"):
        err = refused("undistort", f, img, "-o", tmp_path / "u", "--alpha", alpha, needles=("hint: ", "--alpha"))
        assert "camera matrix" not in err and "K_new" not in err and "alpha=" not in err, err
        assert not (tmp_path / "u").exists()
    code, _, err = run("undistort", f, img, "-o", tmp_path / "u", "-q")  # what the hint says works
    assert code == 0 and (tmp_path / "u" / "fish00.png").is_file(), err


@pytest.mark.parametrize("api, cli", [
    ("give the new camera matrix explicitly", "drop --alpha (the new camera is then the camera's own focal length "
                                              "and principal point)"),
    ("use a larger alpha or give the new camera matrix explicitly", "use a larger --alpha"),
    ("use alpha=None (the camera's own focal length and principal point) or give K_new",
     "drop --alpha (the camera's own focal length and principal point)"),
    ("use alpha=0 (no black border), alpha=None (the camera's own focal length and principal point) or give K_new",
     "use --alpha 0 (no black border) or no --alpha (the camera's own focal length and principal point)"),
    ("use alpha=None or a larger alpha", "drop --alpha or use a larger --alpha"),
    # a folded distortion's refusal: the command line's alternative in place of the matrix (was a dangling ";")
    ("calibrate with views near the image corners and edges, or with fewer distortion terms; or give the new "
     "camera matrix explicitly", "calibrate with views near the image corners and edges, or with fewer distortion "
     "terms; or drop --alpha (the new camera is then the camera's own focal length and principal point)"),
])
def test_the_map_functions_hints_in_the_command_line_s_words(api, cli):
    from planecal._errors import InputError
    from planecal.cli.images import map_error

    exc = map_error(InputError("alpha=1 needs ...", hint=api))
    assert exc.hint == cli and exc.message == "--alpha 1 needs ..."


def test_undistort_and_rectify_take_folders_and_globs_as_detect_does(tmp_path):
    """Fifth round: 'undistort cam.json shots/' was 'no such image file: shots' (the folder exists), a quoted
    glob likewise, and a video 'cannot be read as an image; skipped', then 'no image could be remapped'.
    Folders and globs are expanded as in detect and calibrate (planecal.sources); a video is named a video."""
    from conftest import run_cli as run

    cam = tmp_path / "cam.json"
    cam.write_text('{"format": "planecal-intrinsics", "version": 1, "model": "pinhole", '
                   '"params": [60.0, 60.0, 32.0, 24.0, 0.0], "image_size": [64, 48]}')
    _pair_images(tmp_path, ["shots/s2.png", "shots/s10.png"])
    (tmp_path / "shots" / "notes.txt").write_text("not an image")  # (not an image suffix: not taken)
    code, stdout, err = run("undistort", cam, tmp_path / "shots", "-o", tmp_path / "u")
    assert code == 0, err
    assert sorted(p.name for p in (tmp_path / "u").glob("*.png")) == ["s10.png", "s2.png"]
    code, stdout, err = run("undistort", cam, str(tmp_path / "shots" / "s1*.png"), "-o", tmp_path / "u2")
    assert code == 0, err
    assert [p.name for p in (tmp_path / "u2").glob("*.png")] == ["s10.png"]
    (tmp_path / "take.mp4").write_bytes(b"")
    refused("undistort", cam, tmp_path / "take.mp4", "-o", tmp_path / "u3",
            needles=(f"{tmp_path / 'take.mp4'} is a video: undistort remaps image files", "extract its frames"))
    refused("undistort", cam, tmp_path / "nothing", "-o", tmp_path / "u3",
            needles=(f"image, video or folder {tmp_path / 'nothing'} does not exist",))
    assert not (tmp_path / "u3").exists()
    rig = _stereo_file(tmp_path / "stereo.yml", [-50.0, 0.0, 0.0], "mm")
    _pair_images(tmp_path, ["pair/left/03.png", "pair/right/03.png"])
    code, stdout, err = run("rectify", rig, "--cameras", "left,right", tmp_path / "pair" / "left",
                            tmp_path / "pair" / "right", "-o", tmp_path / "rect")
    assert code == 0, err
    assert sorted(str(p.relative_to(tmp_path / "rect")) for p in (tmp_path / "rect").rglob("*.png")) == \
        ["left/03.png", "right/03.png"]
