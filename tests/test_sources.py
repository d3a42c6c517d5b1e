"""planecal.sources: input lists, image headers and decoding, videos, the worker pool."""

from __future__ import annotations

import os
import re
import shutil
import struct
import time
import zlib

import cv2
import numpy as np
import pytest

from planecal import InputError
from planecal.sources import (
    FrameSource,
    WorkerDied,
    WorkerPool,
    as_gray8,
    expand_inputs,
    frame_name,
    header_size,
    max_image_pixels,
    natural_key,
    read_image,
    resolve_jobs,
    tiff_pages,
)

from conftest import DATA

STEREO = DATA / "opencv_stereo_chessboard"


def huge_png(width: int = 60000, height: int = 60000) -> bytes:
    """A PNG whose header claims ``width x height`` 8-bit grey pixels (the data is a few bytes)."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    idat = chunk(b"IDAT", zlib.compress(b"\0" * 1000))
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + idat + chunk(b"IEND", b"")


def write_video(path, frames, fourcc="MJPG", fps=10.0):
    h, w = frames[0].shape[:2]
    out = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), fps, (w, h))
    assert out.isOpened(), f"this OpenCV build cannot write {fourcc} to {path.suffix}"
    for f in frames:
        out.write(f if f.ndim == 3 else cv2.cvtColor(f, cv2.COLOR_GRAY2BGR))
    out.release()
    return path


# ------------------------------------------------------------------------------------ names and lists
def test_natural_order():
    names = ["img10.png", "img2.png", "IMG1.png", "img2b.png", "a.png"]
    assert sorted(names, key=natural_key) == ["a.png", "IMG1.png", "img2.png", "img2b.png", "img10.png"]
    assert frame_name(123) == "frame000123" and frame_name(1234567) == "frame1234567"


def test_folders_globs_and_files(tmp_path):
    src = sorted(STEREO.glob("left0*.jpg"))[:3]
    folder = tmp_path / "shots"
    folder.mkdir()
    for i, f in zip((10, 2, 1), src):
        shutil.copy(f, folder / f"view{i}.jpg")
    (folder / "notes.txt").write_text("not an image")
    (folder / ".hidden.jpg").write_bytes(b"")
    (folder / "sub").mkdir()
    files = expand_inputs([folder])
    assert [p.name for p in files] == ["view1.jpg", "view2.jpg", "view10.jpg"]  # natural order, images only
    # a glob the shell did not expand, and plain files in the given order
    assert [p.name for p in expand_inputs([str(folder / "view*.jpg")])] == ["view1.jpg", "view2.jpg", "view10.jpg"]
    assert [p.name for p in expand_inputs([folder / "view10.jpg", folder / "view1.jpg"])] == ["view10.jpg", "view1.jpg"]
    assert expand_inputs(folder / "view2.jpg") == [folder / "view2.jpg"]


def test_bad_input_lists(tmp_path):
    with pytest.raises(InputError, match="no image files given"):
        expand_inputs([])
    with pytest.raises(InputError, match="does not exist"):
        expand_inputs([tmp_path / "missing.jpg"])
    with pytest.raises(InputError, match="no file matches"):
        expand_inputs([str(tmp_path / "*.jpg")])
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(InputError, match="holds no image files") as info:
        expand_inputs([empty])
    assert "suffix" in info.value.hint
    (empty / "take1.mp4").write_bytes(b"")
    with pytest.raises(InputError, match="holds no image files") as info:
        expand_inputs([empty])
    assert "take1.mp4" in info.value.hint  # a folder with a video: pass the video itself
    os.mkfifo(tmp_path / "pipe.png")
    with pytest.raises(InputError, match="not a regular file"):
        expand_inputs([tmp_path / "pipe.png"])


# ------------------------------------------------------------------------------------ headers
@pytest.mark.parametrize("ext", [".png", ".jpg", ".bmp", ".tif", ".webp", ".pgm", ".ppm", ".pfm", ".ras", ".hdr",
                                 ".jp2", ".gif"])
def test_header_size_of_every_parsed_format(ext, rng):
    img = rng.integers(0, 256, (37, 53, 3), dtype=np.uint8)
    if ext in (".pgm",):
        img = img[:, :, 0]
    if ext in (".pfm", ".hdr"):
        img = img.astype(np.float32) / 255
    try:
        ok, buf = cv2.imencode(ext, img)
    except cv2.error:
        if ext != ".gif":
            raise
        pytest.skip(f"OpenCV {cv2.__version__} writes no GIF (4.11 and later do; pyproject admits 4.8)")
    assert ok, ext
    assert header_size(buf.tobytes()) == (53, 37), ext


def test_header_size_unknown_and_truncated():
    assert header_size(b"") is None
    assert header_size(b"hello world, not an image") is None
    assert header_size(b"\x89PNG\r\n\x1a\n\x00\x00") is None  # truncated before IHDR
    assert header_size(b"\xff\xd8\xff\xe0\x00\x10JFIF") is None  # JPEG cut before its frame header
    assert header_size(huge_png()) == (60000, 60000)


# ------------------------------------------------------------------------------------ reading
def test_huge_header_is_refused_before_decoding(tmp_path, monkeypatch):
    path = tmp_path / "huge.png"
    path.write_bytes(huge_png())
    calls = []
    monkeypatch.setattr(cv2, "imdecode", lambda *a: calls.append(a))
    img, problem = read_image(path)
    assert img is None and not calls  # never handed to the decoder
    assert "claims 60000x60000 pixels" in problem and "268 MP" in problem
    monkeypatch.setenv("PLANECAL_MAX_IMAGE_PIXELS", "1000")
    assert max_image_pixels() == 1000
    small = tmp_path / "small.png"
    cv2.imwrite(str(small), np.zeros((40, 40), np.uint8))
    assert "limit of 0.001 MP" in read_image(small)[1]
    monkeypatch.setenv("PLANECAL_MAX_IMAGE_PIXELS", "lots")
    assert max_image_pixels() == 2**28


def test_huge_header_in_a_format_that_is_not_parsed_is_a_problem_not_an_error(tmp_path):
    # OpenCV's own limit (2**30 pixels) raises cv2.error inside imdecode: caught, reported
    data = bytearray(huge_png(40000, 40000))
    path = tmp_path / "odd.png"
    path.write_bytes(bytes(data))
    img, problem = read_image(path, max_pixels=2**40)
    assert img is None and problem.startswith("is not a readable image")


def test_sixteen_bit_image_keeps_its_levels(tmp_path):
    """10-bit data in a 16-bit PNG: scaled by its range, not cut to its top 8 bits."""
    ramp = np.tile(np.arange(1024, dtype=np.uint16), (16, 1))  # 0..1023, every level once per row
    path = tmp_path / "ten_bit.png"
    assert cv2.imwrite(str(path), ramp)
    assert cv2.imread(str(path), cv2.IMREAD_UNCHANGED).dtype == np.uint16
    assert len(np.unique(cv2.imread(str(path), cv2.IMREAD_GRAYSCALE))) == 4  # what OpenCV's 8-bit read gives
    img, problem = read_image(path)
    assert problem is None and img.dtype == np.uint8
    assert len(np.unique(img)) == 256
    # the 0.1 and 99.9 percentiles (levels 1 and 1022: 16 of the 16384 pixels lie below and above) to 0..255
    np.testing.assert_array_equal(img[0], np.clip(np.round((np.arange(1024) - 1) * 255 / 1021), 0, 255))
    # a 16-bit colour image and a float TIFF take the same route
    colour = tmp_path / "colour.png"
    cv2.imwrite(str(colour), np.dstack([ramp] * 3))
    assert len(np.unique(read_image(colour)[0])) == 256
    flt = tmp_path / "float.tif"
    cv2.imwrite(str(flt), (ramp / 1023.0).astype(np.float32))
    assert len(np.unique(read_image(flt)[0])) == 256


def test_unreadable_files_are_problems(tmp_path, rng):
    (tmp_path / "empty.png").write_bytes(b"")
    (tmp_path / "noise.jpg").write_bytes(rng.integers(0, 256, 3000, dtype=np.uint8).tobytes())
    assert read_image(tmp_path / "empty.png") == (None, "is an empty file")
    assert read_image(tmp_path / "noise.jpg")[1] == "is not a readable image (corrupt or unsupported format)"
    assert read_image(tmp_path / "missing.png")[1].startswith("cannot be read")
    tiny = tmp_path / "tiny.png"
    cv2.imwrite(str(tiny), np.zeros((4, 4), np.uint8))
    assert "too small" in read_image(tiny)[1]


def test_as_gray8():
    g = np.arange(100, dtype=np.uint8).reshape(10, 10)
    assert as_gray8(g) is not None and np.shares_memory(as_gray8(g), g)
    np.testing.assert_array_equal(as_gray8(np.dstack([g] * 3)), g)
    np.testing.assert_array_equal(as_gray8(g[:, :, None]), g)
    lo, hi = np.percentile(g, [0.1, 99.9])  # (0.099, 98.901) to 0..255, clipped
    stretched = np.clip(np.round((g - lo) * 255 / (hi - lo)), 0, 255).astype(np.uint8)
    np.testing.assert_array_equal(as_gray8(g.astype(np.uint16) * 257), stretched)
    np.testing.assert_array_equal(as_gray8(np.full((9, 9), 7.5)), np.zeros((9, 9), np.uint8))  # no range: zeros
    np.testing.assert_array_equal(as_gray8(g.astype(np.int64)), stretched)
    np.testing.assert_array_equal(as_gray8(g.astype(np.float32) - 40), stretched)  # (negative values too)
    spot = np.full((20, 20), 1000, np.uint16)
    spot[5, 5] = 3000  # flat but for one pixel: its min..max (the percentiles coincide)
    assert as_gray8(spot)[5, 5] == 255 and as_gray8(spot).sum() == 255
    for bad, msg in (([[1]], "numpy array"), (np.zeros((9, 9), bool), "numeric"), (np.zeros((9, 9, 2)), "shape"),
                     (np.zeros((5, 50)), "too small"), (np.full((9, 9), np.inf), "non-finite")):
        with pytest.raises(InputError, match=msg):
            as_gray8(bad)


def test_one_extreme_pixel_does_not_set_the_scale():
    """A float image in 0..1 with one hot pixel at 1000 (or a 16-bit one with a pixel at 65535 and one at 0)
    was scaled min..max: the board landed in 2 grey levels (31 for the 16-bit one) and was not found. The
    0.1 / 99.9 percentiles are the scale now: the board's dark and light squares span 0..255."""
    from planecal.models.camera import Camera
    from planecal.sim.render import front_view, render
    from planecal.targets import detect, parse_target

    t = parse_target("chessboard:9x6:30mm")
    cam = Camera("pinhole", [800.0, 800.0, 319.5, 239.5, 0.0], (640, 480))
    pose = front_view(t, (120.0, 75.0, 0.0), 600.0, 0.3, 0.5)
    ref = render(t, cam, pose, noise=1.0, rng=np.random.default_rng(1))
    flt = render(t, cam, pose, noise=1.0, rng=np.random.default_rng(1), dtype=np.float32) / 255.0
    flt[100, 100] = 1000.0
    u16 = render(t, cam, pose, noise=64.0, rng=np.random.default_rng(1), dark=30 * 64, light=220 * 64,
                 background=110 * 64, dtype=np.uint16)
    u16[100, 100], u16[101, 101] = 65535, 0
    for im in (flt, u16):
        g = as_gray8(im)
        assert len(np.unique(g)) > 100  # (min..max: 2 levels and 31)
        dark, light = np.percentile(g[ref < 60], 50), np.percentile(g[ref > 190], 50)
        assert dark < 10 and light > 245  # (dark 30, light 220 of 8 bits: the 0.1 % tails clipped)
        assert detect(im, t).found
    # a 48 MP float image: no float64 copy of it (3 bytes a pixel at most: the 8-bit result and a sample)
    import tracemalloc

    big = np.zeros((6000, 8000), np.float32)
    big[::2] = 1.0
    tracemalloc.start()
    try:
        out = as_gray8(big)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert out[0, 0] == 255 and out[1, 0] == 0 and peak < 3 * big.size


