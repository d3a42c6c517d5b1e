"""Image sources: image files, folders and videos read as one sequence of frames, and the
worker pool that processes them on all cores.

Every command that reads images (``detect``, ``calibrate``, ``calibrate-rig``) and the Python
API (:func:`planecal.targets.detect_images`) go through this module, so they accept the same
inputs and read them the same way:

* **image files** — any format OpenCV reads; a view is named by the file's base name;
* **folders** — every image file directly inside (by suffix, hidden files skipped), in natural
  order (``img2`` before ``img10``);
* **video files** — anything ``cv2.VideoCapture`` opens (by suffix: :data:`VIDEO_SUFFIXES`);
  frame ``n`` (0-based) is the view ``frame{n:06d}``, e.g. ``frame000123``, so synchronised
  videos of a rig match by frame number; ``every=N`` keeps frames 0, N, 2N, ... With several
  videos in one input list the names are ``{video stem}_frame000123``. A frame's number is its
  position in the video, from its timestamp and the frame rate (``CAP_PROP_POS_MSEC`` x
  ``CAP_PROP_FPS``; OpenCV's ``CAP_PROP_POS_FRAMES`` only counts the frames decoded), so a frame
  the decoder cannot decode does not renumber the later ones; reading goes on after such a
  frame. When the number of frames decoded differs from the number the container announces,
  a warning names the video, both counts and the frames missing by their timestamps (a frame
  the demuxer loses together with its timestamp shifts the numbers of the later frames: only
  the counts can tell that).
* **glob patterns** that the shell did not expand (``'left*.jpg'`` in quotes), in natural order.

Reading (:func:`read_image`): 8-bit grey, EXIF orientation ignored (the pixel grid is the
sensor's). Images of more than 8 bits (16-bit PNG/TIFF, float TIFF) are scaled by the range of
their data (min..max to 0..255), so that 10- or 12-bit data in a 16-bit file keeps all its
levels instead of being cut to its top 8 bits (a 10-bit image would keep only 4 grey levels).
Before anything is decoded, the size the file's header claims is checked against
:func:`max_image_pixels` (default 2**28 = 268 MP, e.g. 16384 x 16384; environment variable
``PLANECAL_MAX_IMAGE_PIXELS``): a file claiming more is skipped like any unreadable file, with a
warning, instead of being decoded. The header is parsed for PNG, JPEG, BMP, GIF, WebP, TIFF,
PNM/PAM/PFM, Sun raster, Radiance HDR, JPEG 2000 (JP2) and AVIF; other formats are decoded
under OpenCV's own limit (2**30 pixels), and any decoder error is a skip with a warning.

Worker pool (:class:`WorkerPool`): the per-frame work runs in ``jobs`` worker processes (default:
every core the process may use; ``jobs=0`` runs it in the calling process). Workers read their
image files themselves; video frames are decoded in the calling process (decoding is
sequential) and sent to the workers. Results come back in input order. The workers ignore
SIGINT: on Ctrl-C (or any exception) the calling process kills them at once, so an interrupt
ends the run within milliseconds even while OpenCV is busy inside a worker (a Python signal
handler cannot run while a C function like ``cv2.findChessboardCorners`` works). Workers use
one OpenCV thread each and, on Linux, die with the calling process.

Layer: below ``geometry``; imports only ``_errors`` and numpy/cv2.
"""

from __future__ import annotations

import contextlib
import glob
import math
import multiprocessing
import multiprocessing.connection
import os
import re
import signal
import struct
import sys
import traceback
import warnings
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from ._errors import InputError

__all__ = [
    "IMAGE_SUFFIXES",
    "VIDEO_SUFFIXES",
    "Frame",
    "FrameSource",
    "WorkerPool",
    "WorkerDied",
    "as_gray8",
    "expand_inputs",
    "frame_name",
    "header_size",
    "max_image_pixels",
    "natural_key",
    "open_inputs",
    "read_image",
    "resolve_jobs",
    "tiff_pages",
]

#: File suffixes taken as images when a folder is expanded (OpenCV's image codecs).
IMAGE_SUFFIXES = frozenset(
    ".jpg .jpeg .jpe .jfif .png .bmp .dib .tif .tiff .webp .pbm .pgm .ppm .pxm .pnm .pam .pfm "
    ".sr .ras .hdr .pic .jp2 .avif .gif .exr".split()
)
#: File suffixes read as videos through ``cv2.VideoCapture``.
VIDEO_SUFFIXES = frozenset(
    ".mp4 .m4v .avi .mkv .mov .webm .mpg .mpeg .mts .m2ts .ts .wmv .flv .ogv .3gp .mjpeg .mjpg .y4m".split()
)
_DEFAULT_MAX_PIXELS = 2**28


# ----------------------------------------------------------------------------- names and lists
def natural_key(text: str) -> tuple:
    """Sort key ordering embedded numbers by value: ``img2`` < ``img10`` (case-insensitive)."""
    parts = re.split(r"(\d+)", text)
    return tuple(int(p) if i % 2 else p.lower() for i, p in enumerate(parts)), text


def frame_name(index: int, video: Path | None = None) -> str:
    """View name of frame ``index`` of a video: ``frame000123`` (``{stem}_frame000123`` if ``video``)."""
    base = f"frame{index:06d}"
    return base if video is None else f"{video.stem}_{base}"


def _is_video(path: Path) -> bool:
    return path.suffix.lower() in VIDEO_SUFFIXES


