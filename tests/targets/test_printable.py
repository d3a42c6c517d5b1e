"""Printable targets: rasterise the written SVG / PDF, detect the board, recover the scale to 0.1 %."""

from __future__ import annotations

import re

import cv2
import numpy as np
import pytest

from planecal._errors import InputError
from planecal.geometry.homography import estimate_homographies
from planecal.targets import detect, parse_target
from planecal.targets.printable import page_layout, write_printable

PX_PER_MM = 8.0
SHIFT = 8  # cv2.fillPoly sub-pixel bits


def _fill(img, polys):
    if polys:
        pts = [np.round(np.asarray(p) * PX_PER_MM * (1 << SHIFT) - 0.5 * (1 << SHIFT)).astype(np.int32) for p in polys]
        cv2.fillPoly(img, pts, 0, lineType=cv2.LINE_AA, shift=SHIFT)


def raster_svg(path):
    """A rasteriser of the SVG planecal writes (rect and circle elements in mm)."""
    text = path.read_text()
    w, h = (float(x) for x in re.search(r'viewBox="0 0 ([0-9.]+) ([0-9.]+)"', text).groups())
    img = np.full((int(round(h * PX_PER_MM)), int(round(w * PX_PER_MM))), 255, np.uint8)
    polys = []
    for x, y, rw, rh in re.findall(r'<rect x="([-0-9.]+)" y="([-0-9.]+)" width="([0-9.]+)" height="([0-9.]+)"/>', text):
        x, y, rw, rh = map(float, (x, y, rw, rh))
        if rw >= w - 1e-6:
            continue  # the white page
        polys.append([[x, y], [x + rw, y], [x + rw, y + rh], [x, y + rh]])
    for d in re.findall(r'<path [^>]*d="([^"]*)"', text):  # rectangles as subpaths M x y h w v h h -w z
        for x, y, rw, rh in re.findall(r"M([-0-9.]+) ([-0-9.]+)h([-0-9.]+)v([-0-9.]+)h[-0-9.]+z", d):
            x, y, rw, rh = map(float, (x, y, rw, rh))
            polys.append([[x, y], [x + rw, y], [x + rw, y + rh], [x, y + rh]])
    th = np.linspace(0, 2 * np.pi, 96, endpoint=False)
    for cx, cy, r in re.findall(r'<circle cx="([-0-9.]+)" cy="([-0-9.]+)" r="([0-9.]+)"/>', text):
        cx, cy, r = map(float, (cx, cy, r))
        polys.append(np.c_[cx + r * np.cos(th), cy + r * np.sin(th)])
    _fill(img, polys)
    return img


def raster_pdf(path):
    """A rasteriser of the PDF planecal writes (its content stream: re, m/c paths, f; points)."""
    data = path.read_bytes()
    W, H = (float(x) for x in re.search(rb"/MediaBox \[0 0 ([0-9.]+) ([0-9.]+)\]", data).groups())
    stream = re.search(rb"stream\n(.*?)endstream", data, re.S).group(1).decode("latin-1")
    k = 25.4 / 72.0
    img = np.full((int(round(H * k * PX_PER_MM)), int(round(W * k * PX_PER_MM))), 255, np.uint8)
    polys, cur = [], []
    for line in stream.splitlines():
        tok = line.split()
        if not tok or line.startswith("BT"):
            continue
        if tok[-1] == "re" or (len(tok) == 6 and tok[-2] == "re"):
            x, y, w, h = map(float, tok[:4])
            polys.append([[x, y], [x + w, y], [x + w, y + h], [x, y + h]])
        elif tok[-1] == "m":
            cur = [tuple(map(float, tok[:2]))]
        elif tok[-1] == "c":
            x0, y0 = cur[-1]
            c = list(map(float, tok[:6]))
            t = np.linspace(0, 1, 17)[1:, None]
            P = np.array([[x0, y0], c[0:2], c[2:4], c[4:6]])
            cur += list(map(tuple, (1 - t) ** 3 * P[0] + 3 * (1 - t) ** 2 * t * P[1] + 3 * (1 - t) * t**2 * P[2]
                             + t**3 * P[3]))
        elif tok[-1] == "f" and cur:
            polys.append(cur)
            cur = []
    polys = [[(x * k, (H - y) * k) for x, y in p] for p in polys]
    _fill(img, polys)
    return img


