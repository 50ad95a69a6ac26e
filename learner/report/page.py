"""index.html of a report: a summary table, then each section with its figures and tables.

Every text that comes from the store goes through ``html.escape``.
"""

from __future__ import annotations

import html
from collections.abc import Sequence
from dataclasses import dataclass, field

CSS = """
body { font-family: sans-serif; max-width: 1300px; margin: 1em auto; padding: 0 1em; color: #222; }
table { border-collapse: collapse; margin: 0.5em 0 1em 0; }
th, td { border: 1px solid #bbb; padding: 3px 8px; text-align: left; vertical-align: top; }
th { background: #eee; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
code { font-size: 90%; }
figure { margin: 0.5em 0 1.5em 0; }
figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 90%; color: #444; max-width: 1100px; }
p.missing { color: #844; }
"""


def esc(value: object) -> str:
    """HTML-escaped text of any value."""
    return html.escape(str(value), quote=True)


@dataclass
class Table:
    """A table: header cells and rows of (text, numeric?) cells; text is escaped on rendering."""

    header: Sequence[str]
    rows: list[list[tuple[str, bool]]] = field(default_factory=list)

    def add(self, *cells: object) -> None:
        """Append a row; numbers (int, float) are right-aligned."""
        self.rows.append([(str(c), isinstance(c, int | float) and not isinstance(c, bool)) for c in cells])

    def render(self) -> str:
        """The table as HTML."""
        head = "".join(f"<th>{esc(h)}</th>" for h in self.header)
        body = "".join(
            "<tr>"
            + "".join(f'<td class="num">{esc(t)}</td>' if num else f"<td>{esc(t)}</td>" for t, num in row)
            + "</tr>"
            for row in self.rows
        )
        return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


@dataclass
class Section:
    """A titled part of the page: paragraphs, tables and figures in order."""

    title: str
    parts: list[str] = field(default_factory=list)

    def paragraph(self, text: str, missing: bool = False) -> None:
        """A paragraph of plain text (escaped)."""
        self.parts.append(f'<p class="missing">{esc(text)}</p>' if missing else f"<p>{esc(text)}</p>")

    def table(self, table: Table) -> None:
        """A table."""
        self.parts.append(table.render())

    def figure(self, filename: str, caption: str) -> None:
        """A figure file (relative to index.html) with its caption."""
        self.parts.append(
            f'<figure><a href="{esc(filename)}"><img src="{esc(filename)}" alt="{esc(caption)}"></a>'
            f"<figcaption>{esc(caption)}</figcaption></figure>"
        )


def render_page(title: str, summary: Table, sections: Sequence[Section]) -> str:
    """The whole page."""
    nav = " · ".join(f'<a href="#s{i}">{esc(s.title)}</a>' for i, s in enumerate(sections, 1))
    body = "".join(
        f'<h2 id="s{i}">{i}. {esc(s.title)}</h2>' + "".join(s.parts) for i, s in enumerate(sections, 1)
    )
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>{esc(title)}</title><style>{CSS}</style></head><body>"
        f"<h1>{esc(title)}</h1>{summary.render()}<p>{nav}</p>{body}</body></html>\n"
    )