def _folder_images(folder: Path) -> list[Path]:
    try:
        entries = list(folder.iterdir())
    except OSError as exc:
        raise InputError(f"folder {folder} cannot be read ({exc.strerror or exc})") from None
    files = [p for p in entries if p.suffix.lower() in IMAGE_SUFFIXES and not p.name.startswith(".") and p.is_file()]
    if not files:
        raise _no_images(folder, entries)
    return sorted(files, key=lambda p: natural_key(p.name))


def _names(paths: list[Path], n: int = 3) -> str:
    return ", ".join(p.name for p in paths[:n]) + (f", ... ({len(paths)} in all)" if len(paths) > n else "")


def _no_images(folder: Path, entries: list[Path]) -> InputError:
    """Why a folder gives no image: it holds videos, only subfolders (a rig's camera folders), or files
    of suffixes OpenCV does not read (.heic, raw files), or nothing."""
    visible = sorted((p for p in entries if not p.name.startswith(".")), key=lambda p: natural_key(p.name))
    videos = [p for p in visible if _is_video(p) and p.is_file()]
    if videos:
        return InputError(f"folder {folder} holds no image files", hint=f"pass the video file itself, e.g. {videos[0]}")
    subs = [p for p in visible if p.is_dir()]
    if subs:
        return InputError(
            f"folder {folder} holds no image files, only the folder(s) {_names(subs)}: the images directly inside a "
            "folder are read, not those of its subfolders",
            hint=f"give the folder of the images, e.g. {subs[0]} (a rig: one --camera NAME=FOLDER per camera, e.g. "
                 f"--camera {subs[0].name}={subs[0]})")
    others: dict[str, int] = {}
    for p in visible:
        if p.is_file():
            others[p.suffix.lower() or "(no suffix)"] = others.get(p.suffix.lower() or "(no suffix)", 0) + 1
    if others:
        common = sorted(others.items(), key=lambda kv: -kv[1])[:3]
        return InputError(
            f"folder {folder} holds no image files planecal reads: its files are "
            + ", ".join(f"{n} {k}" for k, n in common) + (", ..." if len(others) > 3 else ""),
            hint="images are read in OpenCV's formats, recognised by their suffix (.jpg, .png, .tif, .bmp, .webp, "
                 "...); convert the others (raw and HEIC files) to PNG or 16-bit TIFF")
    return InputError(f"folder {folder} holds no image files (it is empty)",
                      hint="image files are recognised by their suffix (.jpg, .png, .tif, .bmp, .webp, ...)")


def expand_inputs(inputs: Sequence[str | os.PathLike] | str | os.PathLike) -> list[Path]:
    """Image and video files of ``inputs``: files as given, folders expanded, globs expanded.

    Raises
    ------
    InputError
        No input, a path that does not exist, a glob that matches nothing, a folder without
        image files.
    """
    if isinstance(inputs, str | os.PathLike):
        inputs = [inputs]
    out: list[Path] = []
    for item in inputs:
        p = Path(item)
        if p.is_dir():
            out += _folder_images(p)
        elif p.is_file():
            out.append(p)
        elif any(ch in str(item) for ch in "*?["):
            matches = sorted((Path(m) for m in glob.glob(str(item))), key=lambda q: natural_key(str(q)))
            files = [m for m in matches if m.is_file()]
            if not files:
                folders = [m for m in matches if m.is_dir()]
                if folders:
                    raise InputError(f"{str(item)!r} matches only folders ({_names(folders)}), no image files",
                                     hint=f"give a pattern of the images, e.g. '{folders[0]}/*.png', or a folder")
                raise InputError(f"no file matches {str(item)!r}")
            out += files
        elif p.exists():
            raise InputError(f"{p} is not a regular file (a device, FIFO or socket)")
        else:
            what = ("video" if _is_video(p) else "image file" if p.suffix.lower() in IMAGE_SUFFIXES
                    else "image, video or folder")
            raise InputError(f"{what} {p} does not exist")
    if not out:
        raise InputError("no image files given", hint="pass the images, e.g. images/*.jpg, a folder or a video")
    return out


# ----------------------------------------------------------------------------- image headers
def max_image_pixels() -> int:
    """Largest image (width x height) that is decoded: ``PLANECAL_MAX_IMAGE_PIXELS`` or 2**28."""
    try:
        n = int(os.environ.get("PLANECAL_MAX_IMAGE_PIXELS", _DEFAULT_MAX_PIXELS))
    except ValueError:
        return _DEFAULT_MAX_PIXELS
    return n if n > 0 else _DEFAULT_MAX_PIXELS


def _png(b: bytes):
    if b[:8] == b"\x89PNG\r\n\x1a\n" and b[12:16] == b"IHDR" and len(b) >= 24:
        return struct.unpack(">II", b[16:24])
    return None


def _jpeg(b: bytes):
    if b[:2] != b"\xff\xd8":
        return None
    i, n = 2, len(b)
    while i + 4 <= n:
        if b[i] != 0xFF:
            return None
        marker = b[i + 1]
        if marker == 0xFF:  # fill byte
            i += 1
            continue
        if marker in (0x01, 0xD8) or 0xD0 <= marker <= 0xD7:  # no length
            i += 2
            continue
        (length,) = struct.unpack(">H", b[i + 2 : i + 4])
        if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):
            if i + 9 > n:
                return None
            h, w = struct.unpack(">HH", b[i + 5 : i + 9])
            return w, h
        if marker in (0xD9, 0xDA):  # end of image / start of scan before any frame header
            return None
        i += 2 + length
    return None


