"""``planecal batch MANIFEST -o DIR``: calibrate many cameras and rigs, each as its own task.

    planecal batch fleet.toml -o results/                # in this process
    planecal batch fleet.toml -o results/ --workers 8    # a local Dask cluster
    planecal batch fleet.toml -o results/ --scheduler tcp://10.0.0.5:8786

The manifest (TOML, or YAML; docs/user_guide.md, "Batches") lists ``[[camera]]`` and ``[[rig]]`` entries
with their inputs, target and model options, under the names and with the meaning of the
options of ``planecal calibrate`` and ``planecal calibrate-rig``; ``[defaults]`` applies to every
entry. Each entry is calibrated as one task (:mod:`planecal.sim.executor`); its result is
written atomically to ``DIR/NAME.json`` as soon as it comes back, and ``DIR/summary.csv`` lists
every entry (status, RMS, key parameters, sigma, warnings, time). A failing entry is recorded
with its message and does not stop the others; an entry whose result exists is skipped unless
``--force``, so an interrupted batch resumes. The summary is written when the run ends, also when
it is interrupted (the previous run's is removed while entries run); an entry that fails or does
not finish has its earlier ``NAME.json`` renamed ``NAME.json.old``, so that the next run does it
again; a ``NAME.json`` that is not a result of the entry's kind is replaced only with ``--force``.

The manifest is TOML, or YAML when its name ends in ``.yaml``/``.yml`` (issue 13 asks for both): one
reader (:func:`read_manifest`) takes the parsed keys of either, so both have the same keys and
checks. TOML is the documented form: it is strictly typed (no YAML-style ``no`` -> false or
``1e3`` -> text surprises in camera names and options), its parser is in the standard library
from Python 3.11 (``tomllib``) and is the ``tomli`` package on 3.10 (the same code, a dependency of
planecal only there). YAML is read by pyyaml's safe loader (a dependency already), with a key
given twice refused as TOML refuses it (pyyaml would keep the last silently); its values become
the options' text as TOML's do, and the same checks refuse what is not an option's value.
"""

from __future__ import annotations

import argparse
import contextlib
import glob
import io
import os
import re
import sys
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

from .._errors import FileFormatError, InputError, OutputExistsError, PlanecalError
from .main import _setup_calibrate, command
from .progress import Progress
from .rig import _setup as _setup_rig
from .simulate import add_executor_options, cli_executor

__all__ = ["Entry", "read_manifest", "run_entry", "SUMMARY_COLUMNS", "EXIT_SOME_FAILED"]

#: Columns of ``DIR/summary.csv``.
SUMMARY_COLUMNS = ("name", "kind", "status", "rms_px", "sigma0_px", "views", "fx", "fy", "cx", "cy", "sigma_fx",
                   "sigma_fy", "sigma_cx", "sigma_cy", "warnings", "message", "time_s", "output")
#: Exit status when some entries failed (the others are written; see summary.csv).
EXIT_SOME_FAILED = 4

_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")
# argparse destinations that are not manifest keys (output handling, and the inputs, given otherwise)
_NOT_KEYS = {"inputs", "output", "force", "quiet", "observations", "camera", "save_observations", "help"}


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are :class:`InputError` (the manifest's, not the command line's)."""

    def error(self, message):
        raise InputError(message)


def _parser(kind: str) -> _Parser:
    p = _Parser(prog=f"manifest {kind}", add_help=False)
    (_setup_calibrate if kind == "camera" else _setup_rig)(p)
    return p


def _option_actions(p: argparse.ArgumentParser) -> dict[str, list[argparse.Action]]:
    """The command's flags by manifest key (its ``dest``; ``--skew``/``--no-skew`` share one)."""
    out: dict[str, list[argparse.Action]] = {}
    for a in p._actions:
        if a.dest not in _NOT_KEYS and a.option_strings:
            out.setdefault(a.dest, []).append(a)
    return out


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


_WORDS: dict[str, tuple[re.Pattern, dict]] = {}
#: keys whose values are names (parameters, a camera): a word after their flag is its value
_NAME_VALUED = ("fix", "reference")
#: words that follow a flag as prose, never as its value (``lower --min-views to 3``)
_PROSE = frozenset("a an and as at by for from has have if in is it of on only or that the to when which with".split())


