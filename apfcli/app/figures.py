"""The figures' width and formats as the commands take them (--width, --format): checked here, applied by
:func:`apfcli.plotting.figure_layout`. Light on purpose: the command line imports it at start-up."""

from __future__ import annotations

from apfcli.app.errors import AppError

FIGURE_WIDTHS = ("one-column", "two-column", "screen")  # apfcli.plotting.WIDTHS
FIGURE_FORMATS = ("png", "svg", "pdf")  # apfcli.plotting.FORMATS
# The help of --format and --width, the same on every command that has them
FORMAT_HELP = "Figure formats, a comma list of png, svg, pdf (default: png,svg)."
WIDTH_HELP = (
    "Figure width: one-column (3.5 in), two-column (7 in) or screen (each figure's own width, the "
    "default); fonts stay legible at the width."
)


def figure_options(formats: str | None, width: str | None) -> tuple[str, tuple[str, ...]]:
    """Check --width and --format (a comma list) values; None: today's screen figures in PNG and SVG."""
    width = "screen" if width is None else width.strip()
    if width not in FIGURE_WIDTHS:
        raise AppError(f"--width: unknown figure width {width!r}; use one of {', '.join(FIGURE_WIDTHS)}")
    if formats is None:
        return width, ("png", "svg")
    names = tuple(dict.fromkeys(n.strip().lower() for n in formats.split(",") if n.strip()))
    unknown = [n for n in names if n not in FIGURE_FORMATS]
    if not names or unknown:
        raise AppError(
            f"--format: unknown figure format(s) {', '.join(unknown) or repr(formats)}; "
            f"use a comma list of {', '.join(FIGURE_FORMATS)}"
        )
    return width, names
