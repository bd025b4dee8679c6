"""Report rendering: Markdown and offline HTML from the same blocks and templates."""

import html
import importlib.resources
import re
from html.parser import HTMLParser
from pathlib import Path

import pandas as pd
import pytest

from nnfdi.evaluation import render_html, render_markdown, write_report
from nnfdi.evaluation._report import format_value, render, write_pages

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


def test_unknown_block_kind_is_refused():
    with pytest.raises(ValueError, match="unknown block kind 'quote'"):
        render_markdown([("quote", "x")])
    with pytest.raises(ValueError, match="unknown report format"):
        render("blocks.j2", "pdf", {"blocks": []})


# --------------------------------------------------------------------------- the reproduction
TEMPLATES = ("report.j2", "blocks.j2", "page.html.j2", "_html.j2", "_markdown.j2", "report.css")

#: The reproduction report's section titles, in order (with every optional section).
SECTIONS = [
    "nnfdi: reproduction of Kourd, Lefebvre, Guersi (2014) on DAMADICS",
    "Headline",
    "Models (paper §3): Table 3 and Figure 2",
    "Signatures and groups (paper §5.1): Table 4",
    "Showcase runs (paper §5): Tables 5, 6 and Figures 8-14",
    "Comparison of the techniques (paper §5.3): Table 7",
    "DAMADICS indices over the Step-I scenarios",
    "Strength-aware against fixed-strength fault models (noise on)",
    "Isolation and size by strength",
    "Misses and confusions, with the reason found",
    "f14 and the chamber-pressure measurement Ps'",
    "Table 7 with Ps' as a third output (noise on)",
    "Appendix: settings (the same for every scenario) and run times",
    "Files",
]
#: Caption openings of the tables and figures, in order.
CAPTIONS = [
    "Table 7 counts: faults detected",
    "Table 7 counts with noise, with and without the chamber pressure",
    "The 44 scenarios at a glance",
    "P and CF at the end of the big abrupt scenarios",
    "False detection rate r_fd",
    "Table 3: structure selection",
    "Figure 2: X, F and NNFM(0) estimates",
    "Thresholds S_k0 = kappa sigma_k",
    "Table 4 (noise-off)",
    "Table 4 (noise-on)",
    "Showcase runs: detection, group",
    "Table 5 (noise-off): rho_1, rho_2, D and P at t = 1500 s with T = t, sums from 300.0 s; "
    "CF over our group = 0.512, over the paper's group = None",
    "residuals f3-incipient noise-off",
    "Table 7 (noise-off); delays",
    "Table 7 (noise-on); delays",
    "Indices per scenario",
    "Fault models compared",
    "Sweep summary",
    "By strength",
    "Confusion matrix of the default bank",
    "Estimated against true strength",
    "Faults of Table 7 (noise-off)",
    "Faults of Table 7 (noise-on)",
    "Every scenario where a technique misses",
    "f14: effect on X, F, Ps'",
    "Table 7 counts with and without Ps'",
    "Table 7 with Ps' (noise-on)",
    "Run time per stage",
]


def _context(**changes) -> dict:
    """A small context of ``report.j2``: every table a one-row frame, every section on."""
    names = [
        "cf_big_abrupt", "false_detection", "table3_structure_selection", "thresholds",
        "table4_signatures_noise-off", "table4_signatures_noise-on", "showcase",
        "table7_noise-off", "table7_noise-on", "fault_models_compared",
        "strength_sweep_summary", "strength_sweep_by_strength", "strength_sweep_confusion",
        "table7_misses_noise-off", "table7_misses_noise-on", "misses", "f14_ps_observability",
        "table7_with_and_without_ps", "table7_noise-on-ps",
    ]  # fmt: skip
    tables = {n: pd.DataFrame({"fault": ["f1"], "value": [0.5]}) for n in names}
    tables["misses"] = pd.DataFrame({"fault": ["f2"], "reason": ["<b>dX & dF</b> 'small'"]})
    figures = {
        name: f"figures/{name}"
        for name in ("scenarios_heatmap.png", "fig02_validation.png", "strength_sweep.png")
    }
    context = {
        "title": "nnfdi reproduction",
        "preset": "quick",
        "fingerprint": "0123abcd",
        "noises": ["noise-off", "noise-on"],
        "headline": pd.DataFrame({"noise": ["noise-off"], "detection_threshold (ours)": ["1/2"]}),
        "tables": tables,
        "figures": figures,
        "run_figures": ["figures/residuals_f3-incipient_noise-off.png"],
        "groups": {"noise-off": ["G1 (group): f1, f2"], "noise-on": ["G2 (single): f7"]},
        "delayed": [
            {
                "number": 5,
                "noise": "noise-off",
                "table": pd.DataFrame({"fault": ["f3"], "P": [1.0]}),
                "t_end": 1500.0,
                "tau": 300.0,
                "cf": 0.512,
                "cf_paper": None,
            }
        ],
        "indices": pd.DataFrame({"scenario": ["f1-abrupt-big"], "r_td thr": [1.0]}),
        "sweep_strengths": (0.2, 0.45, 1.0),
        "sweep_seeds": 2,
        "ambiguity_ratio": "0.5",
        "vote_window": "50",
        "fault_models": pd.DataFrame({"measure": ["r_ti prob abrupt-big"], "strength": [0.8]}),
        "with_ps": "noise-on-ps",
        "settings": ["window_s = 300.0", "name = <none>"],
        "max_horizon_s": 2400.0,
        "timings": pd.DataFrame({"stage": ["tables"], "seconds (this call)": [0.5]}),
        "computed": ["figures"],
        "reused": [],
        "files": ["misses.csv", "summary.json"],
    }
    return {**context, **changes}