def manifest_words(text: str, kind: str) -> str:
    """``text`` (a message of the command's option checks) with its flags as the manifest's keys.

    ``--loss huber`` -> ``loss = "huber"`` (a value of the flag's choices), ``--refine-board SIGMA``
    -> ``refine_board = SIGMA`` (its metavar), ``--every 2`` -> ``every = 2``, ``--target
    chessboard:9x6:30mm`` -> ``target = "chessboard:9x6:30mm"`` (a value with a digit or ``:``),
    ``--no-skew`` -> ``skew = false``, any other ``--flag`` -> its key (``drop --loss-scale`` ->
    ``drop loss_scale``); argparse's ``argument --loss: ...`` -> ``loss: ...``.
    """
    if kind not in _WORDS:
        flags = {o: (key, act) for key, acts in _option_actions(_parser(kind)).items() for act in acts
                 for o in act.option_strings}
        flags |= {"-j/--jobs": flags["--jobs"]}
        alt = "|".join(re.escape(f) for f in sorted(flags, key=len, reverse=True))
        # (a value ends at a space, ';', ')', ', ' or ': ': a comma without a space is inside it, k1,k2)
        _WORDS[kind] = (re.compile(rf"(?:argument )?(?<![\w-])({alt})(?![\w-])"
                                   rf"(?: ([^\s;)]+?)(?=,\s|,?$|\.\s|\.?$|[\s;)]|:\s|:?$))?"), flags)
    pattern, flags = _WORDS[kind]
    if kind == "rig":  # the rig's cameras: --camera NAME=INPUT on the command line, cameras = {...} here
        text = re.sub(r"(?<![\w-])--camera ([\w.-]+)=(\S+?)(?=,\s|,?$|[\s;)])",
                      lambda m: f'cameras = {{ {m[1]} = "{m[2].strip(chr(39))}" }}', text)
        text = re.sub(r"(?<![\w-])--camera ([\w.-]+):", r"cameras.\1:", text)
        text = re.sub(r"(?<![\w-])--camera(?![\w-])", "cameras", text)

    def sub(m: re.Match) -> str:
        key, act = flags[m.group(1)]
        value = m.group(2)
        if isinstance(act, argparse._StoreConstAction):
            word = f"{key} = {'true' if act.const is True else 'false'}"
            return word + (f" {value}" if value else "")
        if value is None:
            return key
        if (act.choices and value in act.choices) or value in ("auto", "none"):  # (values, never prose)
            return f'{key} = "{value}"'
        text = act.type in (None, str) and re.search(r"[\d:=]", value) and not _is_number(value)
        if isinstance(act, argparse._AppendAction) and (value == act.metavar or text):
            return f'{key} = ["{value}"]'  # (a list in the manifest: one item per flag given)
        if value == act.metavar or (_is_number(value) and act.type not in (None, str)):
            return f"{key} = {value}"
        if text or ("," in value or key in _NAME_VALUED) and value.lower() not in _PROSE:
            # (a list, cx,cy, or a name, reference right: a value, not prose; a quoted name, 'nope', unquoted)
            return f'{key} = "{value[1:-1] if len(value) > 1 and value[0] == value[-1] == chr(39) else value}"'
        return f"{key} {value}"

    # a remedy that applies to the whole entry: in a manifest, not "on the command line"
    text = re.sub(r"\(it holds every camera's (\w+) on the command line\)",
                  r"(it holds every camera's \1 of the entry)", text)
    return pattern.sub(sub, text)


def manifest_text(text: str, kind: str) -> str:
    """A message or warning of the commands or the solvers in the manifest's words: the API's words
    first as the command line spells them (:func:`planecal.cli.main.cli_text`: ``model='auto'`` ->
    ``--model auto``), then those flags as the manifest's keys (:func:`manifest_words`)."""
    from .main import cli_text

    return manifest_words(cli_text(text), kind)


def _in_manifest_words(exc: PlanecalError, kind: str, where: str | None = None) -> PlanecalError:
    """``exc`` with its flags as manifest keys (:func:`manifest_text`), prefixed ``manifest WHERE: ``."""
    exc.message = (f"manifest {where}: " if where else "") + manifest_text(exc.message, kind)
    exc.hint = manifest_text(exc.hint, kind) if exc.hint else exc.hint
    exc.args = (exc.message,)
    return exc


#: Manifest keys of each entry kind besides the command's options.
_OWN_KEYS = {"camera": ("name", "inputs"), "rig": ("name", "cameras", "observations")}


@dataclass
class Entry:
    """One camera or rig of a manifest, ready to run (picklable).

    Attributes
    ----------
    kind
        ``"camera"`` or ``"rig"``.
    name
        Unique name, also the result's file name ``NAME.json``.
    inputs
        Camera: images, folders, videos or one observations file (paths or glob patterns,
        relative to the manifest's folder). Rig: ``NAME=PATTERN`` per camera, or one rig
        observations file.
    args
        The options, parsed as ``planecal calibrate`` / ``calibrate-rig`` parses its flags.
    """

    kind: str
    name: str
    inputs: list[str]
    args: argparse.Namespace
    rig_observations: str | None = None
    warnings: list[str] = field(default_factory=list)


