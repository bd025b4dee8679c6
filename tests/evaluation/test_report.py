"""Report rendering: Markdown and offline HTML from the same blocks."""

import re

import pandas as pd

from nnfdi.evaluation import render_html, render_markdown, write_report
from nnfdi.evaluation._report import format_value

BLOCKS = [
    ("h1", "Title <x>"),
    ("p", "Some text & more."),
    ("list", ["a = 1", "b = 2"]),
    (
        "table",
        pd.DataFrame({"fault": ["f1", "f2"], "P": [0.123456, None], "ok": [True, False]}),
        "Caption",
    ),
    ("img", "figures/a.png", "A figure"),
]


def test_format_value():
    assert format_value(None) == "-"
    assert format_value(float("nan")) == "-"
    assert format_value(True) == "+"
    assert format_value(0.123456) == "0.1235"
    assert format_value(1.5e-6) == "1.5e-06"
    assert format_value(["f1", "f2"]) == "f1, f2"


def test_markdown_has_table_and_relative_image():
    md = render_markdown(BLOCKS)
    assert "# Title <x>" in md
    assert "| fault | P | ok |" in md
    assert "| f1 | 0.1235 | + |" in md
    assert "| f2 | - | - |" in md
    assert "![A figure](figures/a.png)" in md


def test_html_is_offline_and_escaped():
    page = render_html(BLOCKS, "t")
    assert "Title &lt;x&gt;" in page
    assert "<script" not in page
    assert not re.search(r"(?:src|href)=\"(?:https?:)?//", page)
    assert 'src="figures/a.png"' in page
    assert "<td>0.1235</td>" in page


def test_write_report(tmp_path):
    md, page = write_report(tmp_path, BLOCKS, "t")
    assert md.read_text().startswith("# Title")
    assert page.read_text().startswith("<!DOCTYPE html>")


def test_headers_in_words_and_a_folded_appendix():
    from nnfdi.evaluation._report import column_label

    assert column_label("detection_threshold (ours)") == "detected by thresholds (ours)"
    assert column_label("mean_r_fd") == "mean r_fd"  # the DAMADICS indices keep their names
    assert column_label("r_ti") == "r_ti" and column_label("P_f1") == "P_f1"
    blocks = [
        ("table", pd.DataFrame({"most_probable": ["f1"]}), "C"),
        ("details", "Appendix", [("list", ["a = 1"])]),
    ]
    page = render_html(blocks, "t")
    assert "<th>most probable</th>" in page
    assert "<details><summary>Appendix</summary>" in page and "<li>a = 1</li>" in page
    assert "## Appendix" in render_markdown(blocks) and "- a = 1" in render_markdown(blocks)
