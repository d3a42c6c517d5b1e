"""planecal.observations: printing a set of observations gives a summary, not every point; rig camera names."""

from __future__ import annotations

import numpy as np
import pytest

from planecal import InputError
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


def test_rig_camera_names_must_be_addressable():
    """Checked where a rig is calibrated; observations (and files of older versions) with such names still load."""
    from planecal.observations import RigObservations, check_camera_name
    from planecal.solvers.rig.calibrate import _camera_names

    obs = read_zhang1998(DATA / "zhang1998")
    assert check_camera_name("cam 0") == "cam 0"
    for bad, why in (("a:b", "holds ':'"), ("a=b", "holds '='"), ("l,r", "holds ','"), ("l/r", "holds '/'"),
                     ("", "is empty"), (" cam", "spaces at an end")):
        with pytest.raises(InputError, match=why):
            check_camera_name(bad)
        rig = RigObservations({bad: obs, "other": obs})
        with pytest.raises(InputError, match=why):
            _camera_names(rig)


def test_board_units_are_known_and_one_per_rig():
    from planecal.observations import Observations, RigObservations

    obs = read_zhang1998(DATA / "zhang1998")
    with pytest.raises(InputError, match="the board unit 'furlong' is not one of mm, cm, m, in"):
        Observations(obs.image_size, obs.views, units="furlong")
    mm = Observations(obs.image_size, obs.views, units="mm")
    cm = Observations(obs.image_size, obs.views, units="cm")
    with pytest.raises(InputError, match=r"different units \(a: mm, b: cm\)"):
        RigObservations({"a": mm, "b": cm})
    assert len(RigObservations({"a": mm, "b": Observations(obs.image_size, obs.views)}).cameras) == 2


def test_from_arrays_takes_opencv_shapes_and_refuses_the_others():
    from planecal.observations import Observations

    z = read_zhang1998(DATA / "zhang1998")
    O, I = [v.object_points for v in z.views], [v.image_points for v in z.views]
    ref = Observations.from_arrays(O, I, z.image_size)
    for o, i in (([a[:, None] for a in O], [b[:, None] for b in I]), ([a[:, :2] for a in O], I)):
        got = Observations.from_arrays(o, i, z.image_size)
        assert all(np.array_equal(a.object_points, b.object_points) and np.array_equal(a.image_points, b.image_points)
                   for a, b in zip(got.views, ref.views))
    with pytest.raises(InputError, match=r"object_points: expected shape \(N, 3\) or \(N, 1, 3\), got \(3, 256\)"):
        Observations.from_arrays([a.T for a in O], [b.T for b in I], z.image_size)
    with pytest.raises(InputError, match="1 id arrays for 5 views"):  # (zip dropped the other 4 views)
        Observations.from_arrays(O, I, z.image_size, ids=[None])
    with pytest.raises(InputError, match="complex"):
        Observations.from_arrays([O[0].astype(complex)], [I[0]], z.image_size)
    with pytest.raises(InputError, match="a list of per-view arrays"):
        Observations.from_arrays(O[0], I[0], z.image_size)



def test_from_arrays_names_what_is_not_a_list_of_views():
    """f5-api #4: from_arrays(O, None, size) and (O, 5, size) were TypeErrors ("'NoneType' object is not
    iterable"); a dict was counted by its keys ("1 object-point arrays but 5 image-point arrays"); a view given
    as a dict of columns was refused with the whole dict printed (kilobytes of numbers)."""
    from planecal.observations import Observations

    z = read_zhang1998(DATA / "zhang1998")
    O, I = [v.object_points for v in z.views], [v.image_points for v in z.views]
    for bad, what in ((None, "None"), (5, "an int"), ({"a": I[0]}, "a dict"), ("views", "a str")):
        with pytest.raises(InputError, match=rf"^image_points must be a list with one array of points per view "
                                             rf"\(OpenCV's imagePoints: .*\), got {what}\n"):
            Observations.from_arrays(O, bad, z.image_size)
        with pytest.raises(InputError, match=rf"^object_points must be a list .*, got {what}\n"):
            Observations.from_arrays(bad, I, z.image_size)
    columns = [{"u": b[:, 0], "v": b[:, 1]} for b in I]
    with pytest.raises(InputError) as e:
        Observations.from_arrays(O, columns, z.image_size)
    assert e.value.message == ("view 0 ('view000'): image_points: expected a numeric array of shape (N, 2) or "
                               "(N, 1, 2), got a dict") and "np.column_stack" in e.value.hint
    with pytest.raises(InputError, match="^names must be a list of one name per view, got a str$"):
        Observations.from_arrays(O, I, z.image_size, names="abcde")
    with pytest.raises(InputError, match="^ids must be a list of one id array .* per view, got an int$"):
        Observations.from_arrays(O, I, z.image_size, ids=3)
    assert len(Observations.from_arrays((o for o in O), iter(I), z.image_size)) == 5  # (any iterable of views)