def _where(kind: str, k: int, raw: dict) -> str:
    name = raw.get("name")
    return f"[[{kind}]] {name!r}" if isinstance(name, str) else f"[[{kind}]] number {k + 1}"


def _argv(where: str, opts: dict, actions: dict[str, list[argparse.Action]]) -> list[str]:
    argv: list[str] = []
    for key, val in opts.items():
        acts = actions[key]
        if all(isinstance(a, argparse._StoreConstAction) for a in acts):  # switches (store_true is one)
            if not isinstance(val, bool):
                raise InputError(f"manifest {where}: {key} must be true or false, got {val!r}")
            argv += [max(a.option_strings, key=len) for a in acts if a.const is val][:1]
            continue
        flag = max(acts[0].option_strings, key=len)
        if isinstance(acts[0], argparse._AppendAction) and isinstance(val, list) and all(
                isinstance(v, str) for v in val):  # a repeated flag (--intrinsics NAME=FILE once per camera)
            argv += [a for v in val for a in (flag, v)]
            continue
        if isinstance(val, list) and all(isinstance(v, str) for v in val):
            val = ",".join(val)
        if isinstance(val, bool) or not isinstance(val, str | int | float):
            raise InputError(f"manifest {where}: {key} must be a string or a number, got {val!r}")
        argv += [flag, str(val)]
    return argv


def _relative_camera_file(item, base: Path):
    """``NAME=FILE`` with FILE relative to the manifest's folder ``base`` (anything else as it is)."""
    if not isinstance(item, str) or "=" not in item:
        return item
    name, spec = item.split("=", 1)
    return f"{name}={base / spec.strip()}" if spec.strip() else item


def _entry(kind: str, k: int, raw, defaults: dict, base: Path) -> Entry:
    if not isinstance(raw, dict):
        raise InputError(f"manifest: every {kind} entry must be a table (a mapping of keys), got {raw!r}")
    where = _where(kind, k, raw)
    p = _parser(kind)
    actions = _option_actions(p)
    own = _OWN_KEYS[kind]
    unknown = [key for key in raw if key not in actions and key not in own]
    if unknown:
        raise InputError(f"manifest {where}: unknown key {unknown[0]!r}",
                         hint=f"a {kind} takes: {', '.join(list(own) + sorted(actions))}")
    name = raw.get("name")
    if name == "summary":
        raise InputError(f"manifest {where}: the name 'summary' is taken by the batch's summary.csv",
                         hint="name the entry otherwise")
    if not isinstance(name, str) or not _NAME.match(name):
        raise InputError(f"manifest {where}: needs a name made of letters, digits, '.', '_' or '-' "
                         f"(it names the result file), got {name!r}")
    opts = {key: v for key, v in defaults.items() if key in actions} | {key: v for key, v in raw.items()
                                                                          if key in actions}
    target = opts.get("target")
    if isinstance(target, str) and target.strip():  # a target file (.yaml/.yml/.json) relative to the manifest too
        from ..targets.files import is_target_file

        if is_target_file(target.strip()):
            opts["target"] = str(base / target.strip())
    if kind == "rig" and isinstance(opts.get("intrinsics"), str | list):  # files relative to the manifest too
        opts["intrinsics"] = [_relative_camera_file(v, base) for v in (
            [opts["intrinsics"]] if isinstance(opts["intrinsics"], str) else opts["intrinsics"])]
    obs_file = None
    if kind == "camera":
        inputs = raw.get("inputs")
        if isinstance(inputs, str):
            inputs = [inputs]
        if not inputs or not isinstance(inputs, list) or not all(isinstance(s, str) and s.strip() for s in inputs):
            raise InputError(f"manifest {where}: no inputs",
                             hint='give inputs = ["images/*.png"] (images, folders, videos or an observations file)')
        inputs = [str(base / s) for s in inputs]
        placeholder = ["-"]
    else:
        cams, obs_file = raw.get("cameras"), raw.get("observations")
        if (cams is None) == (obs_file is None):
            raise InputError(f"manifest {where}: no inputs" if cams is None else
                             f"manifest {where}: give either cameras or observations, not both",
                             hint='give cameras = { left = "left*.png", right = "right*.png" } or '
                                  'observations = "rig_observations.json"')
        if obs_file is not None:
            if not isinstance(obs_file, str) or not obs_file.strip():
                raise InputError(f"manifest {where}: observations must be a file name, got {obs_file!r}")
            obs_file = str(base / obs_file)
            inputs = []
        else:
            if not isinstance(cams, dict) or len(cams) < 2 or not all(
                    isinstance(v, str) and v.strip() for v in cams.values()):
                raise InputError(f"manifest {where}: cameras must name at least two cameras, each with a "
                                 f"pattern of its images, got {cams!r}")
            inputs = [f"{c}={base / pat}" for c, pat in cams.items()]
        placeholder = []
    argv = _argv(where, opts, actions)  # (its errors name the entry already)
    try:
        args = p.parse_args(placeholder + ["-o", "-"] + argv)
    except InputError as exc:
        raise _in_manifest_words(exc, kind, where) from None
    _check_values(kind, where, inputs, args, set(raw), obs_file is not None)
    return Entry(kind, name, inputs, args, obs_file)


