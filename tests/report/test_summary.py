"""Plain-text summaries (report/summary.py): a parameter is shown as the result file holds it."""

from __future__ import annotations

import numpy as np

from planecal.report.summary import format_calibration, format_value
from planecal.sim.experiments.weima1994 import VARIANTS, simulate_replica
from planecal.solvers.tsai import tsai


def _lines(text: str) -> dict[str, str]:
    return {ln.split()[0]: ln for ln in text.splitlines() if ln.startswith("  ")}


def test_tsai_summary_shows_the_centre_and_fx_as_estimated():
    """Tsai's cx, cy (centre search) and fx (s_x f) have a std in the file but are not in the final LM's
    free_parameters: the summary printed them "(fixed)"; it shows value ± std and the stage."""
    rep = simulate_replica(VARIANTS["radial"], np.random.default_rng(5))
    obs = rep.observations["left"]
    res = tsai(obs.subset([i for i, v in enumerate(obs.views) if v.name in ("Dis62", "Dis71")]))
    lines = _lines(format_calibration(res))
    for name, stage in (("fx", "RAC s_x times f"), ("cx", "centre search"), ("cy", "centre search")):
        value = res.camera.params[res.camera.param_names.index(name)]
        assert res.std[name] > 0 and "(fixed)" not in lines[name], lines[name]
        assert lines[name].endswith(f"{format_value(value, res.std[name])}  ({stage})"), lines[name]
    assert "(fixed)" in lines["skew"] and "(fixed)" not in lines["fy"] and "(fixed)" not in lines["k1p"]
    given = tsai(obs.subset([0, 1]), centre=(261.0, 239.0))
    assert "(fixed)" in _lines(format_calibration(given))["cx"]


def test_an_unbounded_stage_std_is_said_so():
    from planecal.models.camera import Camera
    from planecal.report.summary import parameter_lines

    cam = Camera("radial_correction", [1000.0, 1000.0, 650.0, 500.0, 0.0, 0.0], (1300, 1000))
    lines = parameter_lines(cam, ["fy", "k1p"], {"fy": 1.0, "cx": float("inf"), "k1p": 1e-9},
                            estimated_by={"cx": "centre search"})
    assert "cx    650  (centre search; standard deviation unbounded: not determined)" in lines[2], lines


def test_closed_form_and_tied_parameters_are_not_called_fixed():
    """papers #4: the M-matrix's intrinsics (closed form, std NaN) and the 2-D Tsai bundle's fx (tied to fy
    by the given s_x, std from the tie) were printed "(fixed)"."""
    from planecal.solvers.mmatrix import mmatrix

    rep = simulate_replica(VARIANTS["radial"], np.random.default_rng(5))
    obs = rep.observations["left"]
    two = obs.subset([i for i, v in enumerate(obs.views) if v.name in ("Dis62", "Dis71")])
    mm = mmatrix(two)
    lines = _lines(format_calibration(mm))
    for name in ("fx", "fy", "cx", "cy"):
        value = mm.camera.params[mm.camera.param_names.index(name)]
        assert lines[name].endswith(f"{value:.6g}  (closed form, no standard deviation)"), lines[name]
    assert lines["skew"].endswith("(fixed)")
    one = obs.subset([i for i, v in enumerate(obs.views) if v.name == "Dis71"])
    full = tsai(one, sx=mm.camera.params[0] / mm.camera.params[1], full=True)
    lines = _lines(format_calibration(full))
    assert full.std["fx"] > 0 and lines["fx"].endswith(
        f"{format_value(full.camera.params[0], full.std['fx'])}  (tied: fx = sx fy, sx given)"), lines["fx"]
    assert "(" not in lines["fy"]


def test_a_rig_without_joint_refinement_says_sigma0_is_not_estimated():
    """rigs #12: `--refine none` printed `sigma0 nan px`; the summary and the HTML report say "not estimated"."""
    import planecal
    from planecal.report.html import render_report
    from planecal.report.summary import format_rig
    from planecal.sim.rig_scene import synthesize as rig_synthesize
    from planecal.sim.rig_scene import ueshiba_scene

    obs = rig_synthesize(ueshiba_scene(n_cameras=2, n_planes=5), 0.3, np.random.default_rng(0))
    rig = planecal.calibrate_rig(obs, distortion="k1,k2", refine="none")
    assert not np.isfinite(rig.sigma0)
    text = format_rig(rig)
    assert "nan" not in text.lower() and "sigma0 not estimated (no joint refinement)" in text, text
    page = render_report(rig)
    assert "<td>not estimated (no joint refinement)</td>" in page and ">nan px" not in page
    full = format_rig(planecal.calibrate_rig(obs, distortion="k1,k2"))
    assert "sigma0 0." in full and "not estimated" not in full


def test_skipped_images_are_listed_by_reason():
    from types import SimpleNamespace

    from planecal.report.summary import skipped_lines

    assert skipped_lines(SimpleNamespace(skipped=[], skipped_reasons={})) == []
    names = [f"img{i:02d}.jpg" for i in range(12)]
    obs = SimpleNamespace(skipped=names, skipped_reasons={n: "board not found" for n in names[:11]})
    lines = skipped_lines(obs)
    assert lines == ["11 images skipped: " + ", ".join(names[:8]) + " and 3 more (board not found)",
                     "1 image skipped: img11.jpg (no reason recorded)"]


def test_intrinsics_held_with_a_covariance_show_their_standard_deviations(tmp_path):
    """A rig camera whose intrinsics were given with a covariance and kept fixed was shown "fixed" without a
    standard deviation (show and the page), while its poses' standard deviations and the projection
    uncertainty include that covariance; now value ± the given standard deviation, "held as given in ..."."""
    import re

    import planecal
    from planecal.report.html import render_report
    from planecal.report.summary import format_rig
    from planecal.sim.rig_scene import synthesize as rig_synthesize
    from planecal.sim.rig_scene import ueshiba_scene

    obs = rig_synthesize(ueshiba_scene(n_cameras=2, n_planes=6), 0.3, np.random.default_rng(2))
    name = list(obs.cameras)[0]
    alone = planecal.calibrate(obs.cameras[name], distortion="k1,k2")
    rig = planecal.calibrate_rig(obs, intrinsics={name: alone}, distortion="k1,k2")
    assert rig.options["intrinsics"][name]["fixed"]
    text = format_rig(rig)
    block = text.split(f"camera {name}: model")[1].split("\ncamera ")[0]
    for p in ("fx", "cy", "k1"):
        line = next(ln for ln in block.splitlines() if ln.split()[:1] == [p])
        assert f"{format_value(alone.camera.params[alone.camera.param_names.index(p)], alone.std[p])}" in line, line
        assert "held as given in" in line and "(fixed)" not in line, line
    assert re.search(r"skew\s+0\s+\(fixed\)", block)  # (not estimated in the file: fixed as before)
    page = render_report(rig)
    assert re.search(rf"<tr><td>fx</td><td>{re.escape(format_value(alone.camera.params[0], alone.std['fx']))}</td>"
                     r"<td>held as given in [^<]*</td></tr>", page)
    other = list(obs.cameras)[1]  # (calibrated by the rig: estimated, as before)
    assert "held as given" not in text.split(f"camera {other}: model")[1]
    from conftest import run_cli  # planecal show rig.json:NAME alike

    rig.save(tmp_path / "rig.json")
    code, out, err = run_cli("show", f"{tmp_path / 'rig.json'}:{name}")
    fx = format_value(alone.camera.params[0], alone.std["fx"])
    assert code == 0 and re.search(rf"fx\s+{re.escape(fx)}  \(held as given in ", out), (out, err)
