"""planecal.io.forms: the hint when a tool has no exact form of a camera."""

from __future__ import annotations

import numpy as np
import pytest

from planecal._errors import InputError
from planecal.io.forms import export_form
from planecal.models.camera import Camera


def test_a_wide_camera_refit_into_another_family_names_the_model_and_the_exact_formats():
    """An omni camera that ROS's equidistant model (planecal's kb4) re-fits too coarsely: the hint
    names the model to calibrate (the terms k1..k4 alone would select opencv8, not kb4) and the
    format that holds the omni camera exactly (Kalibr's omni-radtan)."""
    cam = Camera("omni", np.array([700.0, 702.0, 640.0, 400.0, 0.0, 1.2, -0.1, 0.02, 0.001, -0.001]), (1280, 800))
    with pytest.raises(InputError) as e:
        export_form(cam, "ros")
    assert "ros has no exact form of this omni camera" in str(e.value)
    assert 'model="kb4"' in e.value.hint and "k1,k2,k3,k4" not in e.value.hint
    assert "kalibr (omni-radtan)" in e.value.hint


def _skewed(skew: float) -> Camera:
    return Camera("opencv5", np.array([600.0, 602.0, 320.0, 240.0, skew, -0.2, 0.05, 1e-3, -1e-3, 0.01]), (640, 480))


@pytest.mark.parametrize("fmt", ["opencv-stereo", "kalibr", "colmap", "mrcal"])
def test_a_rig_export_refusal_covers_every_camera(tmp_path, fmt):
    """The hint's max_refit_rms covered only the first camera: following it refused the second. All
    cameras are converted first; one refusal names each, and its value exports the rig."""
    import re

    from planecal.geometry import Pose
    from planecal.io import CameraRig, export

    rig = CameraRig({"left": _skewed(0.15), "right": _skewed(-0.6)},
                    {"left": Pose.identity(), "right": Pose(np.eye(3), np.array([-100.0, 0.0, 0.0]))}, "left", "mm")
    out = tmp_path / ("m" if fmt == "mrcal" else "x.txt")
    with pytest.raises(InputError) as e:
        export(rig, fmt, out)
    assert "camera left:" in str(e.value) and "camera right:" in str(e.value)
    rms = [float(v) for v in re.findall(r"off by ([0-9.e-]+) px RMS", str(e.value))]
    value = float(re.search(r"max_refit_rms=([0-9.e-]+)", e.value.hint).group(1))
    assert len(rms) == 2 and rms[0] < rms[1] <= value and "cameras left, right" in e.value.hint
    assert not out.exists()
    notes: list[str] = []
    written = export(rig, fmt, out, max_refit_rms=value, notes=notes)
    assert all(p.is_file() for p in written)
    assert [n.split(":")[0] for n in notes] == ["camera left", "camera right"]