def _check_values(kind: str, where: str, inputs: list[str], args: argparse.Namespace, own: set[str],
                  rig_observations: bool = False) -> None:
    """An entry's option values checked as its command checks them, before any entry runs (a bad
    value stops the batch with exit 2, nothing written, instead of failing that entry after its
    detection, or after other entries ran); the messages in the manifest's keys. ``own``: the keys
    the entry sets itself (an input option of ``[defaults]`` does not apply to an entry that reads an
    observations file, so it is no error); ``rig_observations``: a ``[[rig]]`` entry reads one."""
    from .main import _check_calibrate_options, is_observations_file

    try:
        observations = rig_observations if kind == "rig" else is_observations_file(inputs)
        if not observations and not args.target:
            raise InputError("images need a target", hint='e.g. target = "chessboard:9x6:30mm"')
        if args.target:
            from ..targets import parse_target

            parse_target(args.target)
        given = sorted({"every", "jobs", "min_views"} & own)
        if observations and given:
            raise InputError(f"{given[0]} has no effect with an observations file (its points are detected "
                             "already)", hint=f"drop {given[0]} from this entry")
        if kind == "camera":
            _check_calibrate_options(args)
        else:
            from .rig import check_rig_options

            check_rig_options(args, [spec.split("=", 1)[0] for spec in inputs])
    except PlanecalError as exc:
        raise _in_manifest_words(exc, kind, where) from None


#: Manifest names read as YAML (any other name is read as TOML).
YAML_SUFFIXES = (".yaml", ".yml")


def _yaml_loader():
    """pyyaml's safe loader, refusing a key given twice in one mapping (pyyaml keeps the last one
    silently: a second ``camera:`` list would drop the first; TOML refuses it too)."""
    import yaml

    class Loader(yaml.SafeLoader):
        def construct_mapping(self, node, deep=False):
            seen = set()
            for key_node, _ in node.value:
                key = self.construct_object(key_node, deep=True)
                if isinstance(key, str | int | float | bool) and key in seen:
                    raise yaml.constructor.ConstructorError(
                        None, None, f"the key {key!r} is given twice", key_node.start_mark)
                seen.add(key)
            return super().construct_mapping(node, deep=deep)

    return Loader


def _parse(p: Path) -> dict:
    """The manifest's content: YAML for a ``.yaml``/``.yml`` name, else TOML (the same keys and values)."""
    try:
        text = p.read_text(encoding="utf-8-sig")  # (a byte-order mark, which Notepad writes, was "not valid TOML")
    except UnicodeDecodeError as exc:
        raise FileFormatError(f"manifest {p}: not a text file in UTF-8 ({exc})") from None
    if p.suffix.lower() in YAML_SUFFIXES:
        import yaml

        try:
            data = yaml.load(text, Loader=_yaml_loader())  # noqa: S506 (a safe loader)
        except yaml.YAMLError as exc:
            mark = getattr(exc, "problem_mark", None)
            where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
            problem = getattr(exc, "problem", None) or str(exc).strip().splitlines()[0]
            hint = "give every key once" if isinstance(exc, yaml.constructor.ConstructorError) else \
                'quote a value that starts with * or contains ": " (inputs: ["*.png"])'
            raise FileFormatError(f"manifest {p}: not valid YAML ({problem}{where})", hint=hint) from None
        if data is None:
            data = {}
        if not isinstance(data, dict):
            raise InputError(f"manifest {p}: expected a mapping of defaults, camera and rig, got "
                             f"{type(data).__name__}", hint="defaults: {...}, camera: [list of entries], "
                                                           "rig: [list of entries]")
        return data
    if sys.version_info >= (3, 11):
        import tomllib
    else:  # Python 3.10: the same parser as the package tomli (a dependency there)
        import tomli as tomllib
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        hint = None if p.suffix.lower() == ".toml" else (
            f"a manifest is TOML, or YAML when its name ends in {' or '.join(YAML_SUFFIXES)} "
            "(docs/user_guide.md, Batches)")
        raise FileFormatError(f"manifest {p}: not valid TOML ({exc})", hint=hint) from None


