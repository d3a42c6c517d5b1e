"""The command lines of README.md and docs/: every one names options the parser has, and the user guide's
commands on the bundled data run, in the page's order, as written (r7-doccmds)."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
# (not docs/bad_input.md: its rows quote wrong command lines on purpose, `planecal calibrate x.json --bogus`)
PAGES = [ROOT / "README.md", *sorted(p for p in (ROOT / "docs").glob("**/*.md") if p.name != "bad_input.md")]


def _code_lines(text: str) -> list[tuple[int, str]]:
    """``(line number, command)`` of the ``planecal ...`` lines of a page's fenced and indented code blocks
    (a line ending in ``\\`` joined with the next), with the trailing ``# comment`` removed."""
    lines = text.splitlines()
    out, fenced, i = [], False, 0
    while i < len(lines):
        raw = lines[i]
        s = raw.strip()
        if s.startswith("```"):
            fenced = not fenced
        elif (fenced or raw.startswith("    ")) and s.removeprefix("$ ").startswith("planecal "):
            start, cmd = i + 1, s.removeprefix("$ ")
            while cmd.endswith("\\") and i + 1 < len(lines):
                i += 1
                cmd = cmd[:-1] + " " + lines[i].strip()
            out.append((start, re.sub(r"\s+#\s.*$", "", cmd)))
        i += 1
    return out


def _inline_commands(text: str) -> list[tuple[int, str]]:
    """``(line number, command)`` of the ``planecal ...`` commands quoted in backticks outside code blocks
    (often fragments: ``planecal calibrate --strict``)."""
    out, fenced = [], False
    for n, line in enumerate(text.splitlines(), 1):
        if line.strip().startswith("```"):
            fenced = not fenced
        elif not fenced:
            out += [(n, m.group(1)) for m in re.finditer(r"`(planecal [^`]*)`", line)]
    return out


def _tokens(cmd: str) -> list[str] | None:
    """The arguments after ``planecal``; None for a synopsis (``A | B``, ``...``) rather than a command."""
    if "|" in cmd or "..." in cmd:
        return None
    try:
        return shlex.split(re.sub(r"\[[^\]]*\]", "", cmd))[1:]  # [--alpha 0]: an optional part
    except ValueError:
        return None


@pytest.fixture(scope="module")
def parser():
    from planecal.cli.main import build_parser

    return build_parser()


def _documented():
    for page in PAGES:
        text = page.read_text(encoding="utf-8")
        rel = page.relative_to(ROOT).as_posix()
        yield from ((rel, n, cmd, True) for n, cmd in _code_lines(text))
        yield from ((rel, n, cmd, False) for n, cmd in _inline_commands(text))


def test_every_documented_option_is_spelled_as_the_parser_has_it(parser):
    """Every ``--option`` of a documented command line is an option of that command, exactly (argparse would
    also take an abbreviation or a prefix of another option); the sub-command is one planecal has."""
    bad, seen = [], 0
    for rel, n, cmd, _ in _documented():
        toks = _tokens(cmd)
        if not toks or toks[0].startswith("-"):
            continue
        seen += 1
        sub = parser.subcommands.get(toks[0])
        if sub is None:
            if not re.fullmatch(r"[a-z-]+", toks[0]) or toks[0] in ("reads", "of"):  # prose: "planecal reads ..."
                continue
            bad.append(f"{rel}:{n}: no command {toks[0]!r}: {cmd}")
            continue
        options = {o for a in sub._actions for o in a.option_strings}
        for t in toks[1:]:
            name = t.split("=", 1)[0]
            if re.match(r"--?[A-Za-z]", name) and name not in options:
                bad.append(f"{rel}:{n}: {toks[0]} has no option {name}: {cmd}")
    assert seen > 100  # (the extraction found the pages' commands)
    assert not bad, "\n".join(bad)


def test_every_documented_command_block_line_parses(parser, capsys):
    """Every command line of a code block (not a synopsis) is accepted by the parser as written: required
    arguments present, values of the right type and among the choices (placeholders such as ``--format F``
    excepted)."""
    bad = []
    for rel, n, cmd, block in _documented():
        toks = _tokens(cmd)
        if not block or not toks or toks[0] not in parser.subcommands or "F" in toks:
            continue
        try:
            parser.parse_args(toks)
        except SystemExit:
            bad.append(f"{rel}:{n}: {cmd}\n    {capsys.readouterr().err.strip().splitlines()[-1]}")
    assert not bad, "\n".join(bad)


def _inputs(toks: list[str]) -> list[str]:
    """The files and folders a command line reads (``rig.json:right`` is rig.json, ``left='a/*.jpg'`` is
    a/*.jpg), not the one ``-o`` names: every argument that has a ``/`` or ends in a suffix."""
    out = []
    for prev, t in zip(["", *toks[1:]], toks[1:]):
        if prev in ("-o", "--output") or t.startswith("-"):
            continue
        value = t.split("=", 1)[1] if re.match(r"\w+=", t) else t
        value = value if value.startswith("data/") else value.split(":", 1)[0]
        if "/" in value or re.search(r"\.[A-Za-z]\w*$", value):
            out.append(value)
    return out


@pytest.mark.slow
def test_the_user_guides_commands_on_the_bundled_data_run_in_page_order(tmp_path, monkeypatch):
    """r7-doccmds: run as written from the repository root, in the page's order, the user guide's commands
    failed: ``detect left*.jpg`` (no such file there), ``calibrate observations.json -o camera.json`` (written by
    the page's first command: exit 2 without --force), the rig block's own export and every rig line of the
    export block (the sample rig's skew and k3: each export refused, exit 2), ``camchain.yaml:cam1`` (never
    written). Every command whose inputs are the bundled data or files the page's earlier commands write must
    now exit 0 (the others name the reader's own files: frames/, take.mp4, rig_obs.json, ...)."""
    from planecal.cli.main import main

    (tmp_path / "data").symlink_to(ROOT / "data", target_is_directory=True)
    monkeypatch.chdir(tmp_path)
    written: set[str] = set()
    ran = []
    for n, cmd in _code_lines((ROOT / "docs" / "user_guide.md").read_text(encoding="utf-8")):
        toks = _tokens(cmd)
        if not toks or toks[0] in ("simulate", "batch"):  # long runs; their own tests run them
            continue
        inputs = _inputs(toks)
        if not inputs or not all(p.startswith("data/") or p in written for p in inputs):
            continue
        code = main(toks)  # (a glob the shell would expand, planecal expands the same way)
        assert code == 0, f"docs/user_guide.md:{n}: exit {code}: {cmd}"
        ran.append(toks[0])
        if "-o" in toks:
            out = toks[toks.index("-o") + 1]
            written.add(out)
            if out.endswith("/"):
                written.update(f"{out}{p.name}" for p in Path(out).iterdir())
    assert ran.count("export") >= 11 and {"detect", "calibrate", "calibrate-rig", "undistort", "rectify"} <= set(ran)
