"""The report renders: self-contained HTML with every figure embedded and every headline number, and a PDF."""

from __future__ import annotations

import base64
import re
from html.parser import HTMLParser

import numpy as np
import pandas as pd
import pytest

from trackcal.report import figures as plotting
from trackcal.report.document import ReportSection, format_value, table_rows, validation_sections, write_report

PNG = b"\x89PNG\r\n\x1a\n"


class Collector(HTMLParser):
    def __init__(self):
        super().__init__()
        self.images: list[str] = []
        self.external: list[tuple[str, str]] = []
        self.tags: list[str] = []
        self.text: list[str] = []

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        attributes = dict(attrs)
        if tag == "img":
            self.images.append(attributes.get("src", ""))
        for name in ("src", "href"):
            value = attributes.get(name)
            if value is not None and not value.startswith("data:") and not value.startswith("#"):
                self.external.append((tag, value))
        if tag in ("link", "script", "iframe"):
            self.external.append((tag, str(attributes)))

    def handle_data(self, data):
        self.text.append(data)


def count_pdf_pages(data: bytes) -> int:
    # page objects, not the /Pages tree node
    return len(re.findall(rb"/Type\s*/Page(?![a-zA-Z])", data))


@pytest.fixture(scope="module")
def figures():
    s = np.arange(0.0, 300.0, 0.5)
    profile = np.sin(2 * np.pi * s / 30.0)
    first = plotting.plot_profile_comparison(s, profile, 0.9 * profile, rail="left").figure
    second = plotting.plot_spectrum({"trolley": profile}, 0.5).figure
    png = plotting.figure_png_bytes(plotting.plot_bland_altman(profile, 0.9 * profile).figure, dpi=50)
    return first, second, png


HEADLINE = {
    "left: t-test p (paper)": 0.99923,
    "left: r D1": 0.87654321,
    "left: RMSE D1 [mm]": 0.4321,
    "largest defect location error [m]": 6.0,
    "largest defect location error [% of window]": 0.4,
    "defects found (inertial)": 12,
    "defects missed": 1,
    "window overlaps calibration stretch": "no",
    "not computed": float("nan"),
}
# the same numbers as a reader sees them, written out by hand
HEADLINE_TEXT = ["0.9992", "0.8765", "0.4321", "6", "0.4", "12", "1", "no", "-"]


def sections(figures):
    first, second, png = figures
    table = pd.DataFrame({"band": ["D1", "D2"], "r": [0.91234, 0.8], "RMSE [mm]": [0.5, 0.25]})
    return [
        ReportSection(
            "Profiles",
            "The inertial profile against the trolley.\n\nSecond paragraph with <markup> & co.",
            [first, png],
            [table],
        ),
        ReportSection(
            "Spectrum", "", [second], [[{"segment": "0-200", "SD [mm]": 1.25}], [["rail", "lag [m]"], ["left", 0.125]]]
        ),
    ]


def test_report_html_is_self_contained_with_every_figure_and_number(tmp_path, figures):
    paths = write_report(
        tmp_path / "out", "trackcal validation", HEADLINE, sections(figures), generated="2026-01-01 00:00 UTC"
    )
    document = paths.html.read_text(encoding="utf-8")
    parser = Collector()
    parser.feed(document)
    assert len(parser.images) == 3
    for source in parser.images:
        prefix = "data:image/png;base64,"
        assert source.startswith(prefix)
        assert base64.b64decode(source[len(prefix) :], validate=True).startswith(PNG)
    assert parser.external == []
    assert "style" in parser.tags
    text = " ".join(parser.text)
    for label, shown in zip(HEADLINE, HEADLINE_TEXT):
        # each headline row reads "label" then its value
        assert re.search(re.escape(label) + r"\s+" + re.escape(shown) + r"(\s|$)", text), label
    # the headline comes before the first section, tables and escaped text are there
    assert text.index("0.9992") < text.index("Profiles")
    assert "0.912" in text and "1.25" in text and "0.12" in text  # r to 0.001, m to 0.01 (its column's unit)
    assert "<markup> & co." in text and "<markup>" not in document


def count_pdf_images(data: bytes) -> int:
    return len(re.findall(rb"/Subtype\s*/Image", data))


def test_report_pdf_holds_every_figure_in_the_flow(tmp_path, figures):
    paths = write_report(tmp_path, "trackcal validation", HEADLINE, sections(figures))
    data = paths.pdf.read_bytes()
    assert data.startswith(b"%PDF")
    assert count_pdf_pages(data) >= 1
    assert count_pdf_images(data) == 3  # each figure once, placed in its section
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report.html", "report.pdf"]  # no temporary files left