# ------------------------------------------------------------------------------------ videos
@pytest.fixture(scope="module")
def left_frames():
    return [cv2.imread(str(f)) for f in sorted(STEREO.glob("left*.jpg"))]


def test_a_source_takes_over_another_without_opening_its_videos(tmp_path, left_frames, monkeypatch):
    """calibrate-rig's frame-rate check hands its FrameSource to the scan: the videos' headers are not read twice."""
    video = write_video(tmp_path / "take.avi", left_frames[:4], fps=12.0)
    first = FrameSource([video, STEREO / "left01.jpg"])
    monkeypatch.setattr(cv2, "VideoCapture", None)  # (any open fails)
    second = FrameSource(first, every=2)
    assert second.paths == first.paths and second.fps == {video: 12.0} and second.frame_counts == {video: 4}
    assert second.estimate == 2 + 1 and second.every == 2


@pytest.mark.parametrize("ext, fourcc", [(".avi", "MJPG"), (".mp4", "mp4v"), (".mkv", "FFV1"), (".mov", "mp4v")])
def test_video_frames_are_views_named_by_number(tmp_path, left_frames, ext, fourcc):
    video = write_video(tmp_path / f"take{ext}", left_frames, fourcc)
    src = FrameSource([video])
    assert src.has_video and src.estimate == 13
    frames = list(src)
    assert [f.name for f, _ in frames] == [f"frame{i:06d}" for i in range(13)]
    assert all(f.index == i and f.path == video for i, (f, _) in enumerate(frames))
    assert all(a.shape == (480, 640) and a.dtype == np.uint8 for _, a in frames)
    assert src.video_frames[video] == 13
    if fourcc == "FFV1":  # lossless: the frames are the images
        grey = [cv2.cvtColor(f, cv2.COLOR_BGR2GRAY) for f in left_frames]
        assert all(np.abs(a.astype(int) - g).max() <= 1 for (_, a), g in zip(frames, grey))
    every = FrameSource([video], every=5)
    assert every.estimate == 3 and [f.index for f, _ in every] == [0, 5, 10]