def read_manifest(path: str | Path) -> list[Entry]:
    """The entries of a manifest (TOML, or YAML for a ``.yaml``/``.yml`` name), validated (every error
    names the entry and the key)."""
    from .._util import check_input_file

    try:
        p = check_input_file(path)
    except FileFormatError as exc:  # (a FIFO or a folder was "no such file")
        raise InputError(f"manifest {exc.message}", hint=exc.hint) from None
    data = _parse(p)
    yaml_form = p.suffix.lower() in YAML_SUFFIXES
    unknown = [k for k in data if k not in ("defaults", "camera", "rig")]
    if unknown:
        raise InputError(f"manifest {p}: unknown key {unknown[0]!r}",
                         hint="the manifest has defaults, camera and rig entries" if yaml_form else
                         "the manifest has [defaults], [[camera]] and [[rig]] entries")
    defaults = data.get("defaults", {})
    if defaults is None and yaml_form:  # (an empty "defaults:")
        defaults = {}
    if not isinstance(defaults, dict):
        raise InputError(f"manifest {p}: " + ("defaults must be a mapping of options" if yaml_form else
                                              "[defaults] must be a table"))
    known = set(_option_actions(_parser("camera"))) | set(_option_actions(_parser("rig")))
    bad = [k for k in defaults if k not in known]
    if bad:
        raise InputError(f"manifest {p}: unknown key {bad[0]!r} in [defaults]",
                         hint=f"defaults take the options of the entries: {', '.join(sorted(known))}")
    base = p.resolve().parent
    entries = []
    for kind in ("camera", "rig"):
        raw = data.get(kind, [])
        if not isinstance(raw, list):
            raise InputError(f"manifest {p}: " + (f"{kind} must be a list of entries ({kind}: then lines '- name: "
                                                  "...')" if yaml_form else f"{kind} entries are written [[{kind}]]"))
        entries += [_entry(kind, k, r, defaults, base) for k, r in enumerate(raw)]
    if not entries:
        raise InputError(f"manifest {p}: no [[camera]] or [[rig]] entry")
    names = [e.name for e in entries]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise InputError(f"manifest {p}: the name {dup[0]!r} is used twice", hint="every entry needs its own name")
    return entries


# ---------------------------------------------------------------------- one task
def _expand(pattern: str) -> list[str]:
    if not any(ch in pattern for ch in "*?["):
        return [pattern]
    files = sorted(glob.glob(pattern))
    if not files:
        raise InputError(f"no files match {pattern!r}")
    return files


def _entry_inputs(entry: Entry) -> list[str]:
    """The input arguments of an entry (files, folders, globs; the rig cameras' patterns, its
    observations, --intrinsics and --target files), for the check that no output replaces one."""
    from .main import target_file
    from .rig import intrinsics_files

    a = entry.args
    files = [s.split("=", 1)[1] if entry.kind == "rig" else s for s in entry.inputs]
    return [*files, *([entry.rig_observations] if entry.rig_observations else []),
            *intrinsics_files(getattr(a, "intrinsics", None) or []), *target_file(getattr(a, "target", None))]


def _camera_row(name: str, kind: str, camera, std: dict, rms: float, sigma0: float, views: int) -> dict:
    p = dict(zip(camera.param_names, camera.params))
    q = ("fx", "fy", "cx", "cy")
    return {"name": name, "kind": kind, "rms_px": rms, "sigma0_px": sigma0, "views": views,
            **{k: p[k] for k in q}, **{f"sigma_{k}": std.get(k) for k in q}}


def _result_notes(res, camera: str | None = None) -> list[str]:
    """The summary's notes of a camera or rig result: its warnings (those ``planecal calibrate`` prints),
    the points ``reject_outliers`` removed and the points with a residual coordinate above 3 sigma0.

    ``camera``: only those of that camera of a rig result (the warnings that name it, ``camera 'NAME':
    ...`` or ``... of camera 'NAME' ...``, its removed and outlying points); None: all of them.
    """
    if camera is None:
        warns, removed, outliers = list(res.warnings), res.removed_points, res.outliers
    else:  # (the frame-pairing and wrong-minimum warnings name it inside: 'the views of camera 'cam4' ...')
        warns = [w for w in res.warnings if repr(camera) in w]
        removed = [p for p in res.removed_points if p[0] == camera]
        outliers = [o for o in res.outliers if o[0] == camera]
    notes = warns
    if removed:
        notes.append(f"{len(removed)} point(s) removed as outliers (listed in the result)")
    if outliers:
        notes.append(f"{len(outliers)} point(s) with a residual coordinate above 3 sigma0 (reported, not removed)")
    return notes


