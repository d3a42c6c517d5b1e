"""Shared helpers of the benchmark scripts: timing, peak memory, tables, machine description, JSON.

* :func:`time_interleaved` times several callables with repeats, alternating them so that a
  load change on a shared machine affects all of them alike; it reports wall and CPU time
  (:class:`Timing`: all samples, min, median).
* :func:`traced_peak_mb` is the tracemalloc peak of one call (numpy registers its data
  buffers with tracemalloc, so array memory is counted; memory allocated inside C++ libraries
  such as OpenCV is not); :func:`run_worker` runs a script in a fresh interpreter and parses
  the JSON it prints, for resident-set measurements (:func:`max_rss_mb`) that must not be
  disturbed by earlier work in this process.
* :func:`machine_info` describes the machine and the library versions.
* :func:`format_table` renders a plain-text or Markdown table.
* :func:`write_results` writes a JSON file atomically (temporary file + rename).
"""

from __future__ import annotations

import gc
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
import tracemalloc
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from planecal import tune_allocator

# a benchmark times planecal as the planecal command runs it: with its allocator setting
# (planecal._perf; importing planecal alone leaves the allocator at glibc's defaults)
tune_allocator()

__all__ = [
    "Timing",
    "time_interleaved",
    "traced_peak_mb",
    "max_rss_mb",
    "rss_mb",
    "reset_peak_rss",
    "run_worker",
    "machine_info",
    "format_table",
    "write_results",
    "to_jsonable",
]


@dataclass
class Timing:
    """Repeated timings of one callable (seconds).

    Attributes
    ----------
    wall
        Wall-clock time of every repeat (``time.perf_counter``).
    cpu
        CPU time of the process (all threads) of every repeat (``time.process_time``).
    """

    wall: list[float] = field(default_factory=list)
    cpu: list[float] = field(default_factory=list)

    @property
    def min(self) -> float:
        """Smallest wall time: the least disturbed run on a shared machine."""
        return min(self.wall)

    @property
    def median(self) -> float:
        """Median wall time."""
        return statistics.median(self.wall)

    @property
    def cpu_median(self) -> float:
        """Median CPU time (the steadier number when other processes compete for the cores)."""
        return statistics.median(self.cpu)

    def to_dict(self) -> dict[str, Any]:
        return {
            "repeats": len(self.wall),
            "wall_min_s": self.min,
            "wall_median_s": self.median,
            "cpu_median_s": self.cpu_median,
            "wall_s": self.wall,
            "cpu_s": self.cpu,
        }


def time_interleaved(
    fns: dict[str, Callable[[], object]], repeats: int, *, warmup: int = 1
) -> tuple[dict[str, Timing], dict[str, object]]:
    """Time each callable ``repeats`` times, interleaving them (A B A B ... with the order
    reversed on every other round).

    Parameters
    ----------
    fns
        Name -> callable without arguments.
    repeats
        Timed calls per callable (at least 1).
    warmup
        Untimed calls per callable before the first timed one (imports, caches, thread pools).

    Returns
    -------
    timings
        Name -> :class:`Timing`.
    results
        Name -> the return value of the last call.
    """
    if repeats < 1:
        raise ValueError(f"repeats must be at least 1, got {repeats}")
    names = list(fns)
    results: dict[str, object] = {}
    for _ in range(warmup):
        for n in names:
            results[n] = fns[n]()
    timings = {n: Timing() for n in names}
    for k in range(repeats):
        order = names if k % 2 == 0 else names[::-1]
        for n in order:
            gc.collect()
            t0, c0 = time.perf_counter(), time.process_time()
            results[n] = fns[n]()
            t1, c1 = time.perf_counter(), time.process_time()
            timings[n].wall.append(t1 - t0)
            timings[n].cpu.append(c1 - c0)
    return timings, results


def traced_peak_mb(fn: Callable[[], object]) -> tuple[object, float]:
    """Run ``fn()`` under tracemalloc; return its result and the peak traced memory in MB
    (10^6 bytes) above the memory already allocated when the call started."""
    gc.collect()
    was_tracing = tracemalloc.is_tracing()
    if not was_tracing:
        tracemalloc.start()
    tracemalloc.reset_peak()
    base, _ = tracemalloc.get_traced_memory()
    try:
        out = fn()
        _, peak = tracemalloc.get_traced_memory()
    finally:
        if not was_tracing:
            tracemalloc.stop()
    return out, (peak - base) / 1e6


def max_rss_mb() -> float:
    """Peak resident set size of this process so far, MB (``ru_maxrss``; KiB on Linux).

    After :func:`reset_peak_rss` succeeded, the peak since that reset (``VmHWM``).
    """
    status = _proc_status()
    if "VmHWM" in status:
        return status["VmHWM"]
    kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    scale = 1.0 if sys.platform == "darwin" else 1024.0  # macOS reports bytes
    return kib * scale / 1e6


