"""Report writing: Markdown, self-contained HTML (figures as relative links), JSON.

A report is a list of blocks, each a tuple:

``("h1" | "h2" | "h3", text)``, ``("p", text)``, ``("list", [text, ...])``,
``("table", DataFrame, caption)``, ``("img", relative_path, caption)``,
``("details", title, [block, ...])`` (a section folded in the HTML page).

Table headers are shown in words (``COLUMN_LABELS``; other snake_case names
lose their underscores); index names such as ``r_ti`` or ``P_f1`` stay.

:func:`render_markdown` and :func:`render_html` turn the same blocks into
the two formats; :func:`write_report` writes ``report.md`` and
``report.html``.
"""

from __future__ import annotations

import html
import math
import re
from pathlib import Path

import pandas as pd

__all__ = ["COLUMN_LABELS", "column_label", "format_value", "render_html", "render_markdown",
           "write_report"]  # fmt: skip

#: Words for the report's snake_case column names.
COLUMN_LABELS = {
    "detection_threshold": "detected by thresholds",
    "isolation_threshold": "isolated by thresholds",
    "fdi_probability": "found by probabilities",
    "fdi_probability_combined": "found by the combined scheme",
    "detection_delay_threshold": "detection delay, thresholds [s]",
    "isolation_delay_threshold": "isolation delay, thresholds [s]",
    "detection_delay": "detection delay [s]",
    "isolation_delay": "isolation delay [s]",
    "isolation_delay_probability": "isolation delay, probabilities [s]",
    "detection_time": "detection time [s]",
    "detection_method": "detected by",
    "most_probable": "most probable",
    "most_probable_combined": "most probable (combined)",
    "P_combined": "P (combined)",
    "CF_combined": "CF (combined)",
    "false_detection_combined": "false detection (combined)",
    "paper_detection_threshold": "paper: detected",
    "paper_isolation_threshold": "paper: isolated",
    "paper_fdi_probability": "paper: found",
    "noise_setting": "noise",
    "isolated_threshold": "isolated by thresholds",
    "group_members": "group members",
    "scenarios_with_false_detection": "scenarios with a false detection",
    "t_from": "onset [s]",
}
_SNAKE = re.compile(r"([a-z]+(?:_[a-z]+)+)(.*)")
_INDEX_NAMES = {"t_dt", "r_fd", "r_td", "t_it", "r_fi", "r_ti", "r_mi"}

_CSS = """
body { font: 15px/1.45 system-ui, -apple-system, "Segoe UI", sans-serif; color: #222;
       max-width: 1200px; margin: 2em auto; padding: 0 1.5em; }
h1 { font-size: 1.7em; margin-bottom: 0.2em; }
h2 { font-size: 1.3em; margin-top: 2em; border-bottom: 1px solid #ddd; padding-bottom: 0.2em; }
p, li { max-width: 60em; }
table { border-collapse: collapse; margin: 0.3em 0 0.4em 0; font-size: 0.85em; }
th, td { border-bottom: 1px solid #e2e2e2; padding: 3px 8px; text-align: right; }
th { background: #f3f5f9; font-weight: 600; vertical-align: bottom; }
td:first-child, th:first-child { text-align: left; }
tbody tr:nth-child(even) { background: #fafafa; }
caption { caption-side: bottom; text-align: left; color: #555; font-size: 0.95em;
          padding: 4px 0 1.4em 0; max-width: 60em; }
img { max-width: 100%; border: 1px solid #e2e2e2; }
figure { margin: 1em 0 1.6em 0; }
figcaption { color: #555; font-size: 0.9em; }
details { margin: 2em 0; border: 1px solid #e2e2e2; border-radius: 4px; padding: 0.4em 1em; }
summary { font-weight: 600; cursor: pointer; }
code { background: #f4f4f4; }
"""


def column_label(name) -> str:
    """Words for a column name: ``COLUMN_LABELS``, else a snake_case name without its
    underscores; other names (``r_ti``, ``P_f1``, ``S_X0``) as they are."""
    name = str(name)
    match = _SNAKE.fullmatch(name)
    if name in COLUMN_LABELS:
        return COLUMN_LABELS[name]
    if match is None:
        return name
    base, rest = match.groups()
    if base in COLUMN_LABELS:
        return COLUMN_LABELS[base] + rest
    words, parts = [], base.split("_")
    while parts:
        word = parts.pop(0)
        if parts and f"{word}_{parts[0]}" in _INDEX_NAMES:  # the DAMADICS indices keep theirs
            word = f"{word}_{parts.pop(0)}"
        words.append(word)
    return " ".join(words) + rest


