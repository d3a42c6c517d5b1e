"""The ring-rig simulator: geometry of the issue-10 set-up."""

from __future__ import annotations

import numpy as np

from planecal.sim.ring import charuco_corners, ring_rig


def test_ring_rig_matches_the_described_set_up():
    rr = ring_rig(0, n_frames=80)
    sc, obs = rr.scene, rr.observations
    assert len(sc.names) == 4 and all(c.image_size == (1280, 720) for c in sc.cameras)
    assert charuco_corners().shape == (12, 3) and np.ptp(charuco_corners()[:, 0]) == 2 * 54.0
    X = np.stack([f.t for f in sc.frames])
    centres = np.stack([p.centre for p in sc.cam_from_ref])
    mid = centres.mean(0)  # the ring's centre = the volume's centre (+-50 mm of aim and height)
    assert np.linalg.norm(X - mid, axis=1).max() < 0.5 * np.sqrt(3) * 1000.0 + 120.0  # inside the 1 m cube
    assert np.allclose(np.linalg.norm(centres - mid, axis=1), 1300.0, atol=120.0)  # ring radius
    frac = sc.visibility.mean(1)
    assert np.all((frac > 0.25) & (frac < 0.65)), frac
    seen = {v.name for o in obs.cameras.values() for v in o.views}  # frames no camera detected: in no view
    assert seen == {f for j, f in enumerate(sc.frame_names) if sc.visibility[:, j].any()}
    assert len(seen) > 0.8 * len(sc.frame_names)
    opposite = sc.visibility[0] & sc.visibility[2]
    assert opposite.mean() < 0.1  # a ring: the board faces neighbours, rarely opposite cameras
    sizes = [len(v) for o in obs.cameras.values() for v in o.views]
    assert min(sizes) >= 5 and np.mean(np.array(sizes) < 12) > 0.15  # partial views
    for c, n in enumerate(sc.names):  # views carry the corner ids; the noise is the stated sigma
        for v in obs.cameras[n].views[:3]:
            j = sc.frame_names.index(v.name)
            r = v.image_points - sc.project(c, j)[v.ids]
            assert np.all(np.abs(r) < 6 * rr.sigma)
        close = rr.closeup[n]
        e = abs(close.K[0, 0] - sc.cameras[c].K[0, 0])
        assert 0 < e < 6 * close.std["fx"] + 1.0  # a real calibration: errors of its own sigma
    assert np.array_equal(ring_rig(0, n_frames=80).scene.visibility, sc.visibility)  # seeded