def _rig_rows(name: str, res, views: dict[str, int | None]) -> list[dict]:
    """The summary rows of a rig result: the rig's (its RMS and sigma0 over all cameras), then one per
    camera with that camera's RMS and only its own notes (``"own_warnings"``; :func:`_summary_rows`).
    The camera rows have no sigma0: the rig has one, over all cameras (its row)."""
    rows = [{"name": name, "kind": "rig", "rms_px": res.rms, "sigma0_px": res.sigma0, "views": len(res.frames)}]
    for cam, rc in res.cameras.items():
        rows.append(_camera_row(f"{name}:{cam}", "rig camera", rc.camera, rc.std, rc.rms, None, views.get(cam))
                    | {"own_warnings": _result_notes(res, cam)})
    return rows


def _calibrate(entry: Entry) -> tuple[dict, list[dict], list[str]]:
    """The result (as its file's dictionary), the summary rows and the warnings of an entry."""
    from .main import calibrate_from_args, read_inputs

    a = entry.args
    notes: list[str] = []
    if entry.kind == "camera":
        inputs = [f for pat in entry.inputs for f in _expand(pat)]
        # (an observations file has its own target: a [defaults] target for the image entries is not compared)
        from .main import is_observations_file

        from_file = is_observations_file(inputs)
        target = None if from_file else a.target
        # (images: the reader's warnings, skipped images among them, are collected from its stderr by run_entry)
        obs = read_inputs(inputs, target, True, min_views=a.min_views, every=a.every, jobs=a.jobs, least=3)
        if from_file and obs.skipped:
            notes.append(f"{len(obs.skipped)} image(s) skipped when the observations file was made: "
                         f"{', '.join(obs.skipped[:5])}" + (" ..." if len(obs.skipped) > 5 else ""))
        res = calibrate_from_args(a, obs)  # (the function of planecal calibrate: the same arguments)
        notes += _result_notes(res)
        row = _camera_row(entry.name, "camera", res.camera, res.std, res.rms, res.sigma0, len(res.view_names))
        return res.to_dict(), [row], notes
    from ..observations import RigObservations
    from ..targets.observed import read_observations
    from .rig import calibrate_rig_from_args, rig_observations_from_images

    if entry.rig_observations is not None:
        rig_obs = read_observations(entry.rig_observations, RigObservations)
    else:
        rig_obs = rig_observations_from_images(entry.inputs, a.target, quiet=True, every=a.every or 1, jobs=a.jobs)
    res = calibrate_rig_from_args(a, rig_obs)
    notes += _result_notes(res)
    rows = _rig_rows(entry.name, res, {c: len(o.views) for c, o in rig_obs.cameras.items()})
    return res.to_dict(), rows, notes


def run_entry(entry: Entry) -> dict:
    """Calibrate one entry (the task run by the executor); never raises for the entry's own failure.

    Returns ``{"name", "status": "done"|"failed", "result": dict|None, "rows": [...],
    "warnings": [...], "message": str, "time_s": float}``; the warnings are those the input
    reader prints and Python warnings, collected while the entry runs.
    """
    t0 = time.perf_counter()
    err = io.StringIO()
    out = {"name": entry.name, "status": "failed", "result": None, "rows": [], "warnings": [], "message": ""}
    with warnings.catch_warnings(record=True) as caught, contextlib.redirect_stderr(err):
        warnings.simplefilter("always")
        try:
            result, rows, notes = _calibrate(entry)
            out.update(status="done", result=result, rows=rows)
            out["warnings"] += notes
        except PlanecalError as exc:
            exc = _in_manifest_words(exc, entry.kind)
            out["message"] = exc.message + (f" (hint: {exc.hint})" if exc.hint else "")
        except Exception as exc:  # a bug or an unreadable input: this entry fails, the batch goes on
            out["message"] = f"internal error: {type(exc).__name__}: {exc}"
    lines = [s.strip() for s in err.getvalue().splitlines() if s.strip()]
    out["warnings"] = [s.removeprefix("warning: ") for s in lines if s.startswith("warning:")] + out["warnings"]
    out["warnings"] += [f"{w.category.__name__}: {w.message}" for w in caught]
    out["time_s"] = time.perf_counter() - t0
    return out