def test_long_tables_continue_on_further_text_pages(tmp_path):
    rows = [["segment", "SD [mm]"]] + [[f"{200 * i}-{200 * (i + 1)}", 0.1 * i] for i in range(150)]
    paths = write_report(tmp_path, "long", {"p": 0.5}, [ReportSection("Quality", "", [], [rows])])
    assert count_pdf_pages(paths.pdf.read_bytes()) == 3  # about 155 lines at 72 a page


def test_a_bad_figure_writes_nothing(tmp_path):
    with pytest.raises(ValueError, match="not a PNG"):
        write_report(tmp_path, "bad", {"p": 0.5}, [ReportSection("Broken", "", [b"GIF89a"], [])])
    assert list(tmp_path.iterdir()) == []


def test_format_value():
    values = (0.99923, 6.0, 38100.0, 38100.46, 1234567.0, True, None, float("inf"), 3, "x")
    assert [format_value(v) for v in values] == [
        "0.9992",
        "6",
        "38100",
        "38100.5",
        "1.235e+06",
        "yes",
        "-",
        "-",
        "3",
        "x",
    ]


def test_the_report_of_a_validation_result(tmp_path, figures):
    from tests.unit.test_validation import small_result

    result = small_result(allow_overlap=True)
    parts = validation_sections(result)
    text_only = write_report(tmp_path / "text", "validation", result.headline(), parts)
    text_pages = count_pdf_pages(text_only.pdf.read_bytes())
    parts[1].figures.append(figures[0])
    paths = write_report(tmp_path, "validation", result.headline(), parts)
    parser = Collector()
    parser.feed(paths.html.read_text(encoding="utf-8"))
    text = " ".join(parser.text)
    assert len(parser.images) == 1
    assert "WARNING" in text and "allowed by the user" in text  # the overlap is stated
    assert "38+100.0" in text and "38+103.0" in text  # the matched defect's peaks, in km+m
    assert format_value(result.headline()["left: RMSE D1 [mm]"]) in text
    assert text_pages >= 1
    assert (
        count_pdf_images(paths.pdf.read_bytes()) == count_pdf_images(text_only.pdf.read_bytes()) + 1
    )  # the figure, in its section


def test_a_section_links_a_page_beside_the_report(tmp_path):
    section = ReportSection(
        "Line map", "A page beside the report.", links=[("open <the> map", "line view.html?a=1&b=2")]
    )
    paths = write_report(tmp_path, "linked", {"runs": 3}, [section])
    parser = Collector()
    parser.feed(paths.html.read_text(encoding="utf-8"))
    assert parser.external == [("a", "line view.html?a=1&b=2")]  # the one address, unescaped by the parser
    assert "open <the> map" in " ".join(parser.text)
    assert count_pdf_pages(paths.pdf.read_bytes()) == 1


# the report's widest tables (issue 21): the three parameter sets of the demo and the line map's runs
WIDE = [
    [
        "parameter set",
        "rail",
        "r D1",
        "RMSE D1 [mm]",
        "r D2",
        "RMSE D2 [mm]",
        "r D1+D2",
        "RMSE D1+D2 [mm]",
        "lag [m]",
        "defects matched / missed / invented",
    ]
] + [
    [label, rail, 0.91234, 0.40567, 0.8123, 0.5223, 0.9, 2.842e-17, -0.61, "3 / 1 / 0"]
    for label in ("sensor model, calibrated", "paper model, calibrated", "paper's Table 2 and 3")
    for rail in ("left", "right")
]
RUNS = [
    [
        "run",
        "started (UTC)",
        "direction",
        "status",
        "correlation",
        "correction rms [m]",
        "registered r",
        "anchor lag [m]",
        "speed range [km/h]",
        "parameter file",
        "outliers [m]",
        "frame error [m]",
        "notes",
    ]
] + [
    [
        f"00{i}-default-line-run-{i}-with-a-long-name",
        "2026-01-10T09:00:00Z",
        "decreasing",
        "registered",
        0.98765,
        0.3456,
        0.97,
        0.12,
        "40-70",
        "parameters-sensor.yaml",
        0.0,
        0.21,
        "registered by its profile in D1, 25 of 29 windows used",
    ]
    for i in range(1, 8)
]