def _in_order(text: str, parts: list[str]) -> bool:
    at = 0
    for part in parts:
        at = text.find(part, at)
        if at < 0:
            return False
    return True


def test_the_templates_ship_in_the_package():
    folder = importlib.resources.files("nnfdi.evaluation") / "templates"
    assert all((folder / name).is_file() for name in TEMPLATES)


def test_reproduction_markdown_has_every_section_and_caption_in_order():
    md = render("report.j2", "md", _context())
    headings = [line.lstrip("# ") for line in md.splitlines() if line.startswith("#")]
    assert headings == SECTIONS
    assert _in_order(md, CAPTIONS)
    assert "**Table 7 counts: faults detected" in md and "paper: 84 % / 63 % / 100 %**" in md
    assert "- G1 (group): f1, f2" in md and "- window_s = 300.0" in md
    assert "- DD_thr(t): thresholds on the residuals of NNFM(0) have detected (|r_k0| > S_k0" in md
    assert "at strengths 0.2, 0.45, 1, 2 noise seed(s) each" in md
    assert "Scenario records are cut at 2400 s in this preset" in md
    assert "Recomputed: figures; reused from the cache: nothing." in md
    # Markdown is not escaped, and its blocks are one blank line apart
    assert "| f2 | <b>dX & dF</b> 'small' |" in md and "&amp;" not in md and "&gt;" not in md
    assert "\n\n\n" not in md and md.endswith("\n\n- misses.csv\n- summary.json\n")


def test_reproduction_paragraphs_are_one_line_each():
    md = render("report.j2", "md", _context())
    paragraph = next(line for line in md.splitlines() if line.startswith("Preset 'quick'"))
    assert paragraph.endswith("as anchors, not targets.")
    assert "  " not in paragraph


def test_optional_sections_follow_the_context():
    tables = {
        k: v
        for k, v in _context()["tables"].items()
        if not k.startswith(("strength_sweep", "fault_models", "table7_with", "table7_noise-on-"))
    }
    md = render(
        "report.j2", "md", _context(tables=tables, figures={"fig02_validation.png": "f.png"},
                                    indices=None, max_horizon_s=0)
    )  # fmt: skip
    for title in (
        "Isolation and size by strength",
        "Strength-aware against fixed-strength",
        "Table 7 with Ps'",
        "The 44 scenarios at a glance",
        "Indices per scenario",
    ):
        assert title not in md
    assert "Scenario records cover the whole benchmark horizons." in md


class _Tags(HTMLParser):
    """The element structure of a page: raises on a closing tag that closes nothing."""

    VOID = {"meta", "img"}

    def __init__(self):
        super().__init__()
        self.open, self.seen = [], set()

    def handle_starttag(self, tag, attrs):
        self.seen.add(tag)
        if tag not in self.VOID:
            self.open.append(tag)

    def handle_endtag(self, tag):
        assert self.open and self.open.pop() == tag, tag