# ---------------------------------------------------------------------- the command
def _summary_rows(entry: Entry, outcome: dict, status: str, output: str) -> list[dict]:
    """The rows of ``summary.csv`` of an entry: the entry's row gets every warning of the entry, the
    camera rows of a rig only their own (``"own_warnings"`` of :func:`_rig_rows`)."""
    rows = outcome.get("rows") or [{"name": entry.name, "kind": entry.kind}]
    extra = {"status": status, "message": outcome.get("message", ""), "time_s": outcome.get("time_s"),
             "output": output}
    def cell(warns: list[str]) -> str:  # one warning per line (a warning's text holds '; ' and ', ' itself)
        return "\n".join(" ".join(manifest_text(w, entry.kind).split()) for w in warns)

    every = cell(outcome.get("warnings", []))
    return [{k: v for k, v in r.items() if k != "own_warnings"} | extra
            | {"warnings": cell(r["own_warnings"]) if "own_warnings" in r else every} for r in rows]


def _existing(entry: Entry, path: Path) -> tuple[list[dict] | None, str]:
    """Summary rows of an entry whose result file exists, or ``(None, why)``: the file is not a result
    of the entry's kind (``why`` says what it is), which the batch replaces only with ``--force``."""
    from ..io.results import load
    from ..solvers.results import CalibrationResult
    from ..solvers.rig import RigResult

    try:
        res = load(path)
    except PlanecalError as exc:
        if _own_kind(entry, path):  # (this entry's kind of result that does not load: damaged, or another version)
            return None, REDO
        return None, "it cannot be read: " + exc.message.removeprefix(f"{path}: ")
    out = {"rows": [], "message": "result exists (pass --force to redo it)"}
    if entry.kind == "camera" and isinstance(res, CalibrationResult):
        out["rows"] = [_camera_row(entry.name, "camera", res.camera, res.std, res.rms, res.sigma0,
                                   len(res.view_names))]
    elif entry.kind == "rig" and isinstance(res, RigResult):
        out["rows"] = _rig_rows(entry.name, res, {c: len(rc.view_names) for c, rc in res.cameras.items()})
    else:
        what = {"CalibrationResult": "a single camera's calibration result", "RigResult": "a rig's calibration result",
                "Observations": "observations", "RigObservations": "a rig's observations",
                "Camera": "a camera's intrinsics", "CameraRig": "the intrinsics of several cameras"}
        return None, f"it holds {what.get(type(res).__name__, 'a ' + type(res).__name__)}"
    out["warnings"] = _result_notes(res)  # (the result's own; what the reader printed then is not in the file)
    return _summary_rows(entry, out, "skipped", path.name), ""


#: What :func:`_existing` says of a result of the entry's own kind that does not load (a file of another
#: planecal version, or damaged): the entry is redone, as if it had no result (its file is replaced by the
#: new result, or set aside if the entry fails), instead of stopping the batch.
REDO = "redo"


def _own_kind(entry: Entry, path: Path) -> bool:
    """Whether ``path`` is a JSON object whose ``format`` is that of the entry's kind of result."""
    import json

    from ..solvers.results import CAMERA_FORMAT
    from ..solvers.rig.results import RIG_RESULT_FORMAT

    try:
        d = json.loads(path.read_text())
    except (OSError, ValueError):
        return False
    want = CAMERA_FORMAT if entry.kind == "camera" else RIG_RESULT_FORMAT
    return isinstance(d, dict) and d.get("format") == want


#: The suffix an entry's earlier result gets when the entry does not finish (see :func:`_set_aside`).
ASIDE = ".old"


def _set_aside(path: Path) -> str | None:
    """Rename an earlier ``NAME.json`` to ``NAME.json.old`` (replacing an older one), so that no later run
    takes it for the result of an entry that failed or did not finish (it would skip the entry); its
    new name, or None if there was none. (``NAME.json.old`` is no entry's result: results end in .json.)"""
    if not path.is_file():
        return None
    aside = path.with_name(path.name + ASIDE)
    path.replace(aside)
    return aside.name


def _is_summary(path: Path) -> bool:
    """Whether ``path`` starts with the header of a batch's summary.csv (a re-run replaces its own)."""
    try:
        with open(path, encoding="utf-8", errors="replace") as f:
            first = f.readline()
    except OSError:
        return False
    return first.strip().split(",")[:3] == list(SUMMARY_COLUMNS[:3])


def _setup(p):
    p.add_argument("manifest", help="a TOML manifest of [[camera]] and [[rig]] entries, or a YAML one (.yaml, "
                                    ".yml) with the same keys (docs/user_guide.md)")
    p.add_argument("-o", "--output", required=True, metavar="DIR",
                   help="output folder: NAME.json per entry and summary.csv (created if missing)")
    p.add_argument("--force", action="store_true", help="redo the entries whose result exists")
    add_executor_options(p)
    p.add_argument("-q", "--quiet", action="store_true", help="no progress, no summary on the terminal")


