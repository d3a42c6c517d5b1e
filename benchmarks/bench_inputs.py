"""Image inputs and detection: 48 MP images, a batch of 100 images on 2 cores, the whole calibrate process.

Issue 9 items 5 and 10 and issue 7 item 5, "Must show". Usage::

    python benchmarks/bench_inputs.py                          # everything (~10 min on 2 cores)
    python benchmarks/bench_inputs.py --parts big,batch        # some parts
    python benchmarks/bench_inputs.py --before /path/to/old/src --json docs/data/bench_inputs.json
    python benchmarks/bench_inputs.py --quick                  # smoke run (smaller images, fewer repeats)

1. **48 MP** (``big``): three 8000 x 6000 images — uniform noise (no board; the acceptance
   check's image), the OpenCV sample ``left01.jpg`` scaled up 12.5 times with ``INTER_CUBIC`` (the
   check's image), and a 9x6 board rendered at 8000 x 6000 with known corners (2 x 2 samples per
   pixel, Gaussian blur 1.5 px, noise 2 grey levels). On each, on one core
   (``cv2.setNumThreads(1)``), in a fresh process: planecal's ``detect`` (the decoded image; no
   file reading) and ``cv2.findChessboardCornersSB`` with ``CALIB_CB_NORMALIZE_IMAGE |
   CALIB_CB_ACCURACY`` (what planecal ran first on the full image before this change), with a
   time limit. Also the whole ``planecal detect FILE.png -j 1`` process (PNG decoding included).
   Accuracy: corner error against the truth (rendered board) and against the scaled corners of
   the original (``left01``).
2. **Batch** (``batch``): 100 images of 1280 x 960 (25 rendered board poses x 4 noise draws, the
   corner grid 11-23 % of the image width, tilts up to 34 deg, blur 0.8 px, noise 2 grey levels,
   vignetting), written as PNG. Whole processes, alternated, 3 repeats: ``planecal detect DIR -j 2``
   (the trees of part 3: this one, its bytecode-cached copy, ``--before``) and a plain OpenCV
   loop (``findChessboardCorners`` with its default flags + ``cornerSubPix``
   11 x 11, the usual tutorial code, one process). Corner RMS error against the truth for both.
3. **End to end** (``e2e``): ``calibrate data/opencv_stereo_chessboard/left*.jpg --target
   chessboard:9x6:30mm -o c.json --force -q``, the whole process, alternated with the plain
   OpenCV script of the acceptance check (``findChessboardCorners`` + ``cornerSubPix`` 11 x 11 +
   ``calibrateCamera``), 5 repeats: planecal from this tree, from ``--before SRC`` (an older
   checkout's ``src``) if given, and from a copy of this tree with its bytecode compiled (this
   machine sets ``PYTHONDONTWRITEBYTECODE=1``, so a source tree without ``__pycache__`` is
   compiled at every start; an installed package is not). ``planecal --version`` and
   ``--help`` likewise. Wall time and CPU time (user + system, worker processes included).

Every planecal command runs as ``python -m planecal`` with ``PYTHONPATH`` set to the tree
measured (the console-script shim of a pyenv installation adds ~0.07 s to every start; the
acceptance check calls that shim).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))
from common import format_table, machine_info, write_results  # noqa: E402

DATA = ROOT / "data" / "opencv_stereo_chessboard"
SRC = ROOT / "src"
TARGET = "chessboard:9x6:30mm"
COLS, ROWS, SQUARE = 9, 6, 30.0

OPENCV_LOOP = """
import glob, json, sys, cv2, numpy as np
out = {}
for f in sorted(glob.glob(sys.argv[1] + "/*.png")):
    g = cv2.imread(f, cv2.IMREAD_GRAYSCALE)
    ok, c = cv2.findChessboardCorners(g, (9, 6))
    if ok:
        c = cv2.cornerSubPix(g, c, (11, 11), (-1, -1), (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 1e-3))
        out[f.rsplit("/", 1)[1]] = c.reshape(-1, 2).tolist()