def _bmp(b: bytes):
    if b[:2] != b"BM" or len(b) < 26:
        return None
    (size,) = struct.unpack("<I", b[14:18])
    if size == 12:
        return struct.unpack("<HH", b[18:22])
    w, h = struct.unpack("<ii", b[18:26])
    return abs(w), abs(h)


def _gif(b: bytes):
    if b[:6] in (b"GIF87a", b"GIF89a") and len(b) >= 10:
        return struct.unpack("<HH", b[6:10])
    return None


def _webp(b: bytes):
    if b[:4] != b"RIFF" or b[8:12] != b"WEBP" or len(b) < 30:
        return None
    kind = b[12:16]
    if kind == b"VP8X":
        w = int.from_bytes(b[24:27], "little") + 1
        h = int.from_bytes(b[27:30], "little") + 1
        return w, h
    if kind == b"VP8L" and b[20] == 0x2F:
        bits = int.from_bytes(b[21:25], "little")
        return (bits & 0x3FFF) + 1, ((bits >> 14) & 0x3FFF) + 1
    if kind == b"VP8 " and b[23:26] == b"\x9d\x01\x2a":
        w, h = struct.unpack("<HH", b[26:30])
        return w & 0x3FFF, h & 0x3FFF
    return None


def _tiff(b: bytes):
    if b[:4] == b"II*\x00":
        e = "<"
    elif b[:4] == b"MM\x00*":
        e = ">"
    else:
        return None
    (off,) = struct.unpack(e + "I", b[4:8])
    if off + 2 > len(b):
        return None
    (count,) = struct.unpack(e + "H", b[off : off + 2])
    dims = {}
    for k in range(count):
        p = off + 2 + 12 * k
        if p + 12 > len(b):
            break
        tag, typ = struct.unpack(e + "HH", b[p : p + 4])
        if tag in (256, 257):
            val = struct.unpack(e + ("H" if typ == 3 else "I"), b[p + 8 : p + (10 if typ == 3 else 12)])[0]
            dims[tag] = val
    if 256 in dims and 257 in dims:
        return dims[256], dims[257]
    return None


def _pnm(b: bytes):
    if len(b) < 3 or b[0:1] != b"P":
        return None
    kind = b[1:2]
    head = b[:4096].decode("latin-1")
    if kind == b"7":  # PAM
        w = re.search(r"\bWIDTH\s+(\d+)", head)
        h = re.search(r"\bHEIGHT\s+(\d+)", head)
        return (int(w.group(1)), int(h.group(1))) if w and h else None
    if kind not in (b"1", b"2", b"3", b"4", b"5", b"6", b"F", b"f"):
        return None
    text = re.sub(r"#[^\n]*", " ", head[2:])
    nums = re.findall(r"\S+", text)[:2]
    if len(nums) == 2 and all(n.isdigit() for n in nums):
        return int(nums[0]), int(nums[1])
    return None


def _sunras(b: bytes):
    if b[:4] == b"\x59\xa6\x6a\x95" and len(b) >= 12:
        return struct.unpack(">II", b[4:12])
    return None


def _hdr(b: bytes):
    if not (b.startswith(b"#?RADIANCE") or b.startswith(b"#?RGBE")):
        return None
    m = re.search(rb"\n([-+])Y (\d+) ([-+])X (\d+)", b[:8192])
    return (int(m.group(4)), int(m.group(2))) if m else None


def _box_search(b: bytes):
    """JPEG 2000 (``ihdr`` box: height, width) and AVIF/HEIF (``ispe`` box: width, height)."""
    if b[4:8] == b"jP  ":
        k = b.find(b"ihdr", 0, 65536)
        if k > 0 and k + 12 <= len(b):
            h, w = struct.unpack(">II", b[k + 4 : k + 12])
            return w, h
    if b[4:8] == b"ftyp" and b[8:12] in (b"avif", b"avis", b"heic", b"mif1", b"msf1"):
        k = b.find(b"ispe", 0, 65536)
        if k > 0 and k + 16 <= len(b):
            return struct.unpack(">II", b[k + 8 : k + 16])
    return None


def tiff_pages(data) -> int:
    """Number of full-resolution images (pages) in a TIFF file's bytes ``data``; 0 if it is no
    (classic) TIFF. Reduced-resolution pages (thumbnails, pyramid levels: ``NewSubfileType`` bit
    0) and transparency masks (bit 2) are not counted; the chain of image directories is followed
    until it ends, leaves the file or loops."""
    b = memoryview(data).cast("B")
    if bytes(b[:4]) == b"II*\x00":
        e = "<"
    elif bytes(b[:4]) == b"MM\x00*":
        e = ">"
    else:
        return 0
    if len(b) < 8:
        return 0
    n, seen = 0, set()
    (off,) = struct.unpack_from(e + "I", b, 4)
    while off and off not in seen and off + 2 <= len(b):
        seen.add(off)
        (count,) = struct.unpack_from(e + "H", b, off)
        end = off + 2 + 12 * count
        if end + 4 > len(b):
            return max(n, 1)
        kind = 0
        for k in range(count):
            tag, typ = struct.unpack_from(e + "HH", b, off + 2 + 12 * k)
            if tag == 254:
                kind = struct.unpack_from(e + ("H" if typ == 3 else "I"), b, off + 2 + 12 * k + 8)[0]
                break
        n += not (kind & 0b101)
        (off,) = struct.unpack_from(e + "I", b, end)
    return n


