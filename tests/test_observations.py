"""planecal.observations: printing a set of observations gives a summary, not every point."""

from __future__ import annotations

from planecal.io.zhang1998 import read_zhang1998

from conftest import DATA


def test_repr_of_observations_is_a_summary():
    from planecal.observations import RigObservations

    obs = read_zhang1998(DATA / "zhang1998")
    for text in (repr(obs), str(obs)):
        assert len(text) < 200 and "5 views" in text and "1280 points" in text, text
    assert len(repr(obs.views[0])) < 120 and "256 points" in repr(obs.views[0]), repr(obs.views[0])
    rig = RigObservations({"a": obs, "b": obs})
    assert len(repr(rig)) < 200 and "2 cameras" in repr(rig), repr(rig)
