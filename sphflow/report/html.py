"""One self-contained report.html: figures embedded as base64 PNG, inline CSS, no scripts and
no network access, so the page works offline and can be mailed as a single file.

The page is a list of :class:`Section` objects made of paragraphs, figures and tables. Links
to the SVG, CSV, Markdown and LaTeX files next to the page are relative (they work as long as
the report folder is kept together; the page itself needs none of them).
"""

from __future__ import annotations

import base64
import html
import os
from dataclasses import dataclass, field
from pathlib import Path

from .figures import SavedFigure
from .tables import Table, to_html

CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;margin:0;color:#222;background:#fafafa}
main{max-width:1100px;margin:0 auto;padding:1.2em 1.6em 3em;background:#fff}
h1{font-size:1.6em;margin:.4em 0 .2em}h2{font-size:1.25em;border-bottom:1px solid #ddd;padding-bottom:.2em;
margin-top:2em}h3{font-size:1.05em;margin-top:1.4em}
p{line-height:1.45}.note{font-size:.85em;color:#555;margin:.3em 0}
.warn{background:#fff6e0;border-left:4px solid #e69f00;padding:.4em .8em}
nav ul{columns:2;font-size:.92em}
figure{margin:1.2em 0}figure img{max-width:100%;height:auto;border:1px solid #eee}
figcaption{font-size:.9em;color:#333;margin:.3em 0}
.scroll{overflow-x:auto}
table{border-collapse:collapse;font-size:.85em;margin:.4em 0}
th,td{border:1px solid #ddd;padding:.25em .5em;text-align:left;vertical-align:top}
th{background:#f0f0f0}td.missing{color:#999;text-align:center}
.files{font-size:.8em;color:#666}.files a{color:#0060a0}
"""


@dataclass
class Paragraph:
    text: str
    cls: str = ""


@dataclass
class FigureBlock:
    figure: SavedFigure


@dataclass
class TableBlock:
    table: Table
    files: dict = field(default_factory=dict)


@dataclass
class Heading:
    text: str


@dataclass
class Section:
    title: str
    blocks: list = field(default_factory=list)

    @property
    def anchor(self) -> str:
        return "".join(ch if ch.isalnum() else "-" for ch in self.title.lower()).strip("-")


def _rel(path: Path, base: Path) -> str:
    return Path(os.path.relpath(path, base)).as_posix()


def _links(paths: dict, base: Path) -> str:
    items = [f'<a href="{html.escape(_rel(p, base))}">{html.escape(kind.upper())}</a>' for kind, p in paths.items()]
    return f'<div class="files">files: {" · ".join(items)}</div>' if items else ""


def _display_width(png: bytes, dpi: float = 150.0) -> int:
    """CSS width [px] that shows a PNG saved at ``dpi`` at its physical size (96 CSS px per inch);
    the width sits in the PNG header (IHDR, bytes 16-19)."""
    return round(int.from_bytes(png[16:20], "big") * 96.0 / dpi)


def figure_html(fig: SavedFigure, base: Path) -> str:
    raw = fig.png.read_bytes()
    data = base64.b64encode(raw).decode("ascii")
    alt = html.escape(fig.caption, quote=True)
    return (f'<figure id="fig-{html.escape(fig.stem)}"><img src="data:image/png;base64,{data}" alt="{alt}" '
            f'width="{_display_width(raw)}">'
            f"<figcaption>{html.escape(fig.caption)}</figcaption>"
            f"{_links({'png': fig.png, 'svg': fig.svg}, base)}</figure>")


def block_html(block, base: Path) -> str:
    if isinstance(block, Paragraph):
        cls = f' class="{block.cls}"' if block.cls else ""
        return f"<p{cls}>{html.escape(block.text)}</p>"
    if isinstance(block, Heading):
        return f"<h3>{html.escape(block.text)}</h3>"
    if isinstance(block, FigureBlock):
        return figure_html(block.figure, base)
    if isinstance(block, TableBlock):
        return to_html(block.table) + _links(block.files, base)
    raise TypeError(f"unknown report block {type(block).__name__}")


def render_html(title: str, intro: list[Paragraph], sections: list[Section], path: Path) -> Path:
    """Write the page to ``path`` and return it."""
    base = path.parent
    toc = "".join(f'<li><a href="#{s.anchor}">{html.escape(s.title)}</a></li>' for s in sections)
    body = "".join(
        f'<section id="{s.anchor}"><h2>{html.escape(s.title)}</h2>'
        + "".join(block_html(b, base) for b in s.blocks) + "</section>" for s in sections)
    page = (f'<!DOCTYPE html><html lang="en"><head><meta charset="utf-8">'
            f'<meta name="viewport" content="width=device-width, initial-scale=1">'
            f"<title>{html.escape(title)}</title><style>{CSS}</style></head><body><main>"
            f"<h1>{html.escape(title)}</h1>" + "".join(block_html(p, base) for p in intro)
            + f"<nav><ul>{toc}</ul></nav>{body}</main></body></html>\n")
    path.write_text(page, encoding="utf-8")
    return path


__all__ = ["Paragraph", "Heading", "FigureBlock", "TableBlock", "Section", "render_html", "figure_html"]