_HEADERS = (_png, _jpeg, _bmp, _gif, _webp, _tiff, _pnm, _sunras, _hdr, _box_search)


def header_size(data: bytes) -> tuple[int, int] | None:
    """``(width, height)`` claimed by an image file's header, or None if the format is not parsed.

    ``data`` is the file's bytes (the whole file, or at least its first 64 KB).
    """
    for parse in _HEADERS:
        try:
            wh = parse(data)
        except (struct.error, IndexError, ValueError):
            wh = None
        if wh is not None:
            return int(wh[0]), int(wh[1])
    return None


# ----------------------------------------------------------------------------- pixels
def as_gray8(image: Any) -> np.ndarray:
    """An image array as contiguous 8-bit grey.

    (H, W), (H, W, 1), (H, W, 3) BGR or (H, W, 4) BGRA; 8-bit images are used as they are,
    other numeric types (16-bit, float) are scaled from their :func:`_robust_range` (the 0.1 and 99.9
    percentiles of their values) to 0..255, the values beyond clipped: one hot pixel does not squeeze
    the board into a few grey levels.

    Raises
    ------
    InputError
        Not a numeric array of one of these shapes, smaller than 8 pixels, or with non-finite
        values.
    """
    if not isinstance(image, np.ndarray):
        raise InputError(f"image must be a numpy array, got {type(image).__name__}")
    if image.dtype == bool or not np.issubdtype(image.dtype, np.number) or np.iscomplexobj(image):
        raise InputError(f"image must be numeric, got dtype {image.dtype}")
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[:, :, 0]
    if image.ndim == 3 and image.shape[2] in (3, 4):
        image = _to_uint8(image)
        code = cv2.COLOR_BGR2GRAY if image.shape[2] == 3 else cv2.COLOR_BGRA2GRAY
        image = cv2.cvtColor(np.ascontiguousarray(image), code)
    if image.ndim != 2:
        raise InputError(f"image must be (H, W) grey or (H, W, 3) BGR, got shape {image.shape}")
    if min(image.shape) < 8:
        raise InputError(f"image of shape {image.shape} is too small")
    return np.ascontiguousarray(_to_uint8(image))


#: The share of pixels at each end of the data's range that :func:`_to_uint8` clips (0.1 %): a hot pixel,
#: a specular highlight or a dead pixel does not set the scale of the whole image.
CLIP_PERCENT = 0.1
#: Pixels sampled (evenly, every k-th) to find the clipping levels of a large image.
_RANGE_SAMPLES = 1 << 20


