"""Report tables written as CSV (machine-readable), Markdown and LaTeX (hand-written, so that
no template engine is needed), and as an HTML fragment for report.html.

Missing values (NaN, None, '') are left empty in CSV and shown as an en dash in every
human-readable format, with a note under the table saying what the dash means; the string
"nan" never reaches a reader.
"""

from __future__ import annotations

import csv
import html
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

MISSING = "–"
MISSING_NOTE = "– marks a value that is missing: not stored in the run file or not computable (reason in the notes)."


@dataclass(frozen=True)
class Column:
    """One table column: the row key, its header in plain text and in LaTeX, and a formatter.

    ``fmt`` is a format spec such as ``".3g"`` or a callable returning a string. ``empty`` is
    shown for a missing value: the dash by default; ``""`` for free-text columns such as a
    failure reason, where nothing means "none" rather than "unknown".
    """

    key: str
    header: str
    latex: str = ""
    fmt: str | Callable = ""
    empty: str = MISSING

    def text(self, value) -> str:
        if is_missing(value):
            return self.empty
        if callable(self.fmt):
            return str(self.fmt(value))
        if self.fmt:
            try:
                return format(value, self.fmt)
            except (TypeError, ValueError):
                return str(value)
        return str(value)


@dataclass
class Table:
    """A titled table: ``rows`` are dicts keyed by the columns' keys."""

    name: str
    caption: str
    columns: Sequence[Column]
    rows: list[dict]
    notes: list[str] = field(default_factory=list)

    def cells(self) -> list[list[str]]:
        return [[c.text(row.get(c.key)) for c in self.columns] for row in self.rows]

    def has_missing(self) -> bool:
        return any(cell == MISSING for line in self.cells() for cell in line)

    def all_notes(self) -> list[str]:
        return list(self.notes) + ([MISSING_NOTE] if self.has_missing() else [])


def is_missing(value) -> bool:
    if value is None:
        return True
    if isinstance(value, str):
        return value.strip() == "" or value.strip().lower() == "nan"
    try:
        return math.isnan(float(value))
    except (TypeError, ValueError):
        return False


def to_csv(table: Table, path: Path) -> Path:
    """Raw values (not formatted) so that the CSV can be re-read; missing values are empty."""
    with open(path, "w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh)
        writer.writerow([c.key for c in table.columns])
        for row in table.rows:
            writer.writerow(["" if is_missing(row.get(c.key)) else row.get(c.key) for c in table.columns])
    return path


def _md_escape(text: str) -> str:
    return text.replace("|", "\\|")


def to_markdown(table: Table) -> str:
    lines = [f"**{_md_escape(table.caption)}**", "",
             "| " + " | ".join(_md_escape(c.header) for c in table.columns) + " |",
             "|" + "|".join(" --- " for _ in table.columns) + "|"]
    for line in table.cells():
        lines.append("| " + " | ".join(_md_escape(cell) for cell in line) + " |")
    lines += [""] + [f"{_md_escape(n)}  " for n in table.all_notes()]
    return "\n".join(lines).rstrip() + "\n"


_LATEX_SPECIAL = {"\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_",
                  "{": r"\{", "}": r"\}", "~": r"\textasciitilde{}", "^": r"\textasciicircum{}"}
_LATEX_UNICODE = {"–": "--", "α": r"$\alpha$", "β": r"$\beta$", "ξ": r"$\xi$", "Δ": r"$\Delta$",
                  "δ": r"$\delta$", "Θ": r"$\Theta$", "θ": r"$\theta$", "°": r"$^\circ$", "≥": r"$\geq$",
                  "≤": r"$\leq$", "×": r"$\times$", "ć": r"\'c", "·": r"$\cdot$", "≈": r"$\approx$",
                  "−": "-", "₀": r"$_0$", "Σ": r"$\Sigma$", "²": r"$^2$", "⁴": r"$^4$", "▽": r"$\nabla$",
                  "→": r"$\rightarrow$", "—": "---", "ρ": r"$\rho$", "φ": r"$\varphi$"}


def latex_escape(text: str) -> str:
    out = "".join(_LATEX_SPECIAL.get(ch, ch) for ch in str(text))
    return "".join(_LATEX_UNICODE.get(ch, ch) for ch in out)


def to_latex(table: Table) -> str:
    """A ``table`` environment with booktabs rules; needs ``\\usepackage{booktabs}``."""
    spec = "l" * len(table.columns)
    header = " & ".join(c.latex or latex_escape(c.header) for c in table.columns)
    body = [" & ".join(latex_escape(cell) for cell in line) + r" \\" for line in table.cells()]
    notes = [r"\par\smallskip\footnotesize " + latex_escape(n) for n in table.all_notes()]
    return "\n".join([
        r"\begin{table}[htbp]", r"\centering",
        r"\caption{" + latex_escape(table.caption) + "}",
        r"\label{tab:" + table.name.replace("_", "-") + "}",
        r"\begin{tabular}{" + spec + "}", r"\toprule", header + r" \\", r"\midrule",
        *body, r"\bottomrule", r"\end{tabular}", *notes, r"\end{table}", ""])


def to_html(table: Table) -> str:
    head = "".join(f"<th>{html.escape(c.header)}</th>" for c in table.columns)
    body = "".join("<tr>" + "".join(
        f'<td class="missing">{MISSING}</td>' if cell == MISSING else f"<td>{html.escape(cell)}</td>"
        for cell in line) + "</tr>" for line in table.cells())
    notes = "".join(f'<p class="note">{html.escape(n)}</p>' for n in table.all_notes())
    return (f'<figure class="table"><figcaption>{html.escape(table.caption)}</figcaption>'
            f"<div class=\"scroll\"><table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table></div>"
            f"{notes}</figure>")


def write_table(table: Table, folder: Path) -> dict[str, Path]:
    """Write ``name.csv``, ``name.md`` and ``name.tex`` into ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    paths = {"csv": to_csv(table, folder / f"{table.name}.csv")}
    paths["md"] = folder / f"{table.name}.md"
    paths["md"].write_text(to_markdown(table), encoding="utf-8")
    paths["tex"] = folder / f"{table.name}.tex"
    paths["tex"].write_text(to_latex(table), encoding="utf-8")
    return paths


__all__ = ["MISSING", "MISSING_NOTE", "Column", "Table", "is_missing", "to_csv", "to_markdown", "to_latex",
           "to_html", "write_table", "latex_escape"]