@pytest.mark.parametrize("spec", ["chessboard:9x6:20mm", "charuco:5x7:25mm:18mm:DICT_5X5_100",
                                  "aprilgrid:4x5:30mm:0.3", "acircles:4x11:12mm"])
@pytest.mark.parametrize("fmt", ["svg", "pdf"])
def test_printed_board_has_exact_scale(tmp_path, spec, fmt):
    t = parse_target(spec)
    out = tmp_path / f"board.{fmt}"
    write_printable(t, out, paper="A4")
    img = (raster_svg if fmt == "svg" else raster_pdf)(out)
    img = cv2.GaussianBlur(img, (0, 0), 1.0)
    d = detect(img, t)
    assert d.found, d.reason
    ids = np.arange(t.n_points) if d.ids is None else d.ids
    assert len(ids) == t.n_points  # the whole board
    fit = estimate_homographies(t.object_points()[ids, :2], d.points, refine=False)
    Hm = fit.H[0] if fit.H.ndim == 3 else fit.H
    A = Hm[:2, :2] / Hm[2, 2]
    sv = np.linalg.svd(A, compute_uv=False)
    assert abs(Hm[2, 0]) + abs(Hm[2, 1]) < 1e-6 * np.abs(A).max()  # an affine map: no perspective
    np.testing.assert_allclose(sv, PX_PER_MM, rtol=1e-3)  # the printed unit is 1 mm, to 0.1 %
    if t.kind == "aprilgrid":
        assert np.linalg.det(A) < 0  # Kalibr's Y runs up the page
    else:
        assert np.linalg.det(A) > 0


def test_does_not_fit_is_an_error_and_nothing_is_written(tmp_path):
    t = parse_target("chessboard:9x6:50mm")
    out = tmp_path / "board.pdf"
    with pytest.raises(InputError, match="does not fit on A4"):
        write_printable(t, out, paper="A4")
    assert not out.exists()
    assert page_layout(t, "A2")["page"] == (594.0, 420.0)  # landscape A2 holds it
    with pytest.raises(InputError, match="no length unit"):
        page_layout(parse_target("chessboard:9x6:50"), "A4")


def test_paper_sizes_are_positive_finite_and_of_a_sheet():
    from planecal.targets.printable import MAX_PAPER, paper_size, printable_format

    assert paper_size("a3") == (297.0, 420.0) and paper_size(" 500 x 700.5mm ") == (500.0, 700.5)
    assert paper_size("1.5e3x2e3mm") == (1500.0, 2000.0)
    assert paper_size(f"{MAX_PAPER:g}x{MAX_PAPER:g}mm") == (MAX_PAPER, MAX_PAPER)
    for paper in ("0x0mm", "-5x300mm", "nanx300mm", "300xinfmm"):
        with pytest.raises(InputError, match="must be positive numbers of millimetres"):
            paper_size(paper)
    with pytest.raises(InputError, match=r"is 10100 mm on a side: no printer takes a sheet over 10000 mm \(10 m\)"):
        paper_size(f"{MAX_PAPER * 1.01:g}x300mm")
    for paper in ("A9", "300x300", "axbmm", "300x300cm"):
        with pytest.raises(InputError, match="unknown paper"):
            paper_size(paper)
    with pytest.raises(InputError, match="paper must be"):
        paper_size(None)
    assert printable_format("b.SVG") == "svg" and printable_format("x/b.pdf") == "pdf"
    with pytest.raises(InputError, match=r"\.svg or \.pdf"):
        printable_format("board.xyz")