def test_several_videos_and_images(tmp_path, left_frames):
    a = write_video(tmp_path / "a.avi", left_frames[:2])
    b = write_video(tmp_path / "b.avi", left_frames[:3])
    img = tmp_path / "still.jpg"
    shutil.copy(STEREO / "left01.jpg", img)
    names = [f.name for f, _ in FrameSource([a, img, b])]
    assert names == ["a_frame000000", "a_frame000001", "still.jpg", "b_frame000000", "b_frame000001",
                     "b_frame000002"]
    payloads = [p for _, p in FrameSource([img])]
    assert payloads == [img]  # images are read by the worker, not here


def test_bad_videos(tmp_path, left_frames):
    fake = tmp_path / "fake.mp4"
    fake.write_bytes(b"not a video" * 100)
    with pytest.raises(InputError, match="cannot be opened") as info:
        FrameSource([fake])
    assert "ffmpeg" in info.value.hint
    with pytest.raises(InputError, match="every must be a positive integer"):
        FrameSource([fake], every=0)
    with pytest.raises(InputError, match="every"):
        FrameSource([fake], every=True)
    ok = write_video(tmp_path / "ok.avi", left_frames[:2])
    sub = tmp_path / "x"
    sub.mkdir()
    twin = write_video(sub / "ok.mkv", left_frames[:2], "FFV1")
    with pytest.raises(InputError, match="same file name stem") as info:
        FrameSource([ok, twin])
    assert f"'ok': {ok} and {twin}" in info.value.message  # (both named)