json.dump(out, open(sys.argv[2], "w"))
"""


# ----------------------------------------------------------------------------- helpers
def run_timed(cmd: list[str], env: dict | None = None, timeout: float | None = None):
    """Run a command; return (wall s, CPU s of it and its children, CompletedProcess or None on timeout)."""
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=timeout)
    except subprocess.TimeoutExpired:
        p = None
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime), p


def planecal_env(src: Path) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(src)
    return env


def board_points() -> np.ndarray:
    j, i = np.meshgrid(np.arange(COLS), np.arange(ROWS))
    return np.stack([j.ravel() * SQUARE, i.ravel() * SQUARE], axis=1).astype(np.float64)


def homography(angles, distance, f, size) -> np.ndarray:
    ax, ay, az = angles
    c, s = np.cos, np.sin
    R = (np.array([[c(ay), 0, s(ay)], [0, 1, 0], [-s(ay), 0, c(ay)]])
         @ np.array([[1, 0, 0], [0, c(ax), -s(ax)], [0, s(ax), c(ax)]])
         @ np.array([[c(az), -s(az), 0], [s(az), c(az), 0], [0, 0, 1]]))
    K = np.array([[f, 0, (size[0] - 1) / 2], [0, f, (size[1] - 1) / 2], [0, 0, 1]])
    centre = np.array([(COLS - 1) * SQUARE / 2, (ROWS - 1) * SQUARE / 2, 0.0])
    t = np.array([0, 0, distance]) - R @ centre
    H = K @ np.c_[R[:, :2], t]
    return H / H[2, 2]


def project(H: np.ndarray, xy: np.ndarray) -> np.ndarray:
    p = np.c_[xy, np.ones(len(xy))] @ H.T
    return p[:, :2] / p[:, 2:]


def render(H: np.ndarray, size, samples: int = 2, dark=35.0, light=215.0, ground=105.0, rows_per_chunk=256):
    """Chessboard through homography ``H`` (board mm -> pixels), ``samples`` x ``samples`` per pixel.

    Pixel (0, 0) covers [-0.5, 0.5]^2; the square outside corner 0 is light (planecal's order);
    one light square of margin, then a mid-grey ground. Rendered in chunks of rows (48 MP fits).
    """
    w, h = size
    Hi = np.linalg.inv(H)
    off = (np.arange(samples) + 0.5) / samples - 0.5
    out = np.empty((h, w), np.float32)
    u = np.arange(w, dtype=np.float64)
    for r0 in range(0, h, rows_per_chunk):
        v = np.arange(r0, min(h, r0 + rows_per_chunk), dtype=np.float64)
        acc = np.zeros((len(v), w))
        for dv in off:
            for du in off:
                uu, vv = np.meshgrid(u + du, v + dv)
                d = Hi[2, 0] * uu + Hi[2, 1] * vv + Hi[2, 2]
                X = (Hi[0, 0] * uu + Hi[0, 1] * vv + Hi[0, 2]) / d / SQUARE
                Y = (Hi[1, 0] * uu + Hi[1, 1] * vv + Hi[1, 2]) / d / SQUARE
                a, b = np.floor(X), np.floor(Y)
                sheet = (a >= -2) & (a <= COLS) & (b >= -2) & (b <= ROWS)
                board = (a >= -1) & (a < COLS) & (b >= -1) & (b < ROWS) & ((a + b) % 2 == 1)
                acc += np.where(board, dark, np.where(sheet, light, ground))
        out[r0:r0 + len(v)] = acc / samples**2
    return out


def finish(img: np.ndarray, rng, blur: float, noise: float, vignette: float = 0.0) -> np.ndarray:
    img = cv2.GaussianBlur(img, (0, 0), blur) if blur > 0 else img
    if vignette:
        h, w = img.shape
        yy, xx = np.mgrid[0:h, 0:w]
        r2 = ((xx - w / 2) ** 2 + (yy - h / 2) ** 2) / (0.25 * (w * w + h * h))
        img = img * (1 - vignette * r2)
    img = img + rng.normal(0.0, noise, img.shape)
    return np.clip(np.round(img), 0, 255).astype(np.uint8)


def matched_error(found: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Per-corner error, the order reversed if that fits better (OpenCV's order follows the image)."""
    e1 = np.linalg.norm(found - truth, axis=1)
    e2 = np.linalg.norm(found[::-1] - truth, axis=1)
    return e1 if e1.mean() <= e2.mean() else e2


# ----------------------------------------------------------------------------- timing worker
def _time_one(tool: str, path: str) -> None:
    """In a fresh process, one core: time one detector on one image file (decoding not timed)."""
    cv2.setNumThreads(1)
    img = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
    if tool == "planecal":
        from planecal.targets import detect

        t0 = time.perf_counter()
        d = detect(img, TARGET)
        dt = time.perf_counter() - t0
        pts = d.points
        method = d.method
    else:
        t0 = time.perf_counter()
        ok, c = cv2.findChessboardCornersSB(img, (COLS, ROWS),
                                            flags=cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_ACCURACY)
        dt = time.perf_counter() - t0
        pts = c.reshape(-1, 2) if ok else None
        method = "findChessboardCornersSB"
    print(json.dumps({"seconds": dt, "points": None if pts is None else np.asarray(pts).tolist(),
                      "method": method}))


def time_detector(tool: str, path: Path, timeout: float) -> dict:
    env = planecal_env(SRC)
    _, _, p = run_timed([sys.executable, __file__, "--_time", tool, str(path)], env=env, timeout=timeout)
    if p is None:
        return {"seconds": None, "timeout": timeout, "points": None}
    if p.returncode != 0:
        raise RuntimeError(p.stderr[-500:])
    return json.loads(p.stdout.strip().splitlines()[-1])


# ----------------------------------------------------------------------------- parts
def part_big(tmp: Path, quick: bool) -> dict:
    size = (2000, 1500) if quick else (8000, 6000)
    scale = size[0] / 640
    timeout = 60 if quick else 300
    rng = np.random.default_rng(0)
    images = {}
    noise = np.random.default_rng(0).integers(0, 256, (size[1], size[0]), dtype=np.uint8)
    images["noise (no board)"] = (noise, None, None)
    src = cv2.imread(str(DATA / "left01.jpg"), cv2.IMREAD_GRAYSCALE)
    up = cv2.resize(src, size, interpolation=cv2.INTER_CUBIC)
    sys.path.insert(0, str(SRC))
    from planecal.targets import detect

    small = detect(src, TARGET).points
    images[f"left01 x {scale:.3g} (board)"] = (up, None, (small + 0.5) * scale - 0.5)
    H = homography((0.45, -0.3, 0.35), 520.0, 1.2 * size[0], size)  # the board ~55 % of the width
    truth = project(H, board_points())
    rendered = finish(render(H, size), rng, blur=1.5, noise=2.0)
    images["rendered board"] = (rendered, truth, None)
    rows = []
    for name, (img, truth_pts, ref_pts) in images.items():
        path = tmp / (name.split()[0] + ".png")
        cv2.imwrite(str(path), img)
        row = {"image": name}
        for tool in ("planecal", "sb"):
            r = time_detector(tool, path, timeout)
            row[f"{tool}_s"] = r["seconds"]
            row[f"{tool}_found"] = r["points"] is not None
            if tool == "planecal":
                row["planecal_method"] = r.get("method")
            for what, ref in (("truth", truth_pts), ("scaled", ref_pts)):
                if ref is not None and r["points"] is not None:
                    e = matched_error(np.asarray(r["points"]), ref)
                    row[f"{tool}_err_{what}"] = [float(np.median(e)), float(e.max())]
        wall, cpu, p = run_timed([sys.executable, "-m", "planecal", "detect", str(path), "--target", TARGET,
                                  "-o", str(tmp / "big.json"), "--force", "-j", "1", "-q"], env=planecal_env(SRC))
        row["cli_wall_s"], row["cli_cpu_s"], row["cli_exit"] = wall, cpu, p.returncode
        rows.append(row)
        print(json.dumps(row), flush=True)
    return {"size": size, "rows": rows}


def planecal_trees(tmp: Path, before: Path | None) -> dict[str, Path]:
    """The planecal source trees to time: this one, a copy of it with its bytecode compiled (this
    machine sets ``PYTHONDONTWRITEBYTECODE=1``: a tree without ``__pycache__`` is compiled at every
    start, an installed package is not), and ``before`` if given. Made once per run."""
    compiled = tmp / "compiled_src"
    if not compiled.exists():
        shutil.copytree(SRC, compiled, ignore=shutil.ignore_patterns("__pycache__"))
        env = dict(os.environ)
        env.pop("PYTHONDONTWRITEBYTECODE", None)
        subprocess.run([sys.executable, "-m", "compileall", "-q", str(compiled)], check=True, env=env)
    trees = {"planecal (this tree)": SRC, "planecal (this tree, bytecode cached)": compiled}
    if before is not None:
        trees["planecal (before)"] = before
    return trees


def part_batch(tmp: Path, quick: bool, before: Path | None = None) -> dict:
    n_poses, n_noise = (5, 2) if quick else (25, 4)
    size = (1280, 960)
    rng = np.random.default_rng(1)
    folder = tmp / "batch"
    folder.mkdir()
    truth = {}
    k = 0
    for _ in range(n_poses):
        angles = (rng.uniform(-0.6, 0.6), rng.uniform(-0.6, 0.6), rng.uniform(-0.5, 0.5))
        distance = rng.uniform(900.0, 1900.0)
        H = homography(angles, distance, 1100.0, size)
        base = render(H, size, samples=2)
        for _ in range(n_noise):
            name = f"view{k:03d}.png"
            cv2.imwrite(str(folder / name), finish(base, rng, blur=0.8, noise=2.0, vignette=0.3))
            truth[name] = project(H, board_points())
            k += 1
    script = tmp / "opencv_loop.py"
    script.write_text(OPENCV_LOOP)
    tools = {}
    for k, (name, src) in enumerate(planecal_trees(tmp, before).items()):
        tools[name.replace("planecal", "planecal -j 2", 1)] = (
            [sys.executable, "-m", "planecal", "detect", str(folder), "--target", TARGET,
             "-o", str(tmp / f"batch{k}.json"), "--force", "-j", "2", "-q"], planecal_env(src))
    tools["OpenCV loop"] = ([sys.executable, str(script), str(folder), str(tmp / "cv.json")], None)
    runs = {n: [] for n in tools}
    cpu = {n: [] for n in tools}
    repeats = 1 if quick else 3
    for _ in range(repeats):
        for name, (cmd, e) in tools.items():
            w, c, p = run_timed(cmd, env=e)
            assert p.returncode == 0, (name, p.stderr[-300:])
            runs[name].append(w)
            cpu[name].append(c)
    found_by = {"OpenCV loop": {n: np.asarray(p) for n, p in json.loads((tmp / "cv.json").read_text()).items()}}
    for k, name in enumerate(tools):
        if name != "OpenCV loop":
            views = json.loads((tmp / f"batch{k}.json").read_text())["views"]
            found_by[name] = {v["name"]: np.asarray(v["image_points"]) for v in views}
    acc = {}
    for tool, found in found_by.items():
        e = np.concatenate([matched_error(found[n], truth[n]) for n in found]) if found else np.zeros(0)
        acc[tool] = {"found": len(found), "rms": float(np.sqrt(np.mean(e**2))), "max": float(e.max())}
    out = {"images": len(truth), "size": size, "wall": runs, "cpu": cpu, "accuracy": acc}
    print(json.dumps(out), flush=True)
    return out


def part_e2e(tmp: Path, quick: bool, before: Path | None) -> dict:
    imgs = sorted(str(p) for p in DATA.glob("left*.jpg"))
    cv_script = tmp / "cv_calibrate.py"
    cv_script.write_text(
        "import glob, sys, cv2, numpy as np\n"
        "imgs = sorted(glob.glob(sys.argv[1]))\n"
        "obj = np.zeros((54, 3), np.float32); obj[:, :2] = np.mgrid[0:9, 0:6].T.reshape(-1, 2) * 30.0\n"
        "O, I = [], []\n"
        "for f in imgs:\n"
        "    g = cv2.imread(f, cv2.IMREAD_GRAYSCALE)\n"
        "    ok, c = cv2.findChessboardCorners(g, (9, 6))\n"
        "    if ok:\n"
        "        c = cv2.cornerSubPix(g, c, (11, 11), (-1, -1), "
        "(cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 1e-3))\n"
        "        O.append(obj); I.append(c)\n"
        "rms, K, d, _, _ = cv2.calibrateCamera(O, I, g.shape[::-1], None, None)\n"
        "print(rms, K[0, 0])\n")
    trees = planecal_trees(tmp, before)
    tools = {name: ([sys.executable, "-m", "planecal", "calibrate", *imgs, "--target", TARGET, "-o",
                     str(tmp / "c.json"), "--force", "-q"], planecal_env(src)) for name, src in trees.items()}
    tools["OpenCV script"] = ([sys.executable, str(cv_script), str(DATA / "left*.jpg")], None)
    repeats = 2 if quick else 5
    wall = {n: [] for n in tools}
    cpu = {n: [] for n in tools}
    rms = {}
    for cmd, e in tools.values():  # warm the file cache
        run_timed(cmd, env=e)
    for _ in range(repeats):
        for name, (cmd, e) in tools.items():
            w, c, p = run_timed(cmd, env=e)
            assert p.returncode == 0, (name, p.stderr[-300:])
            wall[name].append(w)
            cpu[name].append(c)
            if name.startswith("planecal"):
                rms[name] = json.loads((tmp / "c.json").read_text())["rms"]
            else:
                rms[name] = float(p.stdout.split()[0])
    startup = {}
    for flag in ("--version", "--help"):
        for name, src in trees.items():
            ws = [run_timed([sys.executable, "-m", "planecal", flag], env=planecal_env(src))[0] for _ in range(repeats)]
            startup[f"{name} {flag}"] = ws
    out = {"wall": wall, "cpu": cpu, "rms": rms, "startup": startup}
    print(json.dumps(out), flush=True)
    return out


# ----------------------------------------------------------------------------- report
def _fmt(x, unit="s"):
    return "-" if x is None else f"{x:.2f} {unit}"


def markdown(res: dict) -> str:
    lines = []
    if "big" in res:
        rows = []
        for r in res["big"]["rows"]:
            sb = _fmt(r["sb_s"]) if r["sb_s"] is not None else "> time limit"
            err = r.get("planecal_err_truth") or r.get("planecal_err_scaled")
            sberr = r.get("sb_err_truth") or r.get("sb_err_scaled")
            rows.append([r["image"], _fmt(r["planecal_s"]), "yes" if r["planecal_found"] else "no",
                         "-" if err is None else f"{err[0]:.2f} / {err[1]:.2f}", sb,
                         "yes" if r["sb_found"] else "no", "-" if sberr is None else f"{sberr[0]:.2f} / {sberr[1]:.2f}",
                         _fmt(r["cli_wall_s"])])
        lines.append(format_table(f"{res['big']['size'][0]} x {res['big']['size'][1]}, one core",
                                  ["image", "planecal detect", "found", "error median / max px", "SB", "found",
                                   "SB error px", "planecal detect FILE -j 1 (whole process)"], rows, markdown=True))
    if "batch" in res:
        b = res["batch"]
        rows = [[t, f"{min(b['wall'][t]):.2f} / {statistics.median(b['wall'][t]):.2f} s",
                 f"{statistics.median(b['cpu'][t]):.2f} s", b["accuracy"][t]["found"],
                 f"{b['accuracy'][t]['rms']:.3f} / {b['accuracy'][t]['max']:.3f}"] for t in b["wall"]]
        lines.append(format_table(f"{b['images']} images of {b['size'][0]} x {b['size'][1]}, 2 cores",
                                  ["tool", "wall min / median", "CPU median", "boards found",
                                   "corner error RMS / max px"], rows, markdown=True))
    if "e2e" in res:
        e = res["e2e"]
        ref = statistics.median(e["wall"]["OpenCV script"])
        rows = [[t, f"{min(e['wall'][t]):.2f} / {statistics.median(e['wall'][t]):.2f} s",
                 f"{statistics.median(e['wall'][t]) / ref:.2f}", f"{statistics.median(e['cpu'][t]):.2f} s",
                 f"{e['rms'][t]:.3f}"] for t in e["wall"]]
        lines.append(format_table("calibrate left*.jpg, whole process",
                                  ["process", "wall min / median", "ratio to OpenCV (median)", "CPU median",
                                   "calibration RMS px"], rows, markdown=True))
        rows = [[k, f"{min(v):.2f} / {statistics.median(v):.2f} s"] for k, v in e["startup"].items()]
        lines.append(format_table("start-up", ["command", "wall min / median"], rows, markdown=True))
    return "\n\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--parts", default="big,batch,e2e")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--before", type=Path, default=None, help="src folder of an older planecal, for batch and e2e")
    ap.add_argument("--json", type=Path, default=None, help="write the results here")
    ap.add_argument("--_time", nargs=2, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a._time:
        _time_one(*a._time)
        return 0
    parts = [p.strip() for p in a.parts.split(",") if p.strip()]
    res = {"machine": machine_info(), "quick": a.quick}
    with tempfile.TemporaryDirectory(prefix="bench-inputs-") as d:
        tmp = Path(d)
        if "big" in parts:
            res["big"] = part_big(tmp, a.quick)
        if "batch" in parts:
            res["batch"] = part_batch(tmp, a.quick, a.before)
        if "e2e" in parts:
            res["e2e"] = part_e2e(tmp, a.quick, a.before)
    print(markdown(res))
    if a.json:
        write_results(a.json, res)
    return 0


if __name__ == "__main__":
    sys.exit(main())
