"""Option validation at the public entry points of the solvers (issue 7, item 6): an option that
cannot take effect, or is not of its type, is an InputError naming it, before any work."""

from __future__ import annotations

import numpy as np
import pytest

from planecal._errors import InputError
from planecal.io.zhang1998 import read_zhang1998
from planecal.solvers.classic import classic
from planecal.solvers.radial_invariants import estimate_radial_correction
from planecal.solvers.rig import calibrate_rig
from planecal.solvers.single import calibrate, select_model
from planecal.solvers.tsai import tsai
from planecal.solvers.twoplane import calibrate_twoplane

from conftest import DATA


@pytest.fixture(scope="module")
def zobs():
    return read_zhang1998(DATA / "zhang1998")


@pytest.fixture(scope="module")
def rig():
    from planecal.sim.rig_scene import synthesize, ueshiba_scene

    return synthesize(ueshiba_scene(n_cameras=2), 0.0, np.random.default_rng(0))


@pytest.fixture(scope="module")
def planes():
    from planecal.sim.experiments.weima1994 import VARIANTS, simulate_replica

    rep = simulate_replica(VARIANTS["radial"], np.random.default_rng(5))
    obs = rep.observations["left"]
    return obs.subset([i for i, v in enumerate(obs.views) if v.name in ("Dis36", "Dis50", "Dis62", "Dis71")])


@pytest.mark.parametrize("value", [0, -5, 2.5, True, "10"])
def test_max_iterations_is_validated_everywhere(zobs, rig, planes, value):
    calls = [
        lambda: calibrate(zobs, max_iterations=value),
        lambda: calibrate_rig(rig, max_iterations=value),
        lambda: calibrate_twoplane(planes, planes=("Dis36", "Dis71"), max_iterations=value),
        lambda: tsai(planes, max_iterations=value),
        lambda: classic(planes, max_iterations=value),
        lambda: estimate_radial_correction(zobs, max_iterations=value),
    ]
    for call in calls:
        with pytest.raises(InputError, match="max_iterations"):
            call()


@pytest.mark.parametrize("option", ["skew", "fix_aspect", "fix_principal_point"])
@pytest.mark.parametrize("value", ["no", "yes", 1, None])
def test_boolean_options_must_be_booleans(zobs, rig, option, value):
    with pytest.raises(InputError, match=f"{option} must be True or False"):
        calibrate(zobs, **{option: value})
    with pytest.raises(InputError, match=f"{option}"):
        calibrate_rig(rig, **{option: value})
    with pytest.raises(InputError, match=f"{option}"):
        calibrate_rig(rig, **{option: {next(iter(rig.cameras)): value}})


def test_boolean_options_of_the_other_entry_points(zobs, rig, planes):
    with pytest.raises(InputError, match="skew must be True or False"):
        classic(planes, skew="no")
    with pytest.raises(InputError, match="full must be True or False"):
        tsai(planes, full="no")
    with pytest.raises(InputError, match="perspectivity must be True or False"):
        calibrate_twoplane(planes, planes=("Dis36", "Dis71"), perspectivity="no")
    with pytest.raises(InputError, match="parallel must be True, False or None"):
        calibrate_twoplane(planes, planes=("Dis36", "Dis71"), parallel="yes")
    with pytest.raises(InputError, match="refine must be True or False"):
        estimate_radial_correction(zobs, refine="no")
    with pytest.raises(InputError, match="refine_mu must be True or False"):
        calibrate_rig(rig, refine_mu="no")


def test_distortion_lists(zobs):
    with pytest.raises(InputError, match="empty"):
        select_model("")
    with pytest.raises(InputError, match="'none' cannot be combined"):
        select_model("none,k1")
    with pytest.raises(InputError, match="'none' cannot be combined"):
        select_model(("k1", "none"))
    assert select_model("none") == ("pinhole", ())
    assert select_model(()) == ("pinhole", ())
    assert select_model("k1, k2") == ("opencv5", ("k1", "k2"))


@pytest.mark.parametrize("kw, needles", [
    (dict(distortion="k1,k2", fix=["k3"]), ("k3", "not estimated", "distortion")),
    (dict(fix=["nope"]), ("nope", "no parameter")),
    (dict(fix=["skew"], skew=True), ("skew", "skew=True")),
    (dict(fix=["skew"]), ("skew", "not estimated")),
    (dict(fix=["cx"], fix_principal_point=True), ("cx", "fix_principal_point")),
    (dict(fix=["fy"], fix_aspect=True), ("fy", "fix_aspect")),
    (dict(loss_scale=2.0), ("loss_scale", "loss")),
    (dict(board_sigma_z=0.1), ("board_sigma_z", "refine_board")),
    (dict(image_sigma=0.3), ("image_sigma", "refine_board")),
])
def test_conflicting_options_in_the_api(zobs, rig, kw, needles):
    for call in (calibrate, calibrate_rig):
        if call is calibrate_rig and kw.get("fix") == ["skew"] and "skew" not in kw:
            continue  # the rig estimates the skew by default
        with pytest.raises(InputError) as e:
            call(zobs if call is calibrate else rig, **kw)
        for n in needles:
            assert n in e.value.message, (call.__name__, n, e.value.message)


def test_fix_accepts_a_comma_list(zobs):
    res = calibrate(zobs, distortion="k1,k2", fix="k2")
    assert "k2" not in res.free_names and res.std["k2"] == 0