def _numbered_frames(n):
    """``n`` frames whose median grey level tells their number (20 + 20 k), with a little seeded noise
    (so that the frames, not the AVI header, make up the file)."""
    rng = np.random.default_rng(3)
    return [(20 + 20 * k + rng.integers(-4, 5, (240, 320))).astype(np.uint8) for k in range(n)]


def _number_of(image):
    return int(round((float(np.median(image)) - 20) / 20))


def _zero_jpeg_start(video, k):
    """The start of frame ``k`` of an MJPG AVI (its JPEG markers and tables) zeroed: it cannot be decoded."""
    data = bytearray(video.read_bytes())
    starts = [m.start() for m in re.finditer(b"\xff\xd8\xff", bytes(data))]
    sos = data.index(b"\xff\xda", starts[k])  # (to the start of its scan: the decoder finds no image)
    data[starts[k]:sos + 64] = bytes(sos + 64 - starts[k])
    video.write_bytes(bytes(data))


def _read(video, **kw):
    said = []
    src = FrameSource([video], warn=said.append, **kw)
    frames = list(src)
    return src, frames, said


def test_a_frame_that_cannot_be_decoded_renumbers_nothing(tmp_path):
    """Frame 3 of 8 lost: OpenCV's reader stopped there (3 views), and a decoder that skipped it
    named frame 4 frame000003. The numbers come from the timestamps; the loss is warned about
    with the counts and recorded as lost."""
    video = write_video(tmp_path / "take.avi", _numbered_frames(8))
    _zero_jpeg_start(video, 3)
    src, frames, said = _read(video)
    assert [f.index for f, _ in frames] == [0, 1, 2, 4, 5, 6, 7]
    assert all(_number_of(img) == f.index for f, img in frames)  # the pixels are those of the named frame
    assert [f.name for f, _ in frames][3] == "frame000004"
    assert len(said) == 1 and str(video) in said[0] and "frame(s) 3 could not be decoded (7 of 8 frames)" in said[0]
    assert [(f.name, f.index) for f, _ in src.lost] == [("frame000003", 3)]
    src, frames, said = _read(video, every=3)  # every=N counts the video's frames, not the decoded ones
    assert [f.index for f, _ in frames] == [0, 6] and [f.index for f, _ in src.lost] == [3]


