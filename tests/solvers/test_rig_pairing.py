"""Frame pairing of a rig (solvers/rig/pairing.py): a camera whose frames are renumbered by a lost frame is
named in the warnings; correctly paired rigs at 0.1-0.5 px noise never are."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from planecal.geometry import Pose, R_from_rotvec, rotvec_from_R
from planecal.observations import Observations, RigObservations, View
from planecal.sim.rig_scene import random_rig_scene, synthesize
from planecal.solvers.rig import calibrate_rig
from planecal.solvers.rig.pairing import PAIRING_FACTOR, PAIRING_FLOOR_PX

WARNING = "fit alone far better than in the rig"


def _slow(scene, steps: int):
    """The scene's board poses joined by a slow motion (``steps`` frames from one pose to the next), as
    a video of a board moved by hand: consecutive frames show nearly the same pose."""
    frames = []
    for a, b in zip(scene.frames[:-1], scene.frames[1:]):
        w = rotvec_from_R(a.R.T @ b.R)
        frames += [Pose(a.R @ R_from_rotvec(s * w), (1 - s) * a.t + s * b.t) for s in np.arange(steps) / steps]
    return dataclasses.replace(scene, frames=frames, frame_names=[f"{k:03d}" for k in range(len(frames))],
                               visibility=np.ones((len(scene.cameras), len(frames)), dtype=bool))


def _lose_a_frame(obs: RigObservations, camera: str) -> RigObservations:
    """``camera``'s middle frame lost and every later one renumbered (what a decoder's lost frame does)."""
    cams = dict(obs.cameras)
    o = cams[camera]
    k = len(o.views) // 2
    views = o.views[:k] + [View(f"{int(v.name) - 1:03d}", v.object_points, v.image_points) for v in o.views[k + 1:]]
    cams[camera] = Observations(o.image_size, views, units="mm")
    return RigObservations(cams)


@pytest.mark.parametrize("seed", range(6))
def test_a_camera_renumbered_by_a_lost_frame_is_named(seed):
    """Slow motion (pose steps of about 1 degree): the mis-paired rig converged silently (the tester's
    slow video: RMS 4.07 px, baseline 140.7 mm for 100 mm); it warns now. With three or four cameras the
    camera named first is the renumbered one."""
    rng = np.random.default_rng(seed)
    n_cams, sigma = 2 + seed % 3, (0.1, 0.3, 0.5)[seed % 3]
    scene = _slow(random_rig_scene(n_cams, 6, rng, model="opencv5"), 40)
    res = calibrate_rig(_lose_a_frame(synthesize(scene, sigma, rng), scene.names[-1]))
    (warning,) = [w for w in res.warnings if WARNING in w]
    assert "frame numbering" in warning and "paired" in warning
    if n_cams > 2:  # (named first, the worst: the others may follow, their views fit the rig's compromise)
        assert warning.split(" (RMS")[0].endswith(repr(scene.names[-1])), warning


def test_correctly_paired_rigs_are_never_warned():
    """60 random rigs (2-4 cameras, 8-14 frames, pinhole and opencv5, full and partial visibility, 0.1-0.5 px
    noise): no pairing warning. Measured on 240 such rigs: the RMS in the rig is at most 0.95 times the RMS
    alone + the floor (median 0.86), against the warning's factor 1.3."""
    assert PAIRING_FACTOR >= 1.3 and PAIRING_FLOOR_PX > 0
    for seed in range(60):
        rng = np.random.default_rng(seed)
        scene = random_rig_scene(2 + seed % 3, 8 + seed % 7, rng, model=("pinhole", "opencv5")[seed % 2],
                                 visibility=("full", "partial")[(seed // 2) % 2])
        res = calibrate_rig(synthesize(scene, (0.1, 0.2, 0.3, 0.5)[seed % 4], rng))
        assert not [w for w in res.warnings if WARNING in w], (seed, res.camera_rms)


def test_a_slow_correctly_paired_rig_is_not_warned():
    rng = np.random.default_rng(11)
    scene = _slow(random_rig_scene(3, 6, rng, model="opencv5"), 40)
    res = calibrate_rig(synthesize(scene, 0.3, rng))
    assert not [w for w in res.warnings if WARNING in w], res.camera_rms


MISFIT = "do not fit its views: with them held"


@pytest.fixture(scope="module")
def stereo():
    """The OpenCV sample stereo pair's corners (data/opencv_stereo_chessboard) as planecal detects
    them (0.16 px RMS alone), detected once; frames named by number."""
    from planecal import detect_images

    from conftest import DATA

    d = DATA / "opencv_stereo_chessboard"
    if not (d / "left01.jpg").is_file():
        pytest.skip("OpenCV stereo images not available")
    cams = {}
    for side in ("left", "right"):
        o = detect_images(sorted(d.glob(f"{side}*.jpg")), "chessboard:9x6:30mm", jobs=0)
        cams[side] = Observations(o.image_size, [dataclasses.replace(v, name=v.name[len(side):]) for v in o.views],
                                  target=o.target, units=o.units)
    return RigObservations(cams)


@pytest.mark.parametrize("factor", [1.05, 1.3])
def test_wrong_fixed_intrinsics_name_their_camera_not_the_others_pairing(stereo, factor):
    """Given intrinsics with fx, fy 5 % or 30 % off (within the 3x refusal) on the OpenCV sample pair:
    the camera given them is named (its views fit them at 0.39 px, refitted at 0.16 px), and the other
    camera, which absorbs the error, is not blamed on its frame numbering (it was, and nothing named
    the file)."""
    from planecal.models import Camera
    from planecal.solvers.single import calibrate

    left = calibrate(stereo.cameras["left"]).camera
    res = calibrate_rig(stereo, intrinsics={"left": left})
    assert not [w for w in res.warnings if MISFIT in w or WARNING in w], res.warnings
    p = left.params.copy()
    p[:2] *= factor
    res = calibrate_rig(stereo, intrinsics={"left": Camera(left.model, p, left.image_size)})
    (w,) = [w for w in res.warnings if MISFIT in w]
    assert w.startswith("the given intrinsics of camera 'left' (Camera)") and "refine_intrinsics" in w
    assert not [w for w in res.warnings if WARNING in w]


def test_poses_mode_names_the_start_intrinsics_that_do_not_fit(stereo):
    """refine='poses' with the factorisation holds the linear start's intrinsics (no distortion), which
    the sample pair's lenses do not fit: said now (rigs #12: 9.5 deg off with a 0.05 deg std, no
    warning), with the note that the poses' std hold the intrinsics exact."""
    res = calibrate_rig(stereo, refine="poses")
    named = [w for w in res.warnings if "held at the linear start's values, without lens distortion" in w
             and MISFIT in w and "refine='full'" in w]
    assert len(named) == 2
    assert [w for w in res.warnings if "hold the intrinsics of every camera exact at its linear start, which has no "
            "covariance (refine='poses')" in w]