def _ink_columns(page, dpi: int = 144):
    """The page rendered by matplotlib's Agg (its own rendering of the PDF's pages): which pixel columns hold ink."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    page.set_dpi(dpi)
    canvas = FigureCanvasAgg(page)
    canvas.draw()
    image = np.asarray(canvas.buffer_rgba())[:, :, :3]
    page.set_dpi(72)
    return np.flatnonzero((image < 200).any(axis=2).any(axis=0)), image.shape[1]


def _cells_overlap(page) -> list[str]:
    """Texts of one table row that run into the next cell: each cell's drawn extent against its neighbour's start."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    page.set_dpi(144)
    canvas = FigureCanvasAgg(page)
    canvas.draw()
    renderer = canvas.get_renderer()
    boxes = sorted(
        ((t.get_window_extent(renderer), t.get_text()) for t in page.texts if t.get_text()),
        key=lambda b: (-b[0].y1, b[0].x0),
    )
    clashes = []
    for (a, text_a), (b, text_b) in zip(boxes, boxes[1:]):
        same_line = abs(a.y1 - b.y1) < 1.0
        if same_line and a.x1 > b.x0 + 0.5:
            clashes.append(f"{text_a!r} runs into {text_b!r}")
    page.set_dpi(72)
    return clashes


def test_pdf_tables_fit_the_page_wrapped_or_split_never_cut(figures):
    from trackcal.report.document import _blocks
    from trackcal.report.pdf_layout import MARGIN_PT, PAGE_SIZE_IN, layout_pages

    long_text = " ".join(
        ["The identifiability of every parameter is stated in the table above, and its long verdict here."] * 12
    )
    verdict_rows = [
        ["criterion", "target", "left", "right", "source"],
        [
            "largest defect location error [m]",
            "<= 6",
            "0.268 NOT met",
            "0.258 NOT met",
            "trackcal service target (docs/line-map.md)",
        ],
    ]
    parts = [
        ReportSection("Three parameter sets", long_text, [], [WIDE, verdict_rows]),
        ReportSection("Line map", "", [figures[2]], [RUNS]),
    ]
    blocks = _blocks({"parameter set": "sensor model, calibrated"}, parts, [[], [figures[2]]])
    pages = layout_pages("wide", "2026-01-01 00:00 UTC", blocks)
    drawn = " ".join(t.get_text() for page in pages for t in page.texts)
    for table in (WIDE, RUNS):
        header, body = table_rows(table)
        for cell in header + [c for row in body for c in row]:
            for word in cell.split():
                assert word in drawn.split() or any(word.startswith(piece) for piece in drawn.split()), (
                    word
                )  # nothing lost
    assert "2.842e-17" not in drawn and "0.5223" not in drawn  # rounded to what they mean: mm to 0.01
    assert "0.00" in drawn.split() and "0.52" in drawn.split() and "0.912" in drawn.split()
    for page in pages:
        columns, width = _ink_columns(page)
        margin_px = MARGIN_PT / 72.0 / PAGE_SIZE_IN[0] * width
        assert columns.size and columns.min() >= margin_px - 2 and columns.max() <= width - margin_px + 2
        assert _cells_overlap(page) == []


def test_the_report_opens_on_a_verdict_and_the_rails_as_columns(tmp_path, figures):
    from tests.unit.test_validation import small_result
    from trackcal.report.document import glance_section
    from trackcal.report.tables import VERDICT_CRITERIA

    result = small_result(allow_overlap=True)
    glance = glance_section(result, figures[0], {"parameter set": "sensor"})
    header, body = table_rows(glance.tables[0])
    assert header == ["measure", *result.rails]
    rows = {row[0]: row[1:] for row in body}
    for index, rail in enumerate(result.rails):
        assert rows["r D1"][index] == f"{result.rails[rail].agreement['D1'].pearson_r:.3f}"
        assert rows["RMSE D1+D2 [mm]"][index] == f"{result.rails[rail].agreement['D1+D2'].rmse_mm:.2f}"
    # the verdict, checked against the criteria by hand
    failed = sum(
        1
        for c in VERDICT_CRITERIA
        if c.measure.startswith(("r ", "RMSE"))
        for rail, comparison in result.rails.items()
        if not (
            (
                v := (
                    comparison.agreement[c.measure.split()[1]].pearson_r
                    if c.measure.startswith("r ")
                    else comparison.agreement[c.measure.split()[1]].rmse_mm
                )
            )
            >= c.threshold
            if c.at_least
            else v <= c.threshold
        )
    )
    largest = result.defects.largest_distance_m if result.defects is not None else float("nan")
    failed += int(np.isfinite(largest) and largest > 6.0)
    assert ("PASS" in glance.text) == (failed == 0)
    paths = write_report(tmp_path, "validation", {}, [glance] + validation_sections(result))
    parser = Collector()
    parser.feed(paths.html.read_text(encoding="utf-8"))
    text = " ".join(parser.text)
    assert "Headline" not in text and text.index("At a glance") < text.index("Verdict") < text.index(
        "Window and warnings"
    )
