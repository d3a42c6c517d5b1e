"""Printable targets: SVG and PDF at exact physical scale (``planecal target TARGET -o board.pdf``).

Every kind of target is drawn from its :class:`~planecal.targets.layout.Pattern` (the same
description the simulator renders), centred on the paper, as filled rectangles and circles in
millimetres (SVG: ``viewBox`` in mm with the page size in ``mm``; PDF: points of 1/72 inch, the
PDF's user unit, so ``1 mm = 72 / 25.4 pt``). Below the pattern, in the margin, the target
string and a 100 mm scale bar with 10 mm ticks, to check the printer's scale with a ruler
(print at 100 % / "actual size", never "fit to page").

Orientation on the page: chessboards, circle grids and ChArUco boards with their board X to
the right and Y down the page (as ``CharucoBoard.generateImage`` draws them); AprilGrids with X
to the right and Y up, tag 0 at the bottom left (as Kalibr prints them). Both files are written
by planecal itself (no dependency): the PDF is a minimal PDF 1.4 with one page, one content
stream and the standard Helvetica font.
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path

import numpy as np

from .._errors import InputError
from .._util import atomic_path
from ..observations import BOARD_UNIT_MM
from .layout import target_pattern

__all__ = ["PAPERS", "MAX_PAPER", "paper_size", "printable_format", "page_layout", "write_svg", "write_pdf",
           "write_printable"]

#: Paper sizes (width, height) in mm, portrait.
PAPERS = {"A5": (148.0, 210.0), "A4": (210.0, 297.0), "A3": (297.0, 420.0), "A2": (420.0, 594.0),
          "A1": (594.0, 841.0), "A0": (841.0, 1189.0), "letter": (215.9, 279.4), "legal": (215.9, 355.6),
          "tabloid": (279.4, 431.8)}
_TO_MM = BOARD_UNIT_MM
PRINTER_MARGIN = 8.0  # mm kept free at every edge
FOOTER = 22.0  # mm below the pattern for the target string and the scale bar
SCALE_BAR = 100.0  # mm
#: Largest sheet side (mm) a WIDTHxHEIGHTmm paper may have: grand-format printers take rolls up to
#: about 5 m wide; a side beyond 10 m is a unit slip (metres or micrometres typed as mm), not a sheet.
MAX_PAPER = 10000.0


def paper_size(paper: str) -> tuple[float, float]:
    """A name of :data:`PAPERS` (``"A5"`` .. ``"A0"``, ``"letter"``, ``"legal"``, ``"tabloid"``; any case) or
    ``"WxHmm"`` -> (width, height) mm.

    Raises
    ------
    InputError
        An unknown name; a ``WxHmm`` size that is not positive and finite (``0x0mm``,
        ``nanxnanmm``), or larger than :data:`MAX_PAPER` on a side (a unit slip, no printer's paper).
    """
    if not isinstance(paper, str):
        raise InputError(f"paper must be a paper name or 'WIDTHxHEIGHTmm', got {type(paper).__name__}")
    for k, v in PAPERS.items():
        if paper.strip().lower() == k.lower():
            return v
    m = re.fullmatch(r"\s*(\S+?)\s*[xX]\s*(\S+?)\s*mm\s*", paper)
    try:
        w, h = (float(m[1]), float(m[2])) if m else (None, None)
    except ValueError:
        w = h = None
    if w is None:
        raise InputError(f"unknown paper {paper!r}",
                         hint="use A5, A4, A3, A2, A1, A0, letter, legal, tabloid or WIDTHxHEIGHTmm, e.g. 500x700mm")
    if not (math.isfinite(w) and math.isfinite(h) and w > 0 and h > 0):
        raise InputError(f"paper {paper!r}: the width and height must be positive numbers of millimetres, "
                         f"got {w:g} x {h:g}", hint="give the sheet's size, e.g. 500x700mm")
    if max(w, h) > MAX_PAPER:
        raise InputError(f"paper {paper!r} is {max(w, h):.12g} mm on a side: no printer takes a sheet over "
                         f"{MAX_PAPER:g} mm ({MAX_PAPER / 1000:g} m)",
                         hint="give the size in millimetres, e.g. 500x700mm")
    return w, h


def _larger(need: tuple[float, float], paper: str) -> str:
    """The papers of :data:`PAPERS` that hold ``need`` (mm), smallest first, for the hint of a target that
    does not fit, and ``"WIDTHxHEIGHTmm"``."""
    fits = [k for k, (w, h) in sorted(PAPERS.items(), key=lambda kv: kv[1][0] * kv[1][1])
            if k.lower() != paper.strip().lower()
            and ((need[0] <= w + 1e-9 and need[1] <= h + 1e-9) or (need[0] <= h + 1e-9 and need[1] <= w + 1e-9))]
    least = f"{math.ceil(need[0] - 1e-9):d}x{math.ceil(need[1] - 1e-9):d}mm"
    return ", ".join(f'"{k}"' for k in fits[:2]) + (" or " if fits else "") + f'"WIDTHxHEIGHTmm" of at least {least}'


def printable_format(path: str | os.PathLike) -> str:
    """``"svg"`` or ``"pdf"`` by the suffix of ``path`` (checked before any other work), else :class:`InputError`."""
    suffix = Path(path).suffix.lower()
    if suffix not in (".svg", ".pdf"):
        raise InputError(f"cannot write a printable target as {Path(path).name!r}: the output's suffix picks the "
                         "format, .svg or .pdf", hint="name the output board.svg or board.pdf")
    return suffix[1:]


def page_layout(target, paper: str = "A4"):
    """Where the target goes on the page.

    Returns
    -------
    dict
        ``page`` (W, H) mm (portrait, or landscape if only that fits), ``scale`` mm per board
        unit, ``origin`` page position (mm, y down) of the board point (0, 0), ``flip_y`` (board
        Y up the page), ``pattern`` and ``sheet`` (x0, y0, x1, y1) of the printed (dark) parts on the
        page; at least ``PRINTER_MARGIN`` (8 mm) of white paper surrounds them.

    Raises
    ------
    InputError
        The target has no length unit, or it does not fit the paper (the message gives the size
        needed).
    """
    if target.unit is None:
        raise InputError(f"target {target.spec} has no length unit, so it has no physical size",
                         hint="give the size with a unit, e.g. 30mm")
    scale = _TO_MM[target.unit]
    pat = target_pattern(target)
    x0, y0, x1, y1 = (v * scale for v in pat.extent)  # the dark parts; the white paper is the margin
    w, h = x1 - x0, y1 - y0
    pw, ph = paper_size(paper)
    need = (w + 2 * PRINTER_MARGIN, h + 2 * PRINTER_MARGIN + FOOTER)
    need = (max(need[0], SCALE_BAR + 2 * PRINTER_MARGIN), need[1])
    for page in ((pw, ph), (ph, pw)):
        if need[0] <= page[0] + 1e-9 and need[1] <= page[1] + 1e-9:
            break
    else:
        raise InputError(
            f"target {target.spec} needs {need[0]:.1f} x {need[1]:.1f} mm with margins and scale bar; "
            f"it does not fit on {paper} ({pw:g} x {ph:g} mm)",
            hint=f'choose a larger paper (paper={_larger(need, paper)}) or a smaller target',
        )
    flip = getattr(target, "kind", "") == "aprilgrid"
    left = (page[0] - w) / 2
    top = (page[1] - FOOTER - h) / 2
    ox = left - x0
    oy = top + y1 if flip else top - y0
    return {"page": page, "scale": scale, "origin": (ox, oy), "flip_y": flip, "pattern": pat,
            "sheet": (left, top, left + w, top + h)}


def _shapes(target, paper: str):
    L = page_layout(target, paper)
    s, (ox, oy), flip = L["scale"], L["origin"], L["flip_y"]
    r = L["pattern"].rectangles() * s
    xs = ox + r[:, [0, 2]]
    ys = oy - r[:, [3, 1]] if flip else oy + r[:, [1, 3]]
    rects = np.column_stack([xs[:, 0], ys[:, 0], xs[:, 1] - xs[:, 0], ys[:, 1] - ys[:, 0]])  # x, y(top), w, h
    d = L["pattern"].discs * s
    discs = np.column_stack([ox + d[:, 0], (oy - d[:, 1]) if flip else (oy + d[:, 1]), d[:, 2]])
    return L, rects, discs


FONT_SIZE = 3.5  # mm, the footer's text
_EM_WIDTH = 0.56  # Helvetica's average advance per character, in em (digits 0.556; a safe side estimate)


def _footer(L, target):
    """The scale bar's position (x, y of its top edge) and the footer's lines below it: ``(x_bar, y_bar,
    lines, font size)``, page mm (y down). The target string and the instruction make one line where
    the page's printable width holds it, else two (a narrow sheet cut the target string off at both
    ends); a font smaller than :data:`FONT_SIZE` only where a line alone is still too wide."""
    pw, ph = L["page"]
    y_bar = min(L["sheet"][3] + 8.0, ph - PRINTER_MARGIN - 12.0)
    x_bar = (pw - SCALE_BAR) / 2
    advice = f"print at 100 % (actual size); the bar is {SCALE_BAR:g} mm"
    room = pw - 2 * PRINTER_MARGIN
    one = f"{target.spec}   |   {advice}"
    lines = [one] if _EM_WIDTH * FONT_SIZE * len(one) <= room else [target.spec, advice]
    size = min(FONT_SIZE, room / (_EM_WIDTH * max(len(t) for t in lines)))
    return x_bar, y_bar, lines, size


def _svg(target, paper: str) -> str:
    L, rects, discs = _shapes(target, paper)
    pw, ph = L["page"]
    x_bar, y_bar, lines, size = _footer(L, target)
    out = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{pw:.4f}mm" height="{ph:.4f}mm" '
        f'viewBox="0 0 {pw:.4f} {ph:.4f}">',
        f"<title>{_xml(target.spec)}</title>",
        f'<rect x="0" y="0" width="{pw:.4f}" height="{ph:.4f}" fill="#ffffff"/>',
        '<g fill="#000000" stroke="none">',
    ]
    # All rectangles of the pattern in ONE path: a renderer that anti-aliases (a browser, Inkscape, a
    # board shown on a monitor) fills each element on its own, so rectangles drawn as separate elements
    # leave light seams where they abut (the rows of cells of every ChArUco marker and AprilGrid tag);
    # the subpaths of one path are filled together (nonzero rule: their union), as the PDF's are.
    if len(rects):
        out.append('<path d="' + "".join(f"M{x:.5f} {y:.5f}h{w:.5f}v{h:.5f}h{-w:.5f}z" for x, y, w, h in rects)
                   + '"/>')
    out += [f'<circle cx="{x:.5f}" cy="{y:.5f}" r="{r:.5f}"/>' for x, y, r in discs]
    out.append("</g>")
    bar = [(x_bar, y_bar, SCALE_BAR, 1.5)] + [(x_bar + 10 * k - 0.15, y_bar - 2.5, 0.3, 2.5) for k in range(11)]
    out.append('<path fill="#000000" d="' + "".join(f"M{x:.4f} {y:.4f}h{w:g}v{h:g}h{-w:g}z" for x, y, w, h in bar)
               + '"/>')
    out += [f'<text x="{pw / 2:.4f}" y="{y_bar + 6.5 + 1.3 * size * i:.4f}" font-family="Helvetica, Arial, '
            f'sans-serif" font-size="{size:.4g}" text-anchor="middle" fill="#000000">{_xml(text)}</text>'
            for i, text in enumerate(lines)]
    out.append("</svg>")
    return "\n".join(out) + "\n"


def _xml(s: str) -> str:
    return s.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;").replace('"', "&quot;")


def _pdf(target, paper: str) -> bytes:
    L, rects, discs = _shapes(target, paper)
    pw, ph = L["page"]
    k = 72.0 / 25.4
    x_bar, y_bar, lines, font = _footer(L, target)
    ops = ["0 g"]
    # PDF user space: y up from the bottom of the page, points
    ops += [f"{x * k:.4f} {(ph - y - h) * k:.4f} {w * k:.4f} {h * k:.4f} re" for x, y, w, h in rects]
    if len(rects):
        ops.append("f")
    c = 0.5522847498  # Bezier control distance of a quarter circle
    for x, y, r in discs:
        X, Y, R = x * k, (ph - y) * k, r * k
        ops.append(f"{X + R:.4f} {Y:.4f} m")
        for (ax, ay), (bx, by), (ex, ey) in (
            ((R, c * R), (c * R, R), (0, R)),
            ((-c * R, R), (-R, c * R), (-R, 0)),
            ((-R, -c * R), (-c * R, -R), (0, -R)),
            ((c * R, -R), (R, -c * R), (R, 0)),
        ):
            ops.append(f"{X + ax:.4f} {Y + ay:.4f} {X + bx:.4f} {Y + by:.4f} {X + ex:.4f} {Y + ey:.4f} c")
        ops.append("f")
    ops.append(f"{x_bar * k:.4f} {(ph - y_bar - 1.5) * k:.4f} {SCALE_BAR * k:.4f} {1.5 * k:.4f} re f")
    for i in range(11):
        ops.append(f"{(x_bar + 10 * i - 0.15) * k:.4f} {(ph - y_bar) * k:.4f} {0.3 * k:.4f} {2.5 * k:.4f} re f")
    size = font * k
    for i, text in enumerate(lines):
        width = _EM_WIDTH * size * len(text)
        tx = max(PRINTER_MARGIN * k, (pw * k - width) / 2)
        ops.append(f"BT /F1 {size:.3f} Tf {tx:.4f} {(ph - y_bar - 6.5 - 1.3 * font * i) * k:.4f} Td "
                   f"({_pdf_text(text)}) Tj ET")
    stream = ("\n".join(ops) + "\n").encode("latin-1")
    objs = [
        b"<< /Type /Catalog /Pages 2 0 R >>",
        b"<< /Type /Pages /Kids [3 0 R] /Count 1 >>",
        f"<< /Type /Page /Parent 2 0 R /MediaBox [0 0 {pw * k:.4f} {ph * k:.4f}] "
        f"/Resources << /Font << /F1 5 0 R >> >> /Contents 4 0 R >>".encode(),
        b"<< /Length " + str(len(stream)).encode() + b" >>\nstream\n" + stream + b"endstream",
        b"<< /Type /Font /Subtype /Type1 /BaseFont /Helvetica /Encoding /WinAnsiEncoding >>",
        f"<< /Title ({_pdf_text(target.spec)}) /Producer (planecal) >>".encode(),
    ]
    out = bytearray(b"%PDF-1.4\n%\xe2\xe3\xcf\xd3\n")
    offsets = []
    for i, body in enumerate(objs, 1):
        offsets.append(len(out))
        out += f"{i} 0 obj\n".encode() + body + b"\nendobj\n"
    xref = len(out)
    out += f"xref\n0 {len(objs) + 1}\n0000000000 65535 f \n".encode()
    out += b"".join(f"{o:010d} 00000 n \n".encode() for o in offsets)
    n = len(objs)
    out += f"trailer\n<< /Size {n + 1} /Root 1 0 R /Info {n} 0 R >>\nstartxref\n{xref}\n%%EOF\n".encode()
    return bytes(out)


def _pdf_text(s: str) -> str:
    return s.replace("\\", "\\\\").replace("(", "\\(").replace(")", "\\)")


def write_svg(target, path: str | os.PathLike, *, paper: str = "A4", force: bool = False) -> Path:
    """Write the target as SVG (see the module docstring); atomic, refuses to overwrite unless ``force``."""
    text = _svg(target, paper)
    with atomic_path(path, force=force) as tmp:
        Path(tmp).write_text(text, encoding="utf-8")
    return Path(path)


def write_pdf(target, path: str | os.PathLike, *, paper: str = "A4", force: bool = False) -> Path:
    """Write the target as a one-page PDF (see the module docstring); atomic."""
    data = _pdf(target, paper)
    with atomic_path(path, force=force) as tmp:
        Path(tmp).write_bytes(data)
    return Path(path)


def write_printable(target, path: str | os.PathLike, *, paper: str = "A4", force: bool = False) -> Path:
    """SVG or PDF by the file name's suffix (``.svg``, ``.pdf``)."""
    write = write_svg if printable_format(path) == "svg" else write_pdf
    return write(target, path, paper=paper, force=force)
