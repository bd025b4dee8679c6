"""Report writing: Markdown and self-contained HTML (figures as relative links) from templates.

The words and the layout of a report live in jinja2 templates (``templates/``); Python gives
them numbers, tables (DataFrames) and figure paths. One template holds a report's structure and
prose once for both formats: it imports the block macros of the format it is rendered in,
``fmt`` (``_markdown.j2`` or ``_html.j2``: ``heading``, ``p``, ``list``, ``table``, ``figure``,
``details``, a section folded in the HTML page), and ``page.html.j2`` wraps it in an offline
page with the stylesheet ``report.css``. Markdown is written as it is; in HTML every text is
escaped, the template's own prose too. :func:`render` renders a template in one format and
:func:`write_pages` writes ``report.md`` and ``report.html``; the reproduction's report is
``report.j2``.

A report can also be a list of blocks (``blocks.j2``), each a tuple:

``("h1" | "h2" | "h3", text)``, ``("p", text)``, ``("list", [text, ...])``,
``("table", DataFrame, caption)``, ``("img", relative_path, caption)``,
``("details", title, [block, ...])``;

:func:`render_markdown` and :func:`render_html` turn them into the two formats and
:func:`write_report` writes both.

Table headers are shown in words (``COLUMN_LABELS``; other snake_case names
lose their underscores); index names such as ``r_ti`` or ``P_f1`` stay.
"""

from __future__ import annotations

import functools
import html
import math
import re
from pathlib import Path

import pandas as pd
from jinja2 import Environment, PackageLoader, StrictUndefined
from markupsafe import Markup

__all__ = ["COLUMN_LABELS", "column_label", "format_value", "render", "render_html",
           "render_markdown", "write_pages", "write_report"]  # fmt: skip

#: The block macros of each format, imported by a report template as ``fmt``.
FORMAT_MACROS = {"md": "_markdown.j2", "html": "_html.j2"}
_BLOCK_KINDS = {"h1", "h2", "h3", "p", "list", "table", "img", "details"}

#: Words for the report's snake_case column names.
COLUMN_LABELS = {
    "detection_threshold": "detected by thresholds",
    "isolation_threshold": "isolated by thresholds",
    "fdi_probability": "found by probabilities",
    "fdi_probability_combined": "found by the combined scheme",
    "fdi_probability_named": "named by probabilities",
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


def _prose(text):
    """Prose on one line: the template's line breaks and indents become single spaces."""
    words = " ".join(str(text).split())
    return Markup(words) if isinstance(text, Markup) else words


def _paragraphs(text) -> list:
    """The paragraphs of a text (separated by blank lines), each on one line."""
    return [_prose(type(text)(part)) for part in re.split(r"\n\s*\n", text) if part.strip()]


def _plain(text) -> Markup:
    """HTML of a text shown as it is: data and the template's own prose alike are escaped
    (a rendered, already escaped piece is unescaped first, so nothing is escaped twice)."""
    text = text.unescape() if isinstance(text, Markup) else str(text)
    return Markup(html.escape(text))


@functools.cache
def _environment(fmt: str) -> Environment:
    """The templates' environment of a format: autoescaped for HTML, not for Markdown."""
    if fmt not in FORMAT_MACROS:
        raise ValueError(f"unknown report format {fmt!r} (one of {', '.join(FORMAT_MACROS)})")
    env = Environment(
        loader=PackageLoader("nnfdi.evaluation", "templates"),
        autoescape=fmt == "html",
        undefined=StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
    )
    env.filters.update(
        cells=_cells, prose=_prose, paragraphs=_paragraphs, plain=_plain if fmt == "html" else str
    )
    if fmt == "html":
        env.globals["stylesheet"] = Markup(env.loader.get_source(env, "report.css")[0])
    return env


def render(template: str, fmt: str, context: dict) -> str:
    """Text of the report template ``template`` (a file of ``templates/``) in ``fmt``.

    Parameters
    ----------
    template : str
        ``"report.j2"`` (the reproduction), ``"blocks.j2"`` or another template that
        imports ``format_macros`` as ``fmt``.
    fmt : {"md", "html"}
        Markdown, or an offline HTML page (``page.html.j2``) titled ``context["title"]``.
    context : dict
        The template's variables.

    Returns
    -------
    str
        The text, with one blank line between blocks in Markdown and none in HTML (the
        templates' own blank lines are layout).
    """
    env = _environment(fmt)
    context = {**context, "format_macros": FORMAT_MACROS[fmt]}
    if fmt == "html":
        text = env.get_template("page.html.j2").render(context, body=template)
    else:
        text = env.get_template(template).render(context)
    return re.sub(r"\n\s*\n", "\n\n" if fmt == "md" else "\n", text).strip() + "\n"


def write_pages(out_dir: Path, template: str, context: dict) -> tuple[Path, Path]:
    """Write ``report.md`` and ``report.html`` of ``template`` into ``out_dir``."""
    out_dir = Path(out_dir)
    md = out_dir / "report.md"
    page = out_dir / "report.html"
    md.write_text(render(template, "md", context), encoding="utf-8")
    page.write_text(render(template, "html", context), encoding="utf-8")
    return md, page


def _checked(blocks: list) -> list:
    for block in blocks:
        if block[0] not in _BLOCK_KINDS:
            raise ValueError(f"unknown block kind {block[0]!r}")
        if block[0] == "details":
            _checked(block[2])
    return blocks


def render_markdown(blocks: list) -> str:
    """Markdown text of the blocks."""
    return render("blocks.j2", "md", {"blocks": _checked(blocks), "title": ""})


def render_html(blocks: list, title: str) -> str:
    """HTML page of the blocks: inline CSS, no script, no external resources."""
    return render("blocks.j2", "html", {"blocks": _checked(blocks), "title": title})


def write_report(out_dir: Path, blocks: list, title: str) -> tuple[Path, Path]:
    """Write ``report.md`` and ``report.html`` of the blocks into ``out_dir``."""
    return write_pages(out_dir, "blocks.j2", {"blocks": _checked(blocks), "title": title})