def test_constructors_refuse_what_is_not_their_type():
    from planecal import load
    from planecal.geometry.pose import Pose
    from planecal.observations import Observations, RigObservations

    z = read_zhang1998(DATA / "zhang1998")
    for make, needle in ((lambda: Observations((640, 480), None), "views must be a list of View, got NoneType"),
                         (lambda: Observations(z.image_size, z.views[0]), "got View"),
                         (lambda: Observations(z.image_size, [{"a": 1}]), "a list holding dict"),
                         (lambda: RigObservations({"a": 5}), "camera 'a': expected Observations, got int"),
                         (lambda: RigObservations([1, 2]), "cameras must be a dict"),
                         (lambda: z.subset([100]), "view index 100 is not one of the 5 views "),
                         (lambda: load(None), "load needs a file path"),
                         (lambda: Pose(np.eye(2), [0, 0]), "a pose needs a 3 x 3 rotation")):
        with pytest.raises(InputError, match=needle):  # (each was a bare TypeError, AttributeError or ValueError)
            make()
    assert len(z.subset([0, -1])) == 2 and len(Observations(z.image_size, tuple(z.views))) == 5
    assert len(z.subset(i for i in range(3))) == 3  # (a generator is read once)


# ------------------------------------------------------------------ third round of probes (api #2, #5, #6)
def _board_and_images(n_views=3):
    from planecal.sim.scene import planar_grid

    rng = np.random.default_rng(3)
    board = planar_grid(4, 3, 30.0)
    return board, [rng.uniform(100, 900, (len(board), 2)) for _ in range(n_views)]


def test_observations_keep_copies_of_the_callers_arrays():
    """api #2: from_arrays kept the caller's float64 arrays, so marking a corner NaN in them after
    validation reached the observations (and calibrate ended in numpy's LinAlgError)."""
    from planecal import Observations, View

    board, img = _board_and_images()
    ids = [np.arange(len(board))] * 3
    obs = Observations.from_arrays(board, img, (1280, 960), ids=ids)
    img[0][3] = np.nan
    board[0, 0] = 1e3
    ids[0][0] = 7
    assert np.isfinite(obs.views[0].image_points).all()
    assert obs.views[0].object_points[0, 0] != 1e3 and obs.views[0].ids[0] == 0
    pts = np.array(img[1])
    v = View("a", np.array(board), pts)
    pts += 0.5
    assert not np.shares_memory(v.image_points, pts) and np.array_equal(v.image_points, pts - 0.5)
    views, skipped = [v], ["b.png"]
    o = Observations((1280, 960), views, skipped=skipped)
    views.append(View("c", board, img[2]))
    skipped.append("d.png")
    assert len(o) == 1 and o.skipped == ["b.png"]


def test_views_and_observations_compare_by_identity():
    """api #5: == on a View or Observations raised numpy's ambiguous-truth ValueError."""
    from planecal import Observations, View

    board, img = _board_and_images()
    a, b = View("a", board, img[0]), View("a", board, img[0])
    assert a == a and a != b and a in [b, a] and [b, a].index(a) == 1
    o = Observations((1280, 960), [a])
    assert o == o and o != Observations((1280, 960), [a]) and o in [o]


def test_subset_takes_a_slice_and_refuses_what_is_not_indices():
    """api #6: subset(slice(0, 3)) raised a TypeError."""
    from planecal import Observations

    board, img = _board_and_images(5)
    obs = Observations.from_arrays(board, img, (1280, 960))
    assert obs.subset(slice(1, 4)).names == obs.names[1:4]
    assert obs.subset(slice(None, None, -2)).names == obs.names[::-2]
    for bad in (3, "ab", None):
        with pytest.raises(InputError, match="indices must be a sequence of view indices or a slice"):
            obs.subset(bad)


def test_save_and_load_name_a_bad_path_in_api_words(tmp_path):
    """api #6/#7: save(None) and load_observations(None) raised os.fspath's TypeError; save("")
    hinted at the CLI's -o camera.json."""
    from planecal import Observations
    from planecal._errors import OutputError
    from planecal.observations import load_observations

    board, img = _board_and_images()
    obs = Observations.from_arrays(board, img, (1280, 960))
    for f in (obs.save, load_observations, Observations.load):
        with pytest.raises(InputError, match=r"path must be a file path \(a str or os.PathLike\), got None"):
            f(None)
    with pytest.raises(OutputError, match="the output path is empty") as e:
        obs.save("")
    assert "-o" not in str(e.value) and "give the path of the file to write" in str(e.value)