def rss_mb() -> float | None:
    """Current resident set size of this process, MB (``VmRSS``; None where unavailable)."""
    return _proc_status().get("VmRSS")


def reset_peak_rss() -> bool:
    """Reset the kernel's peak-RSS mark of this process to the current RSS (Linux: write 5 to
    ``/proc/self/clear_refs``). Returns False where that is not possible."""
    try:
        with open("/proc/self/clear_refs", "w", encoding="ascii") as f:
            f.write("5")
    except OSError:
        return False
    return True


def _proc_status() -> dict[str, float]:
    """``VmRSS`` and ``VmHWM`` of /proc/self/status in MB (empty off Linux)."""
    out: dict[str, float] = {}
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                key, _, rest = line.partition(":")
                if key in ("VmRSS", "VmHWM"):
                    out[key] = float(rest.split()[0]) * 1024.0 / 1e6  # kB -> MB
    except OSError:
        pass
    return out


def run_worker(args: Sequence[str], *, env: dict[str, str] | None = None, timeout: float = 1800.0) -> dict:
    """Run ``python ARGS...`` in a fresh interpreter and parse the JSON object on the last line
    of its standard output.

    Raises
    ------
    RuntimeError
        If the worker fails or prints no JSON (its standard error is included).
    """
    full_env = dict(os.environ)
    if env:
        full_env.update(env)
    proc = subprocess.run([sys.executable, *args], capture_output=True, text=True, env=full_env, timeout=timeout)
    lines = [ln for ln in proc.stdout.splitlines() if ln.strip()]
    if proc.returncode != 0 or not lines:
        raise RuntimeError(f"worker {' '.join(args)} failed (exit {proc.returncode}):\n{proc.stderr[-2000:]}")
    return json.loads(lines[-1])


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def machine_info() -> dict[str, Any]:
    """CPU model, core counts, load, and the versions of Python and the numeric libraries."""
    import cv2
    import scipy

    import planecal

    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:
        usable = os.cpu_count() or 1
    try:
        load = list(os.getloadavg())
    except OSError:
        load = None
    return {
        "cpu_model": _cpu_model(),
        "logical_cpus": os.cpu_count(),
        "usable_cpus": usable,
        "load_average_1_5_15": load,
        "platform": platform.platform(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "opencv": cv2.__version__,
        "opencv_threads": cv2.getNumThreads(),
        "planecal": planecal.__version__,
        "planecal_git": _git_state(Path(planecal.__file__).resolve().parent),
        "planecal_threads_env": os.environ.get("PLANECAL_THREADS"),
        "openblas_threads_env": os.environ.get("OPENBLAS_NUM_THREADS"),
    }


def _git_state(where: Path) -> dict[str, Any] | None:
    """Commit and uncommitted-change flag of the git checkout holding ``where`` (read-only)."""
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=where, capture_output=True, text=True, timeout=10)
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=where,
                               capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    if head.returncode != 0:
        return None
    return {"commit": head.stdout.strip(), "uncommitted_changes": bool(dirty.stdout.strip())}


def format_table(title: str, headers: Sequence[str], rows: Sequence[Sequence[object]], *,
                 markdown: bool = False) -> str:
    """A table of already formatted cells (anything is turned into ``str``).

    Plain text: columns padded, a rule under the header. Markdown: a GitHub table preceded by
    the title in bold.
    """
    cells = [[str(c) for c in r] for r in rows]
    heads = [str(h) for h in headers]
    if markdown:
        out = [f"**{title}**", "", "| " + " | ".join(heads) + " |", "|" + "|".join("---" for _ in heads) + "|"]
        out += ["| " + " | ".join(r) + " |" for r in cells]
        return "\n".join(out) + "\n"
    widths = [max(len(h), *(len(r[i]) for r in cells)) if cells else len(h) for i, h in enumerate(heads)]
    line = "  ".join(h.ljust(w) for h, w in zip(heads, widths))
    out = [title, line, "-" * len(line)]
    out += ["  ".join(c.rjust(w) for c, w in zip(r, widths)) for r in cells]
    return "\n".join(out) + "\n"


def to_jsonable(obj: Any) -> Any:
    """Nested dicts/lists/tuples with numpy values -> plain Python; non-finite floats -> None."""
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, np.bool_ | bool):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        v = float(obj)
        return v if np.isfinite(v) else None
    if isinstance(obj, Path):
        return str(obj)
    return obj


def write_results(path: str | os.PathLike, payload: dict) -> Path:
    """Write ``payload`` as indented JSON to ``path`` atomically (a reader never sees a partial
    file; a failure leaves the old file in place). Overwrites an existing file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(to_jsonable(payload), indent=1, allow_nan=False) + "\n"
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return path
