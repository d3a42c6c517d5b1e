"""``planecal target``: a printable target at exact physical scale.

    planecal target charuco:5x7:30mm:22mm:DICT_5X5_100 -o board.pdf [--paper A4|A3|letter|WxHmm]
    planecal target aprilgrid:6x6:30mm:0.3 -o board.svg

See :mod:`planecal.targets.printable` and ``docs/targets.md``.
"""

from __future__ import annotations

import os

from .._errors import InputError
from .main import TARGET_HELP, add_output, add_quiet, check_outputs, command, translate

__all__: list[str] = []


def _setup_target(p):
    p.add_argument("target", help=f"the board to print: {TARGET_HELP}")
    add_output(p)
    add_quiet(p)
    p.add_argument("--paper", default="A4",
                   help="A4 (default), A5, A3, A2, A1, A0, letter, legal, tabloid or WIDTHxHEIGHTmm; landscape is used "
                   "if only it fits")


@command("target", _setup_target)
def cmd_target(a) -> int:
    """Write a printable target (SVG or PDF by the output's suffix) at exact physical scale."""
    from ..targets import parse_target
    from ..targets.printable import page_layout, paper_size, printable_format, write_printable

    # cheapest first, in the order a user writes them: the output's format (its suffix), the paper,
    # the output path, the target, and last whether the target fits the paper
    if not os.path.isdir(a.output):  # (a folder: check_outputs names it so)
        printable_format(a.output)
    try:
        paper_size(a.paper)
    except InputError as exc:
        if exc.message.startswith("paper "):
            exc.message = "--" + exc.message
        raise translate(exc, {"use A5, A4": "use --paper A5, A4"}) from None
    check_outputs(a.force, {"-o": a.output}, examples={"-o": "board.svg"})
    t = parse_target(a.target)
    try:
        lay = page_layout(t, a.paper)  # fails before any output if it does not fit
    except InputError as exc:
        if exc.hint and "(paper=" in exc.hint:  # (paper="A2", "A1" or "WIDTHxHEIGHTmm" -> --paper A2, A1 or ...)
            exc.hint = exc.hint.replace("(paper=", "(--paper ").replace('"', "")
        raise translate(exc, {}) from None
    write_printable(t, a.output, paper=a.paper, force=a.force)
    w, h = lay["page"]
    if not a.quiet:
        print(f"{t.spec} on {w:g} x {h:g} mm -> {a.output} (print at 100 %, check the 100 mm bar)")
    return 0