def test_units_are_checked_against_the_target_string_by_the_target_parser_s_rule():
    """The unit of a target string is read as planecal.targets.parse_target reads it: in any case
    (``30MM``) and, for a ChArUco of mixed units, the square's; units contradicting it are refused
    when the observations are built (they were saved, then refused by planecal.load)."""
    from planecal.observations import Observations, target_unit
    from planecal.targets import parse_target

    for t in ("chessboard:9x6:30MM", "charuco:5x7:5.4cm:40.5mm:DICT_4X4_50", "aprilgrid:6x6:88mm:0.3",
              "circles:10x8:2.5cm"):
        assert target_unit(t) == parse_target(t).unit, t
    assert target_unit("chessboard:9x6:30") is None and target_unit("synthetic:54pts") is None
    with pytest.raises(InputError, match=r"units 'm' contradicts its target chessboard:9x6:30MM"):
        Observations((640, 480), [], target="chessboard:9x6:30MM", units="m")
    with pytest.raises(InputError, match=r"units 'mm' contradicts its target charuco:5x7:5.4cm"):
        Observations((640, 480), [], target="charuco:5x7:5.4cm:40.5mm:DICT_4X4_50", units="mm")
    assert Observations((640, 480), [], target="chessboard:9x6:30MM", units="mm").units == "mm"


def test_from_arrays_takes_opencv_s_column_of_ids_and_names_a_wrong_shape():
    """f5-api #13: ids as OpenCV 4's charucoIds, an (N, 1) int32 column beside (N, 1, 2) corners, were refused
    with "ids must be 54 integers" (54 integers were given, in a column); a wrong shape is now named."""
    from planecal.observations import Observations

    z = read_zhang1998(DATA / "zhang1998")
    O, I = [v.object_points for v in z.views], [v.image_points for v in z.views]
    ids = [np.arange(len(o), dtype=np.int32) * 3 + 1 for o in O]
    flat = Observations.from_arrays(O, I, z.image_size, ids=ids)
    column = Observations.from_arrays([o[:, None] for o in O], [i[:, None] for i in I], z.image_size,
                                      ids=[d[:, None] for d in ids])
    assert all(np.array_equal(a.ids, b.ids) and a.ids.dtype == np.int64 for a, b in zip(flat.views, column.views))
    n = len(O[0])
    want = rf"ids must be {n} integers, an array of shape \({n},\), got"
    with pytest.raises(InputError, match=rf"{want} shape \(1, {n}\)"):
        Observations.from_arrays(O, I, z.image_size, ids=[d[None] for d in ids])
    with pytest.raises(InputError, match=rf"{want} float64 values"):
        Observations.from_arrays(O, I, z.image_size, ids=[d.astype(float) for d in ids])


def test_duplicated_ids_are_named_with_their_points():
    """f5-api #14: "view 'view000': ids contain duplicates" did not say which id, nor where."""
    from planecal.observations import Observations

    z = read_zhang1998(DATA / "zhang1998")
    O, I = [v.object_points for v in z.views], [v.image_points for v in z.views]
    ids = [np.arange(len(o)) for o in O]
    ids[1] = ids[1].copy()
    ids[1][[1, 9]] = 0
    with pytest.raises(InputError) as e:
        Observations.from_arrays(O, I, z.image_size, ids=ids)
    assert e.value.message == "view 'view001': ids contain duplicates: id 0 3 times (points 0, 1, 9)"
    assert "once per view" in e.value.hint


def test_an_observations_file_is_parsed_once(tmp_path, monkeypatch):
    """r7-scale: load_observations, planecal.load and `planecal show` parsed every observations file twice (a
    51 MB file: 4.7 s per parse); a rig's too."""
    import planecal
    import planecal._util as util
    from planecal.observations import RigObservations

    obs = read_zhang1998(DATA / "zhang1998")
    obs.save(tmp_path / "one.json")
    RigObservations({"a": obs, "b": obs}).save(tmp_path / "rig.json")
    calls = []
    real = util.read_json

    def counting(path, *a, **k):
        calls.append(str(path))
        return real(path, *a, **k)

    for mod in ("planecal._util", "planecal.observations", "planecal.io.results"):
        if hasattr(__import__(mod, fromlist=["x"]), "read_json"):
            monkeypatch.setattr(f"{mod}.read_json", counting)
    for name in ("one.json", "rig.json"):
        for load in (planecal.load_observations, planecal.load):
            calls.clear()
            loaded = load(tmp_path / name)
            assert len(calls) == 1, (load.__name__, name, calls)
            assert len(loaded.cameras if name == "rig.json" else loaded.views) == (2 if name == "rig.json" else 5)