@command("batch", _setup)
def cmd_batch(a) -> int:
    """Calibrate the cameras and rigs of a manifest, each as its own task (in-process or on Dask)."""
    from .._util import write_json
    from ..sim.harness import write_csv

    entries = read_manifest(a.manifest)
    out = Path(a.output)
    if out.exists() and not out.is_dir():
        raise InputError(f"output {out} exists and is not a folder")
    if not out.resolve().parent.is_dir():
        raise InputError(f"the folder of the output {out} does not exist")
    rows: dict[str, list[dict]] = {}
    todo, refused = [], []
    for e in entries:
        path = out / f"{e.name}.json"
        if a.force or not os.path.lexists(path):
            todo.append(e)
            continue
        done, why = _existing(e, path)
        if why == REDO:
            todo.append(e)
        elif done is None:  # (an observations file, another entry's kind, any other JSON: not this entry's to replace)
            refused.append((e, path, why))
        else:
            rows[e.name] = done
    summary = out / "summary.csv"
    if out.is_dir():  # no result and no summary.csv may replace an input of an entry (or the manifest)
        from .main import check_outputs

        aside = {f"of [[{e.kind}]] {e.name!r} (its earlier result, set aside)": str(out / f"{e.name}.json{ASIDE}")
                 for e in todo if (out / f"{e.name}.json").is_file()}
        check_outputs(True, {f"of [[{e.kind}]] {e.name!r}": str(out / f"{e.name}.json")
                             for e in [*todo, *(r[0] for r in refused)]} | aside | {"summary.csv": str(summary)},
                      inputs=[a.manifest, *(f for e in entries for f in _entry_inputs(e))])
    for e, path, why in refused[:1]:  # (after the check above: an entry's own input is named as such)
        raise OutputExistsError(f"output {path} exists and is not a result of [[{e.kind}]] {e.name!r} ({why})",
                                hint="pass --force to replace it, or name the entry otherwise, or write the "
                                     "results to another folder (-o)")
    if not a.force and summary.is_file() and not _is_summary(summary):
        raise OutputExistsError(f"output {summary} exists and is not a batch's summary (its first line is not "
                                f"{','.join(SUMMARY_COLUMNS[:3])},...)", hint="pass --force to replace it, or write "
                                                                             "the results to another folder (-o)")

    def write_summary() -> None:
        table = [r for e in entries for r in rows[e.name]]
        write_csv(SUMMARY_COLUMNS, [[r.get(c) for c in SUMMARY_COLUMNS] for r in table], summary, force=True)

    n_failed = 0
    writing = False
    try:
        if not todo:
            out.mkdir(exist_ok=True)
        else:
            with cli_executor(a) as ex:  # a scheduler that does not answer stops here: nothing is written
                out.mkdir(exist_ok=True)
                writing = True
                # the summary of an earlier run would contradict the results written from now on
                summary.unlink(missing_ok=True)  # (written again when this run ends, also when interrupted)
                bar = Progress("batch", a.quiet, unit="entries")
                lost = lambda message: {"status": "failed", "message": message, "warnings": []}  # noqa: E731
                for n_done, (k, res) in enumerate(ex.as_completed(run_entry, todo, on_lost=lost), 1):
                    e = todo[k]
                    if res["status"] == "done":
                        write_json(out / f"{e.name}.json", res["result"], force=True)
                        rows[e.name] = _summary_rows(e, res, "done", f"{e.name}.json")
                    else:
                        n_failed += 1
                        moved = _set_aside(out / f"{e.name}.json")
                        if moved:
                            res["message"] += f" (the earlier {e.name}.json was renamed {moved})"
                        rows[e.name] = _summary_rows(e, res, "failed", "")
                    bar.count(n_done, len(todo), e.name)
    except BaseException:  # Ctrl-C, or the cluster gave up: the summary describes what is in DIR now
        if writing:
            for e in todo:
                if e.name not in rows:
                    moved = _set_aside(out / f"{e.name}.json")
                    rows[e.name] = _summary_rows(e, {"message": "the batch stopped before this entry finished" + (
                        f" (the earlier {e.name}.json was renamed {moved})" if moved else "")}, "interrupted", "")
            write_summary()
        raise
    write_summary()
    if not a.quiet:
        skipped = len(entries) - len(todo)
        print(f"{len(todo) - n_failed} done, {n_failed} failed, {skipped} skipped (result exists) -> {out}")
        for e in entries:
            r = rows[e.name][0]
            if r["status"] == "failed":
                print(f"  failed: {e.name}: {r['message']}")
    return EXIT_SOME_FAILED if n_failed else 0