def test_a_rig_needs_two_cameras(rig):
    one = {k: v for k, v in list(rig.cameras.items())[:1]}
    with pytest.raises(InputError, match="at least two cameras") as e:
        calibrate_rig(one)
    assert "calibrate" in e.value.hint


def test_smz_camera_booleans(rig):
    from planecal.solvers.smz import zhang_camera

    with pytest.raises(InputError, match="skew must be True or False"):
        zhang_camera(next(iter(rig.cameras.values())), skew="no")


def test_the_validators_are_those_of_planecal_solvers_options():
    """planecal.solvers.single re-exports the validators of the light module the command line uses."""
    from planecal.solvers import options, single

    for name in options.__all__:
        assert getattr(single, name) is getattr(options, name), name


def test_calibrate_keywords_of_the_wrong_type_are_input_errors():
    """Each was a bare TypeError, ValueError or AttributeError from inside the solver."""
    from planecal import InputError, calibrate
    from planecal.io.zhang1998 import read_zhang1998

    from conftest import DATA

    obs = read_zhang1998(DATA / "zhang1998")
    for kw, needle in ((dict(distortion=5), "distortion must be a comma list"),
                       (dict(fix=5), "fix must be a comma list"),
                       (dict(model=["kb4"]), "a camera model is named by a string"),
                       (dict(start="fx=800"), "start must be a dict"),
                       (dict(min_views="3"), "min_views must be an integer of at least 2"),
                       (dict(min_views=0), "min_views must be an integer of at least 2"),
                       (dict(initial_camera="camera"), "initial_camera must be a Camera"),
                       (dict(loss="huber", loss_scale="1"), "loss_scale must be a number")):
        with pytest.raises(InputError, match=needle):
            calibrate(obs, **kw)
    assert calibrate(obs, fix=None, distortion="k1").free_names[-1] == "k1"  # None: nothing fixed


def test_fixing_fx_under_a_fixed_aspect_is_refused_by_name():
    """f5-api #15: fix="fx" with fix_aspect=True (fy tied to fx) failed inside the bundle with "invalid
    parameter tie: destination must be fixed, source free"; it is refused as fy is, naming the way to fix both."""
    from planecal.solvers.options import check_fix

    names = ("fx", "fy", "cx", "cy", "skew", "k1")
    with pytest.raises(InputError, match="^fix fx conflicts with fix_aspect=True: fy is tied to fx, so fixing fx"):
        check_fix(names, ("k1",), "fx", skew=False, fix_aspect=True, fix_principal_point=False)
    with pytest.raises(InputError) as e:
        check_fix(names, ("k1",), ["fx"], skew=False, fix_aspect=True, fix_principal_point=False,
                  names={"fix": "--fix", "fix_aspect": "--fix-aspect", "start": "--start"})
    assert e.value.hint == "to fix both use --fix fx,fy with start values of both (--start), without --fix-aspect"
    assert check_fix(names, ("k1",), "fx", skew=False, fix_aspect=False, fix_principal_point=False) == ("fx",)
    z = read_zhang1998(DATA / "zhang1998")
    with pytest.raises(InputError, match="fix fx conflicts with fix_aspect=True"):
        calibrate(z, fix_aspect=True, fix="fx", start={"fx": 830.0, "fy": 830.0})


def test_start_values_must_be_numbers_as_every_other_option(zobs, rig):
    """Sixth round: ``start={"fx": "540"}`` was taken as 540 (and ``True`` as 1.0) by the models' range check
    (``float(v)``) while reject_outliers="3" or loss_scale="1" are refused; calibrate_rig's loss_scale="2"
    ended in a TypeError from inside make_loss."""
    from planecal.models import get_model

    for value, kind in (("540", "a string"), (np.str_("540"), "a string"), (True, "a boolean"),
                        (np.bool_(True), "a boolean"), (None, "a NoneType"), ([540.0], "a list")):
        with pytest.raises(InputError, match=rf"^start: fx = .* is not a number \({kind}\)") as e:
            calibrate(zobs, start={"fx": value})
        assert "not '540'" in e.value.hint
    with pytest.raises(InputError, match=r"^start: k3 = '0.1' is not a number \(a string\)"):
        calibrate(zobs, distortion="k1,k2", start={"k3": "0.1"})  # a value held fixed (k3 not estimated)
    lens = get_model("opencv5")  # numpy scalars and 0-d arrays are numbers
    assert lens.check_ranges({"fx": np.float32(540), "cx": np.array(320), "k1": np.int64(0)}) == \
        {"fx": 540.0, "cx": 320.0, "k1": 0.0}
    with pytest.raises(InputError, match=r"^loss_scale must be a number \(pixels\), got '2'"):
        calibrate_rig(rig, loss="huber", loss_scale="2")


def test_twoplane_planes_given_as_one_string_is_refused_by_name(planes):
    """Sixth round: planes="Dis36" was split into its letters (``planes must name two different views, got
    ['D', 'i', 's', '3', '6']``)."""
    with pytest.raises(InputError, match=r"^planes must be two view names, got the string 'Dis36'") as e:
        calibrate_twoplane(planes, planes="Dis36")
    assert e.value.hint == "e.g. planes=('Dis36', 'Dis71'): plane 1 first"
