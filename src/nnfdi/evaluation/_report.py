"""Report writing: Markdown, self-contained HTML (figures as relative links), JSON.

A report is a list of blocks, each a tuple:

``("h1" | "h2" | "h3", text)``, ``("p", text)``, ``("list", [text, ...])``,
``("table", DataFrame, caption)``, ``("img", relative_path, caption)``.

:func:`render_markdown` and :func:`render_html` turn the same blocks into
the two formats; :func:`write_report` writes ``report.md`` and
``report.html``.
"""

from __future__ import annotations

import html
import math
from pathlib import Path

import pandas as pd

__all__ = ["format_value", "render_html", "render_markdown", "write_report"]

_CSS = """
body { font-family: sans-serif; max-width: 1200px; margin: 2em auto; padding: 0 1em; }
table { border-collapse: collapse; margin: 0.5em 0 1.5em 0; font-size: 0.85em; }
th, td { border: 1px solid #bbb; padding: 2px 6px; text-align: right; }
th { background: #eee; }
caption { caption-side: top; text-align: left; font-weight: bold; padding: 4px 0; }
img { max-width: 100%; border: 1px solid #ddd; }
figure { margin: 1em 0; }
code { background: #f4f4f4; }
"""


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
    header = [str(c) for c in df.columns]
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
        else:
            raise ValueError(f"unknown block kind {kind!r}")
        out.append("")
    return "\n".join(out)


def render_html(blocks: list, title: str) -> str:
    """HTML page of the blocks: inline CSS, no script, no external resources."""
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
        else:
            raise ValueError(f"unknown block kind {kind!r}")
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>{esc(title)}</title><style>{_CSS}</style></head><body>\n"
        + "\n".join(body)
        + "\n</body></html>\n"
    )


def write_report(out_dir: Path, blocks: list, title: str) -> tuple[Path, Path]:
    """Write ``report.md`` and ``report.html`` into ``out_dir``."""
    out_dir = Path(out_dir)
    md = out_dir / "report.md"
    page = out_dir / "report.html"
    md.write_text(render_markdown(blocks), encoding="utf-8")
    page.write_text(render_html(blocks, title), encoding="utf-8")
    return md, page