def test_frames_lost_without_timestamps_are_counted(tmp_path):
    """A truncated file: the frames announced but not decoded are named by the counts (the later
    numbers of a video that lost a frame with its timestamp may be shifted: only the counts tell)."""
    video = write_video(tmp_path / "take.avi", _numbered_frames(10))
    data = video.read_bytes()
    cut = tmp_path / "cut.avi"
    cut.write_bytes(data[: len(data) // 2])
    src, frames, said = _read(cut)
    n = len(frames)
    assert 0 < n < 10 and [f.index for f, _ in frames] == list(range(n))
    assert len(said) == 1 and f"video {cut}: {n} of the 10 frames its container announces could be decoded" in said[0]
    assert "numbered too low" in said[0] and src.lost == []


def test_an_intact_video_gives_no_warning(tmp_path):
    for ext, fourcc in ((".avi", "MJPG"), (".mp4", "mp4v")):
        video = write_video(tmp_path / f"take{ext}", _numbered_frames(6), fourcc)
        src, frames, said = _read(video)
        assert said == [] and src.lost == [] and [f.index for f, _ in frames] == list(range(6))


def test_a_lost_frame_is_a_skipped_view_of_the_scan(tmp_path):
    from planecal.targets import scan_images

    video = write_video(tmp_path / "take.avi", _numbered_frames(5))
    _zero_jpeg_start(video, 2)
    said = []
    scan = scan_images([video], "chessboard:9x6:30mm", warn=said.append, jobs=0)
    assert scan.skipped["frame000002"] == "unreadable: could not be decoded (the video lost it)"
    assert scan.frames["frame000002"] == 2 and scan.frames["frame000003"] == 3
    assert any("frame(s) 2 could not be decoded" in m for m in said)


def test_tiff_pages(tmp_path):
    page = np.zeros((16, 24), np.uint8)
    for n in (1, 3):
        f = tmp_path / f"p{n}.tif"
        assert cv2.imwritemulti(str(f), [page] * n)
        assert tiff_pages(f.read_bytes()) == n
    assert read_image(tmp_path / "p3.tif")[1].startswith("is a TIFF of 3 pages")
    assert read_image(tmp_path / "p1.tif")[1] is None
    assert tiff_pages(b"\x89PNG") == 0 and tiff_pages(b"II*\x00") == 0


def test_video_without_a_decodable_frame(tmp_path, monkeypatch):
    """A container that opens but yields no frame (as a truncated stream does)."""

    class Empty:
        def isOpened(self):
            return True

        def get(self, prop):
            return {cv2.CAP_PROP_FRAME_WIDTH: 640, cv2.CAP_PROP_FRAME_HEIGHT: 480}.get(prop, 0)

        def read(self):
            return False, None

        def grab(self):
            return False

        def release(self):
            pass

    video = tmp_path / "empty.mp4"
    video.write_bytes(b"\0" * 100)
    monkeypatch.setattr(cv2, "VideoCapture", lambda *a: Empty())
    src = FrameSource([video])
    assert src.estimate == 0
    with pytest.raises(InputError, match="has no frame that can be decoded"):
        list(src)


# ------------------------------------------------------------------------------------ worker pool
def _square(x):
    return x * x


def _fail_on_three(x):
    if x == 3:
        raise InputError("three is bad", hint="use four")
    return x


def _die_on_two(x):
    if x == 2:
        os._exit(7)
    return x


def _slow(x):
    time.sleep(x)
    return os.getpid()


@pytest.mark.parametrize("jobs", [0, 1, 3])
def test_pool_results_in_input_order(jobs):
    with WorkerPool(_square, jobs) as pool:
        out = list(pool.map(iter(range(20))))
    assert out == [(True, i * i) for i in range(20)]
    assert pool._workers == []  # closed


def test_pool_returns_exceptions_with_their_type_and_hint():
    with WorkerPool(_fail_on_three, 2) as pool:
        out = list(pool.map(range(5)))
    ok, exc = out[3]
    assert not ok and isinstance(exc, InputError) and exc.message == "three is bad" and exc.hint == "use four"
    assert "_fail_on_three" in str(exc.__cause__)  # the worker's traceback
    assert [v for ok, v in out if ok] == [0, 1, 2, 4]


def test_pool_reports_a_worker_that_dies():
    with WorkerPool(_die_on_two, 2) as pool:
        out = list(pool.map(range(6)))
    assert isinstance(out[2][1], WorkerDied) and "exit code 7" in str(out[2][1])
    assert [v for ok, v in out if ok] == [0, 1, 3, 4, 5]  # a new worker took over


def test_pool_kills_busy_workers_when_the_caller_stops():
    with pytest.raises(RuntimeError, match="stop"), WorkerPool(_slow, 2) as pool:
        it = pool.map([0.0, 60.0, 60.0, 60.0])
        next(it)
        pids = [w.process.pid for w in pool._workers]
        assert len(pids) == 2
        raise RuntimeError("stop")  # as an InputError or Ctrl-C in the caller would
    for pid in pids:  # killed and reaped, not left sleeping for a minute
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)


def _pool_in_a_daemon(q):
    with WorkerPool(_square, 2) as pool:
        q.put((pool.jobs, [v for _, v in pool.map(range(4))]))


def test_pool_inside_a_daemonic_process_works_in_place():
    import multiprocessing

    ctx = multiprocessing.get_context("fork")
    q = ctx.Queue()
    p = ctx.Process(target=_pool_in_a_daemon, args=(q,), daemon=True)
    p.start()
    assert q.get(timeout=60) == (0, [0, 1, 4, 9])
    p.join(10)


def test_resolve_jobs():
    assert resolve_jobs(None) >= 1 and resolve_jobs(0) == 0 and resolve_jobs(3) == 3
    for bad in (-1, 1.5, True, "2"):
        with pytest.raises(InputError, match="jobs"):
            resolve_jobs(bad)


def test_frame_numbers_follow_timestamps_only_on_the_frame_grid():
    """A lost frame of a constant-rate video leaves a gap in the numbers; a video whose frames are not on
    the grid of its announced rate (24 fps frames in a 30 fps container, variable rate) is counted instead:
    rounding its timestamps skipped numbers and called frames lost (the reviewer's case)."""
    import cv2

    from planecal.sources import _frame_index

    class Cap:
        def __init__(self, ms):
            self.ms = list(ms)

        def get(self, prop):
            assert prop == cv2.CAP_PROP_POS_MSEC
            return self.ms.pop(0)

    def numbers(ms, fps):
        cap, last, grid, out = Cap(ms), -1, [True], []
        for _ in ms:
            last = _frame_index(cap, fps, last, grid)
            out.append(last)
        return out

    assert numbers([0.0, 33.3333, 66.6667, 133.3333, 166.6667], 30.0) == [0, 1, 2, 4, 5]
    assert numbers([i * 1000.0 / 24.0 for i in range(8)], 30.0) == list(range(8))
    assert numbers([0.0, 40.0, 80.0, float("nan"), 160.0], 25.0) == [0, 1, 2, 3, 4]


def test_a_folder_without_images_says_what_it_holds(tmp_path):
    """Fifth round: a folder of camera folders (cams/cam0, cams/cam1), of HEIC or raw files, and a glob
    matching only folders were all 'holds no image files' / 'no file matches', hint: 'image files are
    recognised by their suffix'."""
    cams = tmp_path / "cams"
    for c in ("cam0", "cam1"):
        (cams / c).mkdir(parents=True)
        (cams / c / "1.png").write_bytes(b"")
    with pytest.raises(InputError) as info:
        expand_inputs([cams])
    assert "holds no image files, only the folder(s) cam0, cam1" in info.value.message
    assert "not those of its subfolders" in info.value.message
    assert f"e.g. {cams / 'cam0'}" in info.value.hint and f"--camera cam0={cams / 'cam0'}" in info.value.hint
    with pytest.raises(InputError) as info:
        expand_inputs([str(cams / "*")])
    assert "matches only folders (cam0, cam1), no image files" in info.value.message
    assert f"'{cams / 'cam0'}/*.png'" in info.value.hint
    phone = tmp_path / "phone"
    phone.mkdir()
    for name in ("IMG_1.HEIC", "IMG_2.heic", "IMG_3.heic", "DSC_4.CR2", "notes"):
        (phone / name).write_bytes(b"")
    with pytest.raises(InputError) as info:
        expand_inputs([phone])
    assert "holds no image files planecal reads: its files are 3 .heic, 1 .cr2, 1 (no suffix)" in info.value.message
    assert "convert" in info.value.hint


def test_a_file_given_twice_is_named_so(tmp_path):
    """Fifth round: an image reached twice (a folder and the file itself, two spellings of its path) was
    refused as 'two images have the same file name ...; rename one of them', a fix that does
    not apply; a video given twice was decoded twice, its views renamed take_frame000000 (as for two
    videos) and the second copy's dropped without a word."""
    import cv2 as _cv2

    img = np.full((40, 60), 128, np.uint8)
    _cv2.imwrite(str(tmp_path / "a.png"), img)
    _cv2.imwrite(str(tmp_path / "b.png"), img)
    (tmp_path / "c.png").symlink_to(tmp_path / "a.png")  # a link is a file of its own name (the Ctrl-C test)
    (tmp_path / "x").mkdir()
    video = write_video(tmp_path / "take.avi", [img] * 3)
    sub = tmp_path / "imgs"
    sub.mkdir()
    _cv2.imwrite(str(sub / "d.png"), img)
    for inputs, words in [
        ([sub, sub / "d.png"], f"the image {sub / 'd.png'} is given twice among the inputs"),
        ([video, video], f"the video {video} is given twice among the inputs"),
        ([tmp_path / "a.png", tmp_path / "x" / ".." / "a.png"],
         f"(as {tmp_path / 'a.png'} and as {tmp_path / 'x' / '..' / 'a.png'})"),
    ]:
        with pytest.raises(InputError) as info:
            FrameSource(inputs)
        assert words in info.value.message and "give each image and video once" in info.value.hint
    assert [f.name for f, _ in FrameSource([tmp_path / "a.png", tmp_path / "b.png", tmp_path / "c.png"])] == \
        ["a.png", "b.png", "c.png"]


def test_a_missing_input_is_named_by_what_it_would_be(tmp_path):
    """Fifth round: a missing video or folder was 'image file take.mp4 does not exist'."""
    for name, words in (("take.mp4", "video"), ("shots", "image, video or folder"), ("a.JPG", "image file")):
        with pytest.raises(InputError, match=re.escape(f"{words} {tmp_path / name} does not exist")):
            expand_inputs([tmp_path / name])


def test_the_frame_rate_of_each_video_is_recorded(tmp_path):
    """A rig pairs its cameras' frames by number, which pairs one instant only where the videos' frame
    rates agree: FrameSource.fps holds each video's rate (for the rig's check; 0 for an image list)."""
    img = np.full((48, 64), 128, np.uint8)
    a = write_video(tmp_path / "a.avi", [img] * 3, fps=10.0)
    b = write_video(tmp_path / "b.avi", [img] * 3, fps=25.0)
    assert FrameSource([a, b]).fps == {a: 10.0, b: 25.0}
    cv2.imwrite(str(tmp_path / "c.png"), img)
    assert FrameSource([tmp_path / "c.png"]).fps == {}


def test_opencv_s_log_is_silenced_and_restored_also_before_opencv_4_13(monkeypatch):
    """``cv2.utils.logging`` is OpenCV 4.13's; 4.8-4.12 (pyproject: opencv-python-headless >= 4.8)
    have ``cv2.getLogLevel``/``cv2.setLogLevel`` instead (every video input failed there with
    ``AttributeError: module 'cv2.utils' has no attribute 'logging'``)."""
    from planecal.sources import _quiet_opencv

    levels = [3]
    monkeypatch.delattr(cv2.utils, "logging", raising=False)
    monkeypatch.setattr(cv2, "getLogLevel", lambda: levels[-1], raising=False)
    monkeypatch.setattr(cv2, "setLogLevel", levels.append, raising=False)
    with _quiet_opencv():
        assert levels == [3, 0]
    assert levels == [3, 0, 3]


def test_the_robust_range_of_a_colour_image_samples_every_channel():
    """Review 8: the sample took every k-th value of the interleaved array, which is one channel only where k is a
    multiple of the channel count (1024 x 1024 x 3): a 16-bit BGR board whose blue channel is flat came out with
    both its square colours clipped to one grey (226)."""
    from planecal.sources import _robust_range

    rng = np.random.default_rng(0)
    yy, xx = np.mgrid[0:1024, 0:1024]
    board = (((xx // 64) + (yy // 64)) % 2).astype(np.uint16)
    img = np.zeros((1024, 1024, 3), np.uint16)
    img[..., 0] = 1000 + rng.integers(0, 50, board.shape)  # blue: dark and flat
    img[..., 1] = img[..., 2] = 2000 + 30000 * board
    lo, hi = _robust_range(img)
    assert lo <= 1001 and hi == 32000.0, (lo, hi)
    g = as_gray8(img)
    assert np.ptp(g[board == 1]) == 0 and np.ptp(g[board == 0]) == 0
    assert int(g[board == 1][0]) - int(g[board == 0][0]) > 150  # the squares far apart, not both one grey
