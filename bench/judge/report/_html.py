"""Small HTML and Markdown writers shared by the run and sweep reports (escaping included)."""

from __future__ import annotations

import html
import math
from typing import Iterable, Sequence

__all__ = ["esc", "fmt", "html_table", "md_table", "page", "figure", "md_escape"]

_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;margin:2em auto;max-width:1200px;
     padding:0 1em;color:#222;line-height:1.4}
h1{font-size:1.6em;margin-bottom:.2em} h2{margin-top:1.6em;border-bottom:1px solid #ddd;padding-bottom:.2em}
table{border-collapse:collapse;margin:.6em 0;font-size:.9em}
th,td{border:1px solid #ccc;padding:.25em .6em;text-align:left;vertical-align:top}
th{background:#f3f3f3} td.num{text-align:right;font-variant-numeric:tabular-nums}
tr.failed td{background:#fde8e8}
figure{margin:1em 0} figure img{max-width:100%;border:1px solid #eee}
figcaption{font-size:.9em;color:#555}
.note{background:#f7f7e8;border-left:4px solid #cc9;padding:.5em 1em}
.grid{display:flex;flex-wrap:wrap;gap:1.5em} .grid>div{flex:1 1 360px}
"""


def esc(v) -> str:
    """Returns str(v) escaped for HTML text and attributes."""
    return html.escape(str(v), quote=True)


def md_escape(v) -> str:
    """Returns str(v) safe in Markdown text and table cells: HTML's &, < and > escaped as the
    HTML report escapes them (Markdown passes raw HTML through: a scenario named
    ``<script>`` must not become a script), ``|`` escaped, newlines as spaces."""
    return html.escape(str(v), quote=False).replace("|", "\\|").replace("\n", " ")


def fmt(v, digits: int = 4) -> str:
    """Returns a number to digits significant figures; None/NaN as '-'."""
    if v is None:
        return "-"
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            return "-"
        return f"{v:.{digits}g}"
    return str(v)


def _is_num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def html_table(header: Sequence[str], rows: Iterable[Sequence], row_class: Sequence[str] | None = None,
               raw_cols: Sequence[int] = ()) -> str:
    """Returns an HTML table; every cell escaped except the columns in raw_cols (pre-built HTML)."""
    out = ["<table>", "<tr>" + "".join(f"<th>{esc(h)}</th>" for h in header) + "</tr>"]
    for i, row in enumerate(rows):
        cls = f' class="{esc(row_class[i])}"' if row_class and row_class[i] else ""
        cells = []
        for j, v in enumerate(row):
            if j in raw_cols:
                cells.append(f"<td>{v}</td>")
            elif _is_num(v) or v is None:
                cells.append(f'<td class="num">{esc(fmt(v))}</td>')
            else:
                cells.append(f"<td>{esc(v)}</td>")
        out.append(f"<tr{cls}>" + "".join(cells) + "</tr>")
    out.append("</table>")
    return "\n".join(out)


def md_table(header: Sequence[str], rows: Iterable[Sequence]) -> str:
    """Returns a Markdown table."""
    lines = ["| " + " | ".join(md_escape(h) for h in header) + " |",
             "|" + "|".join("---" for _ in header) + "|"]
    for row in rows:
        lines.append("| " + " | ".join(md_escape(fmt(v)) for v in row) + " |")
    return "\n".join(lines)


def figure(src: str, caption: str) -> str:
    """Returns a <figure> with a relative image link and an escaped caption."""
    return (f'<figure><img src="{esc(src)}" alt="{esc(caption)}"><figcaption>{esc(caption)}'
            f"</figcaption></figure>")


def page(title: str, body: str) -> str:
    """Returns a complete standalone HTML page (title escaped, body as given)."""
    return (f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
            f"<title>{esc(title)}</title><style>{_CSS}</style></head>\n<body>\n{body}\n</body></html>\n")