@pytest.mark.parametrize("spec", ["aprilgrid:3x3:20mm:0.3", "charuco:4x4:20mm:15mm:DICT_4X4_50"])
def test_svg_has_no_seams_in_a_browser(tmp_path, spec):
    """Fifth round: the cells of every AprilGrid tag and ChArUco marker were separate <rect> elements, and an
    anti-aliasing renderer fills each on its own: in Chromium's raster of an AprilGrid, light lines (grey
    levels up to 63) crossed the black border of every tag where two rows of cells abut. Drawn as one path,
    every pixel whose footprint lies inside the black parts is black."""
    import shutil
    import subprocess

    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        pytest.skip("no chromium here (apt-get install -y chromium)")
    from planecal.targets.printable import _shapes

    t = parse_target(spec)
    paper = "120x130mm"
    out = tmp_path / "board.svg"
    write_printable(t, out, paper=paper)
    text = out.read_text()
    assert text.count("<path") == 2 and text.count("<rect") == 1  # the pattern, the scale bar; the white page
    ppm = 96 / 25.4  # CSS pixels per mm: Chromium shows the SVG at its size in mm
    W, H = round(120 * ppm), round(130 * ppm)
    png = tmp_path / "board.png"
    subprocess.run([exe, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars", f"--window-size={W},{H}",
                    f"--user-data-dir={tmp_path / 'profile'}", f"--screenshot={png}", out.resolve().as_uri()],
                   capture_output=True, timeout=120, check=False)
    img = cv2.imread(str(png), cv2.IMREAD_GRAYSCALE)
    assert img is not None, "chromium wrote no screenshot"
    _, rects, _ = _shapes(t, paper)
    S = 8  # the black parts (the union of the rectangles) on an S x S finer grid
    fine = np.zeros((img.shape[0] * S, img.shape[1] * S), bool)
    for x, y, w, h in rects * ppm * S:
        fine[int(np.floor(y)):int(np.ceil(y + h)), int(np.floor(x)):int(np.ceil(x + w))] = True
    ink = fine.reshape(img.shape[0], S, img.shape[1], S).all(axis=(1, 3))  # pixels wholly inside them
    inside = cv2.erode(ink.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)  # a pixel from their edges
    assert inside.sum() > 1000
    assert img[inside].max() <= 8, np.unique(img[inside])


def test_papers_of_the_a_series_and_tabloid():
    """Fifth round: Kalibr's own AprilGrid (april_6x6_80x80cm) is printed on A0, which was an 'unknown paper'."""
    from planecal.targets.printable import paper_size

    assert [paper_size(p) for p in ("A0", "a1", "A5", "Tabloid")] == [(841.0, 1189.0), (594.0, 841.0), (148.0, 210.0),
                                                                      (279.4, 431.8)]
    assert page_layout(parse_target("aprilgrid:6x6:88mm:0.3"), "A0")["page"] == (841.0, 1189.0)


@pytest.mark.parametrize("fmt", ["svg", "pdf"])
def test_the_footer_keeps_the_target_string_on_a_narrow_sheet(tmp_path, fmt):
    """Fifth round: the footer was one line, 'TARGET | print at 100 % ...' (about 150 mm), centred on the
    page: on a sheet narrower than that both ends were cut off, the target string among them. It is now two
    lines there, each within the sheet's printable width (Helvetica's advance is at most 0.556 em for the
    characters of a target string)."""
    from planecal.targets.printable import PRINTER_MARGIN

    spec = "charuco:4x4:20mm:15mm:DICT_4X4_50"
    out = tmp_path / f"b.{fmt}"
    write_printable(parse_target(spec), out, paper="120x130mm")
    if fmt == "svg":
        found = re.findall(r'font-size="([0-9.]+)"[^>]*>([^<]*)</text>', out.read_text())
        lines = [(float(size), text) for size, text in found]
    else:
        found = re.findall(rb"BT /F1 ([0-9.]+) Tf [0-9.]+ [0-9.]+ Td \((.*?)\) Tj ET", out.read_bytes())
        lines = [(float(size) * 25.4 / 72, text.decode().replace("\\(", "(").replace("\\)", ")"))
                 for size, text in found]
    assert [t for _, t in lines] == [spec, "print at 100 % (actual size); the bar is 100 mm"]
    for size, text in lines:
        assert 0.56 * size * len(text) <= 120 - 2 * PRINTER_MARGIN + 1e-9
    # on A4 the two stay one line
    write_printable(parse_target(spec), out, paper="A4", force=True)
    assert out.read_bytes().count(b"print at 100 %") == 1 and out.read_bytes().count(spec.encode()) >= 1
