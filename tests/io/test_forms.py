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