def test_reproduction_html_is_offline_escaped_and_well_formed():
    page = render("report.j2", "html", _context())
    assert page.startswith("<!DOCTYPE html>") and "<title>nnfdi reproduction</title>" in page
    assert page.count("<style>") == 1 and "font: 15px/1.45 system-ui" in page
    assert "<script" not in page and "<link" not in page
    assert not re.search(r"(?:src|href)=\"(?:https?:)?//", page)
    parser = _Tags()
    parser.feed(page)
    assert parser.open == []
    assert parser.seen <= {
        "html", "head", "meta", "title", "style", "body", "h1", "h2", "p", "ul", "li", "table",
        "caption", "thead", "tbody", "tr", "th", "td", "figure", "img", "figcaption", "details",
        "summary", "div",
    }  # fmt: skip
    # every table sits in its own box, which scrolls when the table is wider than the page
    assert page.count('<div class="table"><table>') == page.count("<table>")
    # data and the template's prose are both escaped, once
    assert "<td>&lt;b&gt;dX &amp; dF&lt;/b&gt; &#x27;small&#x27;</td>" in page
    assert "<li>name = &lt;none&gt;</li>" in page
    assert "fault &gt;= 0.99" in page and "(|r_k0| &gt; S_k0" in page
    assert "Preset &#x27;quick&#x27;, settings fingerprint 0123abcd." in page
    assert "&amp;amp;" not in page and "&amp;#" not in page
    # the settings appendix is folded
    details = re.search(r"<details><summary>(.*?)</summary>(.*?)</details>", page, re.S)
    assert details and details.group(1).startswith("Appendix: settings")
    assert "<li>window_s = 300.0</li>" in details.group(2)
    assert "Run time per stage" in details.group(2)
    assert 'src="figures/fig02_validation.png"' in page


def test_the_prose_is_the_same_in_both_formats():
    context = _context()
    md, page = render("report.j2", "md", context), render("report.j2", "html", context)
    paragraphs = [html.unescape(p) for p in re.findall(r"<p>(.*?)</p>", page)]
    assert len(paragraphs) >= 7 and all(p in md.splitlines() for p in paragraphs)
    captions = [html.unescape(c) for c in re.findall(r"<caption>(.*?)</caption>", page)]
    assert all(f"**{c}**" in md for c in captions)
    headings = [html.unescape(h) for h in re.findall(r"<h[12]>(.*?)</h[12]>", page)]
    summary = re.findall(r"<summary>(.*?)</summary>", page)
    assert [*headings[:-1], *summary, headings[-1]] == SECTIONS


def test_write_pages(tmp_path):
    md, page = write_pages(tmp_path, "report.j2", _context())
    assert md.name == "report.md" and page.name == "report.html"
    assert md.read_text(encoding="utf-8").startswith("# nnfdi: reproduction")
    assert "§3" in page.read_text(encoding="utf-8")


def test_fault_models_compared_reads_one_measure_per_row():
    from nnfdi.evaluation.reproduce import _measures_by_row

    wide = pd.DataFrame(
        {
            "fault models": ["strength", "fixed"],
            "Table 7 fdi_probability_named": ["16/19", "14/19"],
            "r_ti prob abrupt-big, visible": [0.85, 0.96],
        }
    )
    long = _measures_by_row(wide, "fault models")
    assert list(long.columns) == ["measure", "strength", "fixed"]
    assert long["measure"].tolist() == [
        "Table 7 named by probabilities",
        "r_ti prob abrupt-big, visible",
    ]
    assert long.iloc[1]["fixed"] == 0.96


CHROMIUM = Path("/usr/bin/chromium")


@pytest.mark.skipif(not CHROMIUM.is_file(), reason=f"no Chromium at {CHROMIUM} (Debian 'chromium')")
def test_a_wide_table_scrolls_in_its_box_and_the_page_keeps_its_width(tmp_path):
    """In a real headless Chromium: the DAMADICS indices (34 columns) are wider than the page;
    the page is not, the table's box scrolls and the scenario column stays in view."""
    from playwright.sync_api import sync_playwright

    columns = {"scenario": ["f1-abrupt-big", "f10-abrupt-medium"], "noise": ["noise-off"] * 2}
    for index in ("dacc", "r_fd", "r_fi", "r_mi", "r_td", "r_ti", "t_dt", "t_it"):
        for method in ("amb", "com", "pro", "thr"):
            columns[f"{index} {method}"] = [0.998333, 0.000833]
    path = tmp_path / "report.html"
    path.write_text(render("report.j2", "html", _context(indices=pd.DataFrame(columns))))
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), args=["--no-sandbox"])
        page = browser.new_page(viewport={"width": 1300, "height": 900})
        page.goto(path.as_uri())
        layout = page.evaluate(
            """() => {
            const cell = [...document.querySelectorAll("td")].find(
                c => c.textContent === "f10-abrupt-medium");
            const box = cell.closest("div.table");
            const width = box.clientWidth, before = cell.getBoundingClientRect().left;
            box.scrollLeft = 600;
            return {page: document.documentElement.scrollWidth, table: box.scrollWidth, width,
                    scrolled: box.scrollLeft, moved: cell.getBoundingClientRect().left - before,
                    height: cell.getBoundingClientRect().height};
            }"""
        )
        browser.close()
    assert layout["page"] <= 1300, layout
    assert layout["table"] > layout["width"] and layout["scrolled"] == 600, layout
    assert layout["moved"] == 0, layout  # the first column is sticky
    assert layout["height"] < 30, layout  # "f10-abrupt-medium" on one line
