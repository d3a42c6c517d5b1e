"""planecal calibrate --min-views below the calibration's own default (f5-api #11)."""

from __future__ import annotations

import planecal

from conftest import DATA, no_traceback
from conftest import run_cli as run

LEFT = sorted((DATA / "opencv_stereo_chessboard").glob("left*.jpg"))
TARGET = "chessboard:9x6:30mm"


def test_min_views_2_calibrates_two_images_as_min_views_2_does_in_python(tmp_path):
    """--min-views 2 on two images passed the detection ("the fewest images in which the target must be
    found") and then failed: "calibration needs at least 3 views of the target, got 2", exit 2, while
    calibrate(obs, min_views=2) calibrates them. --min-views 1 asks for no more than the calibration can do
    (2 views); without the option 3 images are needed, as before."""
    out = tmp_path / "c.json"
    code, _, err = run("calibrate", *LEFT[:2], "--target", TARGET, "--min-views", "2", "-o", out, "-q")
    assert code == 0, err
    res = planecal.load(out)
    assert len(res.view_names) == 2 and res.converged
    code, _, err = run("calibrate", *LEFT[:2], "--target", TARGET, "--min-views", "1", "-o", out, "--force", "-q")
    assert code == 0, err
    code, _, err = run("calibrate", *LEFT[:2], "--target", TARGET, "-o", tmp_path / "d.json")
    assert code == 2 and "at least 3 needed" in err and not (tmp_path / "d.json").exists()
    no_traceback(err)
