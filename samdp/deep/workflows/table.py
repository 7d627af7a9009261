"""The one table formatter: a :class:`Table` of cells, rendered as markdown, LaTeX or plain text.

Every table the package prints or writes (``evaluate``, the attack suite, the paper's Tables 1 and
2 in ``paper_figs/tables.py``) is a :class:`Table`; a cell is a dict ``{"text", "value", "bold"}``
(:func:`cell`) whose ``value``, when not None, is a ``(mean, std)`` pair that every renderer
formats alike (``3167 ± 523``, ``3167$\\pm$523``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

__all__ = ["Table", "cell", "to_markdown", "to_latex", "to_text", "tex_escape"]


@dataclass(frozen=True)
class Table:
    """``header`` (column titles), ``rows`` of cells (:func:`cell`), ``caption`` (may be empty),
    ``notes`` (lines under the table), ``label`` (LaTeX ``\\label``, may be empty)."""

    header: tuple[str, ...]
    rows: tuple[tuple[dict[str, Any], ...], ...]
    caption: str = ""
    notes: tuple[str, ...] = field(default=())
    label: str = ""


def cell(text: str = "", value: tuple[float, float] | None = None, bold: bool = False
         ) -> dict[str, Any]:
    """A table cell: ``text``, or a ``(mean, std)`` ``value`` (then ``text`` is shown only when
    the renderer cannot show the value), and whether it is bold."""
    return {"text": text, "value": value, "bold": bold}


def _num(v: tuple[float, float], pm: str) -> str:
    return f"{v[0]:.0f}{pm}{v[1]:.0f}"


def _plain(c: dict[str, Any], pm: str = " ± ") -> str:
    return c["text"] if c["value"] is None else _num(c["value"], pm)


def to_markdown(t: Table) -> str:
    """GitHub markdown: bold as ``**...**``, caption above, notes below."""

    def fmt(c: dict[str, Any]) -> str:
        s = _plain(c)
        return f"**{s}**" if c["bold"] and s != "n/a" else s

    lines = [t.caption, ""] if t.caption else []
    lines += ["| " + " | ".join(t.header) + " |", "|" + "|".join("---" for _ in t.header) + "|"]
    lines += ["| " + " | ".join(fmt(c) for c in r) + " |" for r in t.rows]
    if not t.rows:
        lines.append("| " + " | ".join(["(no data)", *[""] * (len(t.header) - 1)]) + " |")
    if t.notes:
        lines += ["", "Missing data:", *[f"- {n}" for n in t.notes]]
    return "\n".join(lines) + "\n"


def tex_escape(s: str) -> str:
    """LaTeX-safe text: specials escaped, curly quotes as ````...''``, ``+-`` as ``$\\pm$``."""
    for a, b in (("\\", r"\textbackslash{}"), ("&", r"\&"), ("%", r"\%"), ("_", r"\_"),
                 ("#", r"\#"), ("\u201c", "``"), ("\u201d", "''"), ("+-", r"$\pm$")):
        s = s.replace(a, b)
    return s


def to_latex(t: Table) -> str:
    """A ``table*`` like the paper's: ``\\textbf`` for bold, ``$\\pm$`` between mean and std."""

    def fmt(c: dict[str, Any]) -> str:
        s = tex_escape(c["text"]) if c["value"] is None else _num(c["value"], r"$\pm$")
        return rf"\textbf{{{s}}}" if c["bold"] and s != "n/a" else s

    cols = "l|" + "|".join("c" for _ in t.header[1:])
    body = [r"\begin{table*}[tb]\centering"]
    if t.caption:
        body.append(rf"\caption{{{tex_escape(t.caption)}}}")
    body += [rf"\begin{{tabular}}{{{cols}}}", r"\hline",
             " & ".join(tex_escape(h) for h in t.header) + r" \\ \hline"]
    body += [" & ".join(fmt(c) for c in r) + r" \\" for r in t.rows]
    if not t.rows:
        body.append(r"\multicolumn{" + str(len(t.header)) + r"}{c}{no data} \\")
    body += [r"\hline", r"\end{tabular}"]
    if t.label:
        body.append(rf"\label{{{t.label}}}")
    body.append(r"\end{table*}")
    if t.notes:
        body += ["% Missing data:", *[f"% - {n}" for n in t.notes]]
    return "\n".join(body) + "\n"


def to_text(t: Table) -> str:
    """Plain text for a terminal: columns padded to their widths, a rule under the header, bold
    cells marked ``*``; caption above and notes below when present."""
    grid = [list(t.header)] + [[_plain(c, "+-") + ("*" if c["bold"] else "") for c in r]
                               for r in t.rows]
    widths = [max(len(r[i]) for r in grid) for i in range(len(t.header))]
    lines = ["  ".join(s.ljust(w) for s, w in zip(r, widths, strict=True)).rstrip()
             for r in grid]
    lines.insert(1, "  ".join("-" * w for w in widths))
    if t.caption:
        lines = [t.caption, *lines]
    return "\n".join([*lines, *t.notes])