def format_value(v) -> str:
    """Short text of a table cell (3 significant digits, '-' for missing)."""
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "+" if v else "-"
    if isinstance(v, float):
        if math.isnan(v):
            return "-"
        if v == 0:
            return "0"
        if abs(v) >= 1e4 or abs(v) < 1e-3:
            return f"{v:.3g}"
        return f"{v:.4g}"
    if isinstance(v, list | tuple):
        return ", ".join(map(str, v))
    return str(v)


def _cells(df: pd.DataFrame) -> tuple[list[str], list[list[str]]]:
    header = [column_label(c) for c in df.columns]
    rows = [[format_value(v) for v in row] for row in df.astype(object).itertuples(index=False)]
    return header, rows


def render_markdown(blocks: list) -> str:
    """Markdown text of the blocks."""
    out = []
    for block in blocks:
        kind = block[0]
        if kind in ("h1", "h2", "h3"):
            out.append("#" * int(kind[1]) + " " + block[1])
        elif kind == "p":
            out.append(block[1])
        elif kind == "list":
            out.append("\n".join(f"- {item}" for item in block[1]))
        elif kind == "table":
            df, caption = block[1], block[2]
            header, rows = _cells(df)
            lines = [
                f"**{caption}**",
                "",
                "| " + " | ".join(header) + " |",
                "|" + "---|" * len(header),
            ]
            lines += ["| " + " | ".join(c.replace("|", "/") for c in r) + " |" for r in rows]
            out.append("\n".join(lines))
        elif kind == "img":
            out.append(f"![{block[2]}]({block[1]})\n\n*{block[2]}*")
        elif kind == "details":
            out.append(f"## {block[1]}\n\n" + render_markdown(block[2]))
        else:
            raise ValueError(f"unknown block kind {kind!r}")
        out.append("")
    return "\n".join(out)


def render_html(blocks: list, title: str) -> str:
    """HTML page of the blocks: inline CSS, no script, no external resources."""
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>\n"
        + _html_body(blocks)
        + "\n</body></html>\n"
    )


def _html_body(blocks: list) -> str:
    esc = html.escape
    body = []
    for block in blocks:
        kind = block[0]
        if kind in ("h1", "h2", "h3"):
            body.append(f"<{kind}>{esc(block[1])}</{kind}>")
        elif kind == "p":
            body.append(f"<p>{esc(block[1])}</p>")
        elif kind == "list":
            items = "".join(f"<li>{esc(item)}</li>" for item in block[1])
            body.append(f"<ul>{items}</ul>")
        elif kind == "table":
            header, rows = _cells(block[1])
            th = "".join(f"<th>{esc(h)}</th>" for h in header)
            trs = "".join("<tr>" + "".join(f"<td>{esc(c)}</td>" for c in r) + "</tr>" for r in rows)
            body.append(
                f"<table><caption>{esc(block[2])}</caption><thead><tr>{th}</tr></thead>"
                f"<tbody>{trs}</tbody></table>"
            )
        elif kind == "img":
            src = esc(block[1])
            body.append(
                f'<figure><img src="{src}" alt="{esc(block[2])}">'
                f"<figcaption>{esc(block[2])}</figcaption></figure>"
            )
        elif kind == "details":
            body.append(
                f"<details><summary>{esc(block[1])}</summary>\n{_html_body(block[2])}</details>"
            )
        else:
            raise ValueError(f"unknown block kind {kind!r}")
    return "\n".join(body)


def write_report(out_dir: Path, blocks: list, title: str) -> tuple[Path, Path]:
    """Write ``report.md`` and ``report.html`` into ``out_dir``."""
    out_dir = Path(out_dir)
    md = out_dir / "report.md"
    page = out_dir / "report.html"
    md.write_text(render_markdown(blocks), encoding="utf-8")
    page.write_text(render_html(blocks, title), encoding="utf-8")
    return md, page