def _robust_range(image: np.ndarray) -> tuple[float, float]:
    """``(lo, hi)``: the :data:`CLIP_PERCENT` and ``100 - CLIP_PERCENT`` percentiles of the pixel values.

    Taken over every pixel of an image up to about a megapixel, over an even sample of about one megapixel
    (every k-th pixel, all its channels) of a larger one: a percentile of a million samples is within a few
    hundredths of a percent of the image's own (no sort or copy of a 48 MP image). The sample steps over
    pixels, not values: every k-th value of an interleaved (H, W, C) array is one channel only where k is a
    multiple of C (a 16-bit BGR board of 1024 x 1024 then had both its colours clipped to one grey). If the
    two percentiles coincide (a flat image but for a few pixels), the data's min..max.
    """
    flat = image.reshape(-1)
    pixels = image.reshape(image.shape[0] * image.shape[1], -1) if image.ndim == 3 else flat[:, None]
    sample = pixels[:: max(1, len(pixels) // _RANGE_SAMPLES)]
    lo, hi = (float(v) for v in np.percentile(sample, [CLIP_PERCENT, 100.0 - CLIP_PERCENT]))
    if hi <= lo:
        lo, hi = float(flat.min()), float(flat.max())
    return lo, hi


def _to_uint8(image: np.ndarray) -> np.ndarray:
    """8-bit copy scaled from the data's :func:`_robust_range` to 0..255, clipped (8-bit input unchanged)."""
    if image.dtype == np.uint8:
        return image
    if np.issubdtype(image.dtype, np.floating) and not np.isfinite(image).all():
        raise InputError("image has non-finite pixel values")
    a = np.ascontiguousarray(image)
    lo, hi = _robust_range(a)  # the channels share one range
    scale = 255.0 / (hi - lo) if hi > lo else 0.0
    if a.dtype in (np.uint16, np.int16, np.int8, np.int32, np.float32, np.float64):
        # OpenCV's saturating scale-and-shift: one pass, rounded and clipped, no float64 copy of a 48 MP image
        flat = a.reshape(a.shape[0], -1)
        return cv2.addWeighted(flat, scale, flat, 0.0, -lo * scale, dtype=cv2.CV_8U).reshape(a.shape)
    return np.clip(np.round((a.astype(np.float64) - lo) * scale), 0, 255).astype(np.uint8)


#: True in a worker process of :class:`WorkerPool` (one thread: its stderr may be redirected briefly).
_IN_WORKER = False


@contextlib.contextmanager
def _decoder_stderr_off():
    """In a worker process, file descriptor 2 to the null device while the block runs.

    The image codecs print their own lines on a bad file (libpng's ``libpng error: PNG input
    buffer is incomplete``) before :func:`read_image` reports the file as a skip; the line is
    noise beside planecal's warning. A file descriptor is the process's, so this is done only
    in a worker (which runs one task at a time in one thread); in the calling process (jobs=0,
    an application's threads) the codecs' lines are left alone.
    """
    if not _IN_WORKER:
        yield
        return
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError, AttributeError):
        yield
        return
    try:
        null = os.open(os.devnull, os.O_WRONLY)
        try:
            os.dup2(null, 2)
        finally:
            os.close(null)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


def read_image(path: str | os.PathLike, max_pixels: int | None = None) -> tuple[np.ndarray | None, str | None]:
    """Read an image file as 8-bit grey (EXIF orientation ignored), or return why it cannot be.

    Returns
    -------
    (image, None) or (None, problem)
        ``image`` (H, W) uint8; ``problem`` a phrase to follow the file name, e.g. ``"is not a
        readable image (corrupt or unsupported format)"``. Never raises for a bad file.
    """
    limit = max_image_pixels() if max_pixels is None else int(max_pixels)
    try:
        data = np.fromfile(path, dtype=np.uint8)
    except (OSError, MemoryError) as exc:
        return None, f"cannot be read ({getattr(exc, 'strerror', None) or exc})"
    if data.size == 0:
        return None, "is an empty file"
    wh = header_size(data[:65536].tobytes())
    if wh is not None and wh[0] * wh[1] > limit:
        return None, (f"claims {wh[0]}x{wh[1]} pixels in its header, more than the limit of {limit / 1e6:.3g} MP "
                      f"(PLANECAL_MAX_IMAGE_PIXELS)")
    pages = tiff_pages(data) if data[:2].tobytes() in (b"II", b"MM") else 0
    if pages > 1:  # (a stack of views: one of them taken as the image would drop the others unseen)
        return None, (f"is a TIFF of {pages} pages, and planecal reads one image per file (save each page as a file "
                      "of its own, e.g. with tiffsplit or ImageMagick's convert IN.tif page%02d.png)")
    try:
        with _decoder_stderr_off():
            img = cv2.imdecode(data, cv2.IMREAD_GRAYSCALE | cv2.IMREAD_ANYDEPTH | cv2.IMREAD_IGNORE_ORIENTATION)
    except (cv2.error, MemoryError) as exc:
        return None, f"is not a readable image ({str(exc).strip().splitlines()[-1][:80]})"
    if img is None or img.size == 0:
        return None, "is not a readable image (corrupt or unsupported format)"
    if img.shape[0] * img.shape[1] > limit:
        return None, f"is {img.shape[1]}x{img.shape[0]} pixels, more than the limit of {limit / 1e6:.3g} MP"
    try:
        return as_gray8(img), None
    except InputError as exc:
        return None, f"is not usable ({exc.message})"


# ----------------------------------------------------------------------------- frames
@dataclass(frozen=True)
class Frame:
    """One view to process.

    Attributes
    ----------
    name
        View name: the image file's base name, or ``frame000123`` for frame 123 of a video.
    path
        The image file, or the video file.
    index
        Frame number in the video (0-based, from the frame's timestamp; see the module
        docstring), or None for an image file.
    """

    name: str
    path: Path
    index: int | None = None


@contextlib.contextmanager
def _quiet_opencv():
    """OpenCV's and FFmpeg's own log lines off while a video is opened or read."""
    os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")  # read by OpenCV when FFmpeg is first used
    log = getattr(cv2.utils, "logging", None)  # OpenCV >= 4.13; before, cv2.getLogLevel/setLogLevel (silent = 0)
    get, set_, silent = (log.getLogLevel, log.setLogLevel, log.LOG_LEVEL_SILENT) if log is not None else (
        cv2.getLogLevel, cv2.setLogLevel, 0)
    level = get()
    set_(silent)
    try:
        yield
    finally:
        set_(level)


#: Failed reads in a row after which a video is taken to end (OpenCV's reader stops at a frame it
#: cannot decode, though the frames after it may decode; every failed read already skips packets).
_MAX_FAILED_READS = 4


def _frame_index(cap: cv2.VideoCapture, fps: float, last: int, grid: list[bool]) -> int:
    """Number of the frame just grabbed: its timestamp times the frame rate, if that is a whole
    number (within a quarter frame) after ``last``; else ``last + 1`` (no timestamp, variable rate).

    ``grid[0]``: every timestamp so far fell on the frame grid. The first that does not (a
    variable-rate video, or one whose announced rate is not its own: 24 fps frames in a 30 fps
    container fall 0.25 frames off it) ends the numbering by timestamps for the rest of the video,
    which then counts frames: else rounding such timestamps would skip numbers and call frames lost.
    """
    if fps > 0 and grid[0]:
        x = cap.get(cv2.CAP_PROP_POS_MSEC) * fps / 1000.0
        if x == x and abs(x) < 2**53:  # (NaN, infinite)
            k = round(x)
            if k > last and abs(x - k) < 0.25:
                return int(k)
        grid[0] = False
    return last + 1


def _numbers(values: list[int]) -> str:
    return ", ".join(map(str, values[:10])) + (f", ... ({len(values)} in all)" if len(values) > 10 else "")


def _loss_message(path: Path, announced: int, decoded: int, missing: list[int]) -> str | None:
    """The warning about frames a video lost, or None if it lost none."""
    if missing and (announced in (0, decoded + len(missing))):
        return (f"video {path}: frame(s) {_numbers(missing)} could not be decoded ({decoded} of "
                f"{decoded + len(missing)} frames); the other frames keep their numbers (from their timestamps)")
    if announced and decoded < announced:
        gaps = f", frame(s) {_numbers(missing)} missing by their timestamps" if missing else ""
        return (f"video {path}: {decoded} of the {announced} frames its container announces could be decoded{gaps} "
                "(the file is damaged or truncated): the frames after a lost one may be numbered too low, and a rig "
                f"pairs its cameras' frames by number (check the file: ffmpeg -v error -i {path} -f null -)")
    if announced and decoded > announced:
        return f"video {path}: {decoded} frames decoded, its container announces {announced}"
    return None


def _open_video(path: Path, limit: int) -> tuple[cv2.VideoCapture, int]:
    """An opened capture and its announced frame count (0 if unknown); InputError if unusable."""
    with _quiet_opencv():
        cap = cv2.VideoCapture(str(path))
        if not cap.isOpened():
            raise InputError(
                f"video {path} cannot be opened (not a video, corrupt, or a codec this OpenCV build lacks)",
                hint="convert it, e.g. ffmpeg -i IN -c:v mjpeg OUT.avi, or extract the frames as images",
            )
        w = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH))
        h = int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
        n = int(max(cap.get(cv2.CAP_PROP_FRAME_COUNT), 0))
    if w * h > limit:
        cap.release()
        raise InputError(f"video {path} has {w}x{h} frames, more than the limit of {limit / 1e6:.3g} MP",
                         hint="raise PLANECAL_MAX_IMAGE_PIXELS")
    return cap, n


class FrameSource:
    """The frames of a list of inputs (see the module docstring), in order.

    Iterating yields ``(frame, payload)``: ``payload`` is the image file's path (to be read
    with :func:`read_image`, typically by a worker) or a video frame already decoded to 8-bit
    grey. Videos are opened when the source is built (so that one that cannot be opened is
    an error before any work) and decoded lazily.

    Parameters
    ----------
    inputs
        Image files, folders, video files or glob patterns; or another :class:`FrameSource`, whose
        files and videos' headers (frame rates, counts) are taken over without opening the videos
        again (``every`` and ``warn`` are this call's).
    every
        Keep every ``every``-th frame of each video (1 = all).
    warn
        ``warn(message)`` when a video lost frames (see the module docstring; default
        :func:`warnings.warn`), once the video is read.

    Attributes
    ----------
    paths
        The files (images and videos) in order.
    estimate
        Number of frames, exact for images, from the container's frame count for videos.
    lost
        ``(frame, reason)`` for each frame to be kept (``every``) that a video lost, as far as
        the timestamps tell (filled as the videos are read).
    fps
        Frame rate of each video as its container states it (``CAP_PROP_FPS``; 0 if unknown): frame
        numbers pair the same instants of two videos only where their rates agree.
    frame_counts
        Number of frames of each video (the container's count, checked against its last frame).
    """

    def __init__(self, inputs: Sequence[str | os.PathLike] | str | os.PathLike, *, every: int = 1,
                 warn: Callable[[str], None] | None = None) -> None:
        if isinstance(every, bool) or not isinstance(every, int | np.integer) or every < 1:
            raise InputError(f"every must be a positive integer (the frame step of videos), got {every!r}",
                             hint="every=1 keeps every frame, every=10 every tenth")
        self.every = int(every)
        given = inputs if isinstance(inputs, FrameSource) else None  # its files, its videos' headers read
        self.paths = list(given.paths) if given is not None else expand_inputs(inputs)
        self._limit = max_image_pixels()
        videos = [p for p in self.paths if _is_video(p)]
        self._prefix = len(videos) > 1
        self._counts: dict[Path, int] = {}
        self.fps: dict[Path, float] = {}
        self.frame_counts = self._counts
        for v in videos:
            if given is not None:
                self._counts[v], self.fps[v] = given._counts[v], given.fps[v]
                continue
            cap, n = _open_video(v, self._limit)
            rate = float(cap.get(cv2.CAP_PROP_FPS) or 0.0)
            cap.release()
            self._counts[v] = n
            self.fps[v] = rate if math.isfinite(rate) and rate > 0 else 0.0
        self.estimate = sum(
            -(-self._counts[p] // self.every) if p in self._counts else 1 for p in self.paths
        )
        self.has_video = bool(videos)
        self.video_frames: dict[Path, int] = {}  # frames kept, per video, once decoded
        self.lost: list[tuple[Frame, str]] = []
        self._warn = warn if warn is not None else (lambda msg: warnings.warn(msg, UserWarning, stacklevel=3))
        self._check_names()

    def _check_names(self) -> None:
        files: dict[Path, Path] = {}
        for p in self.paths:  # one path reached twice: a folder or glob and the file itself, a name given twice
            key = Path(os.path.abspath(p))  # (not resolve(): links to one file are files of their own names)
            if key in files:
                same = "" if files[key] == p else f" (as {files[key]} and as {p})"
                raise InputError(
                    f"the {'video' if _is_video(p) else 'image'} {p} is given twice among the inputs{same}",
                    hint="give each image and video once (a folder and a glob stand for the files in them); a "
                         "view given twice would count twice in the calibration")
            files[key] = p
        seen: dict[str, Path] = {}
        for p in self.paths:
            if p in self._counts:
                continue
            if p.name in seen:
                raise InputError(
                    f"two images have the same file name {p.name!r}: {seen[p.name]} and {p}",
                    hint="views are named by file name; rename one of them",
                )
            seen[p.name] = p
        if self._prefix:
            stems: dict[str, Path] = {}
            for v in self._counts:
                if v.stem in stems:
                    raise InputError(
                        f"two videos have the same file name stem {v.stem!r}: {stems[v.stem]} and {v}",
                        hint=f"their frames are named {v.stem}_frame000123; rename one of them",
                    )
                stems[v.stem] = v
        for v in self._counts:  # an image named like a video frame's view (a suffix-less file frame000003)
            pattern = re.compile((re.escape(f"{v.stem}_") if self._prefix else "") + r"frame(\d{6,})")  # (frame_name)
            for name, p in seen.items():
                m = pattern.fullmatch(name)
                if m:
                    raise InputError(
                        f"the image {p} and frame {int(m.group(1))} of the video {v} would both be the view {name!r}",
                        hint="views are named by file name and frame number; rename the image (e.g. give it a "
                             "suffix such as .png)",
                    )

    def __iter__(self) -> Iterator[tuple[Frame, Any]]:
        for p in self.paths:
            if p in self._counts:
                yield from self._video(p)
            else:
                yield Frame(p.name, p, None), p

    def _video(self, path: Path) -> Iterator[tuple[Frame, np.ndarray]]:
        cap, announced = _open_video(path, self._limit)
        fps = float(cap.get(cv2.CAP_PROP_FPS) or 0.0)
        kept = decoded = failed = 0
        last = -1
        grid = [True]  # the timestamps fall on the frame grid (_frame_index)
        missing: list[int] = []
        try:
            while True:
                with _quiet_opencv():
                    ok = cap.grab()
                if not ok:  # the end, or a frame that cannot be decoded: the next ones may
                    failed += 1
                    if announced and decoded + len(missing) < announced and failed < _MAX_FAILED_READS:
                        continue
                    break
                failed = 0
                index = _frame_index(cap, fps, last, grid)
                missing += range(last + 1, index)
                decoded += 1
                last = index
                if index % self.every:
                    continue
                with _quiet_opencv():
                    ok, frame = cap.retrieve()
                if not ok or frame is None:
                    decoded -= 1
                    missing.append(index)
                    continue
                kept += 1
                yield Frame(frame_name(index, path if self._prefix else None), path, index), as_gray8(frame)
        finally:
            cap.release()
            self.video_frames[path] = kept
        missing.sort()
        self.lost += [(Frame(frame_name(k, path if self._prefix else None), path, k),
                       "could not be decoded (the video lost it)") for k in missing if k % self.every == 0]
        message = _loss_message(path, announced, decoded, missing)
        if message is not None:
            self._warn(message)
        if kept == 0:
            raise InputError(f"video {path} has no frame that can be decoded",
                             hint="check the file plays, or convert it (e.g. ffmpeg -i IN -c:v mjpeg OUT.avi)")


def open_inputs(inputs, *, every: int = 1, warn: Callable[[str], None] | None = None) -> FrameSource:
    """:class:`FrameSource` of ``inputs`` (see there)."""
    return FrameSource(inputs, every=every, warn=warn)


# ----------------------------------------------------------------------------- worker pool
def resolve_jobs(jobs: int | None) -> int:
    """Number of worker processes: ``None`` -> every core this process may use; 0 -> in-process.

    Raises
    ------
    InputError
        ``jobs`` negative or not an integer.
    """
    if jobs is None:
        try:
            return max(1, len(os.sched_getaffinity(0)))
        except (AttributeError, OSError):
            return max(1, os.cpu_count() or 1)
    if isinstance(jobs, bool) or not isinstance(jobs, int | np.integer) or jobs < 0:
        raise InputError(f"jobs must be a non-negative integer (0 = no worker processes), got {jobs!r}")
    return int(jobs)


class WorkerDied(RuntimeError):
    """A worker process ended while it processed an item (killed, out of memory, crash)."""


class _RemoteTraceback(Exception):
    def __init__(self, tb: str) -> None:
        super().__init__(tb)
        self.tb = tb

    def __str__(self) -> str:
        return self.tb


def _pack_exception(exc: BaseException) -> tuple:
    import pickle

    tb = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
    state = (type(exc), exc.args, dict(getattr(exc, "__dict__", {})))
    try:
        pickle.loads(pickle.dumps(state))
    except Exception:
        state = (RuntimeError, (f"{type(exc).__name__}: {exc}",), {})
    return (*state, tb)


def _unpack_exception(packed: tuple) -> BaseException:
    cls, args, state, tb = packed
    exc = cls.__new__(cls, *args)
    exc.args = args
    exc.__dict__.update(state)
    exc.__cause__ = _RemoteTraceback(tb)
    return exc


def _die_with_parent() -> None:
    """Linux: the kernel sends SIGKILL to this process when its parent ends."""
    if not sys.platform.startswith("linux"):
        return
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _worker_main(fn: Callable[[Any], Any], conn) -> None:
    global _IN_WORKER
    _IN_WORKER = True
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides; it kills us on Ctrl-C
    _die_with_parent()
    if cv2.getNumThreads() != 1:  # spawned workers (forked ones inherit the parent's setting, 1)
        cv2.setNumThreads(1)
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        if msg is None:
            return
        idx, payload = msg
        try:
            out = (idx, True, fn(payload))
        except BaseException as exc:  # noqa: BLE001  (sent to the parent, raised there)
            out = (idx, False, _pack_exception(exc))
        try:
            conn.send(out)
        except (OSError, ValueError):
            return


def _context():
    methods = multiprocessing.get_all_start_methods()
    # fork: a worker starts in milliseconds with numpy and OpenCV already loaded (spawn would
    # import them again in every worker, ~0.2 s); elsewhere (macOS, Windows) spawn
    return multiprocessing.get_context("fork" if "fork" in methods and sys.platform.startswith("linux") else "spawn")


class _Worker:
    __slots__ = ("process", "conn", "task")

    def __init__(self, process, conn) -> None:
        self.process, self.conn, self.task = process, conn, None


class WorkerPool:
    """Run ``fn(payload)`` over a sequence of payloads in worker processes, results in order.

    Use as a context manager; leaving the block (normally, by an exception or by Ctrl-C)
    ends every worker::

        with WorkerPool(fn, jobs=4) as pool:
            for ok, value in pool.map(payloads):
                ...

    Parameters
    ----------
    fn
        Picklable callable (a module-level function or a ``functools.partial`` of one).
    jobs
        Worker processes (see :func:`resolve_jobs`); 0 runs ``fn`` in the calling process (as
        does any ``jobs`` inside a daemonic process, which may not start processes). Workers are
        started as payloads arrive, never more than there are payloads.
    window
        Most payloads handed out but not yet returned in order (bounds memory for videos);
        default ``2 jobs + 2``.
    """

    def __init__(self, fn: Callable[[Any], Any], jobs: int | None = None, *, window: int | None = None) -> None:
        self.fn = fn
        self.jobs = resolve_jobs(jobs)
        if self.jobs and multiprocessing.current_process().daemon:
            self.jobs = 0  # a daemonic process (e.g. a pool worker) may not start processes: work in place
        self.window = window or 2 * self.jobs + 2
        self._workers: list[_Worker] = []
        self._ctx = _context() if self.jobs else None
        self._cv_threads: int | None = None

    def __enter__(self) -> WorkerPool:
        return self

    def __exit__(self, *exc) -> None:
        self.close(kill=exc[0] is not None)

    def _start(self) -> _Worker:
        if self._cv_threads is None:
            # No OpenCV worker thread may exist when we fork: a child inherits a thread pool whose
            # threads are gone, and its first parallel call or cv2.setNumThreads (which destroys
            # condition variables the lost threads wait on) blocks for ever. With one thread
            # OpenCV joins its pool; the setting is restored when the pool closes.
            self._cv_threads = cv2.getNumThreads()
            cv2.setNumThreads(1)
        parent, child = self._ctx.Pipe(duplex=True)
        p = self._ctx.Process(target=_worker_main, args=(self.fn, child), daemon=True, name="planecal-worker")
        p.start()
        child.close()
        w = _Worker(p, parent)
        self._workers.append(w)
        return w

    def map(self, payloads: Iterable[Any]) -> Iterator[tuple[bool, Any]]:
        """Yield ``(True, fn(payload))`` or ``(False, exception)`` for every payload, in order.

        An exception raised by ``fn`` is returned (with the worker's traceback as its
        ``__cause__``), not raised; a worker that dies yields ``(False, WorkerDied(...))``.
        """
        if not self.jobs:
            for payload in payloads:
                try:
                    yield True, self.fn(payload)
                except Exception as exc:  # noqa: BLE001  (returned, as from a worker)
                    yield False, exc
            return
        it = iter(payloads)
        done: dict[int, tuple[bool, Any]] = {}
        submitted = emitted = 0
        exhausted = False
        while True:
            while not exhausted and submitted - emitted < self.window:
                idle = [w for w in self._workers if w.task is None]
                if not idle and len(self._workers) >= self.jobs:
                    break
                try:
                    payload = next(it)
                except StopIteration:
                    exhausted = True
                    break
                w = idle[0] if idle else self._start()
                w.conn.send((submitted, payload))
                w.task = submitted
                submitted += 1
            while emitted in done:
                yield done.pop(emitted)
                emitted += 1
            if exhausted and emitted == submitted:
                return
            busy = [w for w in self._workers if w.task is not None]
            if not busy:
                continue
            ready = multiprocessing.connection.wait([w.conn for w in busy] + [w.process.sentinel for w in busy])
            for w in busy:
                if w.conn in ready or (w.process.sentinel in ready and w.conn.poll()):
                    try:
                        idx, ok, value = w.conn.recv()
                    except (EOFError, OSError):
                        self._died(w, done)
                        continue
                    done[idx] = (True, value) if ok else (False, _unpack_exception(value))
                    w.task = None
                elif w.process.sentinel in ready:
                    self._died(w, done)

    def _died(self, w: _Worker, done: dict) -> None:
        w.process.join(0.1)
        code = w.process.exitcode
        how = f"killed by signal {-code}" if code is not None and code < 0 else f"exit code {code}"
        done[w.task] = (False, WorkerDied(f"the worker process ended ({how}; out of memory?)"))
        w.conn.close()
        self._workers.remove(w)

    def close(self, kill: bool = False) -> None:
        """End the workers: ask them to stop (or kill them at once with ``kill``)."""
        for w in self._workers:
            if not kill and w.task is None:
                with contextlib.suppress(OSError, ValueError):
                    w.conn.send(None)
            else:
                with contextlib.suppress(OSError, AttributeError):
                    w.process.kill()
        for w in self._workers:
            w.process.join(1.0)
            if w.process.is_alive():
                w.process.kill()
                w.process.join(1.0)
            w.conn.close()
        self._workers = []
        if self._cv_threads is not None:
            cv2.setNumThreads(self._cv_threads)
            self._cv_threads = None
