"""The validation report: one self-contained HTML file and the same as a PDF.

The HTML has the headline numbers first, then one section after another
(text, tables, figures); figures are embedded as base64 PNG (``data:`` URIs)
and the CSS is inline, so the file needs nothing else and can be mailed to a
colleague. The PDF is the same document in the same order, laid out on A4
pages by :mod:`trackcal.report.pdf_layout` (wrapped paragraphs, ruled tables
that fit the page, figures at the text width). Table cells are rounded by
their column's unit (:func:`format_cell`). Both are rendered in memory first and then written
atomically (:func:`trackcal.io.atomic.atomic_write_bytes`: a temporary file in
the output folder, then ``os.replace``), so a failure leaves no half-written
file.
"""

from __future__ import annotations

import base64
import html
import math
import os
from dataclasses import dataclass, field
from datetime import datetime, timezone
from io import BytesIO
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from trackcal.io.atomic import atomic_write_bytes
from trackcal.report.figures import figure_png_bytes
from trackcal.report.pdf_layout import Block, layout_pages
from trackcal.report.tables import (
    VERDICT_CRITERIA,
    agreement_rows,
    defect_rows,
    headline_table,
    track_quality_rows,
    verdict,
)
from trackcal.validation.result import ValidationResult

__all__ = [
    "ReportSection",
    "ReportPaths",
    "format_value",
    "format_cell",
    "table_rows",
    "write_report",
    "validation_sections",
    "line_view_section",
    "glance_section",
]

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"

CSS = """
body { font-family: -apple-system, "Segoe UI", Helvetica, Arial, sans-serif; margin: 2em auto; max-width: 1100px;
       color: #222; line-height: 1.45; padding: 0 1em; }
h1 { font-size: 1.6em; border-bottom: 2px solid #444; padding-bottom: .2em; }
h2 { font-size: 1.25em; margin-top: 2em; border-bottom: 1px solid #bbb; }
table { border-collapse: collapse; margin: .8em 0; font-size: .9em; }
th, td { border: 1px solid #ccc; padding: .25em .6em; text-align: right; }
th { background: #f0f0f0; }
td.label, th.label { text-align: left; }
table.headline td.value { font-weight: bold; font-size: 1.05em; }
figure { margin: 1em 0; }
figure img { max-width: 100%; height: auto; border: 1px solid #ddd; }
figcaption { font-size: .85em; color: #555; }
p.meta { color: #777; font-size: .85em; }
"""


@dataclass
class ReportSection:
    """One section of the report.

    Attributes
    ----------
    title
        Section heading.
    text
        Plain text; blank lines separate paragraphs (HTML-escaped).
    figures
        matplotlib ``Figure`` objects or PNG bytes.
    tables
        ``pandas.DataFrame`` objects or lists of rows: dicts (keys are the
        columns) or sequences (the first is the header).
    links
        ``(label, address)`` pairs: links in the HTML (an address relative
        to the report's folder, e.g. an interactive page written beside it),
        ``label: address`` lines in the PDF.
    """

    title: str
    text: str = ""
    figures: list[Any] = field(default_factory=list)
    tables: list[Any] = field(default_factory=list)
    links: list[tuple[str, str]] = field(default_factory=list)


@dataclass(frozen=True)
class ReportPaths:
    """Where :func:`write_report` wrote the report."""

    html: Path
    pdf: Path


def format_value(value: Any) -> str:
    """How numbers read in the report: 4 significant digits, ``-`` for missing.

    ``0.99923 -> "0.9992"``, ``6.0 -> "6"``, ``38100.5 -> "38100.5"``
    (from 1000 up to 1e6 to 0.1, so that mileposts keep their metres),
    ``1234567.0 -> "1.235e+06"``, ``True -> "yes"``, ``None`` or NaN
    ``-> "-"``; strings as given.
    """
    if value is None:
        return "-"
    if isinstance(value, (bool, np.bool_)):
        return "yes" if value else "no"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        value = float(value)
        if not math.isfinite(value):
            return "-"
        if 1000.0 <= abs(value) < 1e6:
            text = f"{value:.1f}"
            return text[:-2] if text.endswith(".0") else text
        return f"{value:.4g}"
    return str(value)


def format_cell(column: str, value: Any) -> str:
    """A table cell rounded to what its column means: mm and m to 0.01, correlations and ratios to 0.001, p-values to
    0.001 (``< 0.001`` below); other numbers as :func:`format_value`, with magnitudes under 1e-9 read as 0."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (float, np.floating)):
        return format_value(value)
    value = float(value)
    if not math.isfinite(value):
        return "-"
    name = column.lower()
    if "[mm" in name or "[m]" in name or "[m " in name or "[%" in name:
        return f"{value:.2f}"
    if name in ("r", "sd ratio") or name.startswith("r ") or "correlation" in name or "ratio" in name:
        return f"{value:.3f}"
    if name == "p" or name.startswith("p ") or " p " in f" {name} " or "p-value" in name or "p value" in name:
        return "< 0.001" if 0 <= value < 0.001 else f"{value:.3f}"
    return format_value(0.0 if abs(value) < 1e-9 else value)


def table_rows(table: Any) -> tuple[list[str], list[list[str]]]:
    """Header and formatted body of a DataFrame or a list of rows."""
    try:
        import pandas as pd
    except ImportError:  # pandas is a dependency, but the report should not need it
        pd = None
    if pd is not None and isinstance(table, pd.DataFrame):
        header = [str(c) for c in table.columns]
        body = [[format_cell(h, v) for h, v in zip(header, row)] for row in table.itertuples(index=False, name=None)]
        return header, body
    rows = list(table)
    if not rows:
        return [], []
    if all(isinstance(row, Mapping) for row in rows):
        header: list[str] = []
        for row in rows:
            header.extend(str(key) for key in row if str(key) not in header)
        keyed = [{str(k): v for k, v in row.items()} for row in rows]
        return header, [[format_cell(name, row.get(name)) for name in header] for row in keyed]
    if any(isinstance(row, (str, bytes)) or not isinstance(row, Sequence) for row in rows):
        raise TypeError("a table must be a DataFrame or a list of rows (dicts or sequences, the first the header)")
    header = [str(v) for v in rows[0]]
    return header, [
        [format_cell(header[i] if i < len(header) else "", v) for i, v in enumerate(row)] for row in rows[1:]
    ]


def _png(figure: Any, dpi: int) -> bytes:
    if isinstance(figure, (bytes, bytearray)):
        data = bytes(figure)
        if not data.startswith(PNG_SIGNATURE):
            raise ValueError("figure bytes are not a PNG image")
        return data
    if hasattr(figure, "savefig"):
        return figure_png_bytes(figure, dpi=dpi)
    raise TypeError(f"a figure must be a matplotlib Figure or PNG bytes, got {type(figure).__name__}")


def _figure_caption(figure: Any, section: ReportSection, index: int) -> str:
    label = ""
    if hasattr(figure, "get_suptitle"):
        label = figure.get_suptitle()
    if not label and hasattr(figure, "axes") and figure.axes:
        label = figure.axes[0].get_title()
    return f"{section.title}, figure {index + 1}" + (f": {label}" if label else "")


def _html_table(header: list[str], body: list[list[str]], css_class: str = "") -> str:
    escape = html.escape
    lines = [f'<table class="{css_class}">' if css_class else "<table>"]
    if header:
        lines.append(
            "<tr>"
            + "".join(f'<th class="{"label" if i == 0 else ""}">{escape(h)}</th>' for i, h in enumerate(header))
            + "</tr>"
        )
    for row in body:
        lines.append(
            "<tr>"
            + "".join(f'<td class="{"label" if i == 0 else ""}">{escape(c)}</td>' for i, c in enumerate(row))
            + "</tr>"
        )
    lines.append("</table>")
    return "\n".join(lines)


def _paragraphs(text: str) -> list[str]:
    return [" ".join(block.split()) for block in text.strip().split("\n\n") if block.strip()]


def _render_html(
    title: str, headline: Mapping[str, Any], sections: Sequence[ReportSection], pngs: list[list[bytes]], generated: str
) -> str:
    escape = html.escape
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en">',
        "<head>",
        '<meta charset="utf-8">',
        f"<title>{escape(title)}</title>",
        f"<style>{CSS}</style>",
        "</head>",
        "<body>",
        f"<h1>{escape(title)}</h1>",
        f'<p class="meta">generated {escape(generated)} by trackcal</p>',
    ]
    if headline:
        parts += ['<section id="headline">', "<h2>Headline</h2>", '<table class="headline">']
        for label, value in headline.items():
            parts.append(
                f'<tr><td class="label">{escape(str(label))}</td><td '
                f'class="value">{escape(format_value(value))}</td></tr>'
            )
        parts += ["</table>", "</section>"]
    for number, (section, section_pngs) in enumerate(zip(sections, pngs), start=1):
        parts.append(f'<section id="section-{number}">')
        parts.append(f"<h2>{escape(section.title)}</h2>")
        parts.extend(f"<p>{escape(p)}</p>" for p in _paragraphs(section.text))
        for label, address in section.links:
            parts.append(f'<p class="link"><a href="{escape(address, quote=True)}">{escape(label)}</a></p>')
        for table in section.tables:
            parts.append(_html_table(*table_rows(table)))
        for index, (figure, png) in enumerate(zip(section.figures, section_pngs)):
            caption = escape(_figure_caption(figure, section, index))
            encoded = base64.b64encode(png).decode("ascii")
            parts.append(
                f'<figure><img src="data:image/png;base64,{encoded}" '
                f'alt="{caption}"><figcaption>{caption}</figcaption></figure>'
            )
        parts.append("</section>")
    parts += ["</body>", "</html>", ""]
    return "\n".join(parts)


def _blocks(headline: Mapping[str, Any], sections: Sequence[ReportSection], pngs: list[list[bytes]]) -> list[Block]:
    """The PDF's flow, in the HTML's order: the headline table, then per section its text, links, tables and figures."""
    blocks: list[Block] = []
    if headline:
        blocks += [
            Block("heading", "Headline"),
            Block("table", header=[], body=[[str(k), format_value(v)] for k, v in headline.items()]),
        ]
    for section, section_pngs in zip(sections, pngs):
        blocks.append(Block("heading", section.title))
        blocks += [Block("text", paragraph) for paragraph in _paragraphs(section.text)]
        blocks += [Block("text", f"{label}: {address}") for label, address in section.links]
        for table in section.tables:
            header, body = table_rows(table)
            if header or body:
                blocks.append(Block("table", header=header, body=body))
        for index, (figure, png) in enumerate(zip(section.figures, section_pngs)):
            blocks.append(Block("figure", _figure_caption(figure, section, index), png=png))
    return blocks


def _generated_time() -> str:
    """Now, or the time of ``SOURCE_DATE_EPOCH`` [s since 1970, UTC] where set (reproducible builds' convention)."""
    epoch = os.environ.get("SOURCE_DATE_EPOCH", "").strip()
    moment = datetime.now(timezone.utc)
    if epoch.isdigit():
        moment = datetime.fromtimestamp(int(epoch), timezone.utc)
    return moment.strftime("%Y-%m-%d %H:%M UTC")


def _pdf_bytes(
    title: str, headline: Mapping[str, Any], sections: Sequence[ReportSection], pngs: list[list[bytes]], generated: str
) -> bytes:
    """The PDF rendered in memory (:func:`trackcal.report.pdf_layout.layout_pages`)."""
    from matplotlib.backends.backend_pdf import PdfPages

    pages = layout_pages(title, generated, _blocks(headline, sections, pngs))
    buffer = BytesIO()
    # no CreationDate: the page says when it was generated, and the bytes stay reproducible within that minute
    with PdfPages(buffer, metadata={"Title": title, "Creator": "trackcal", "CreationDate": None}) as pdf:
        for page in pages:
            pdf.savefig(page)
    return buffer.getvalue()


def write_report(
    out_dir: str | Path,
    title: str,
    headline: Mapping[str, Any],
    sections: Sequence[ReportSection],
    *,
    stem: str = "report",
    dpi: int = 120,
    generated: str | None = None,
) -> ReportPaths:
    """Write ``<stem>.html`` (self-contained) and ``<stem>.pdf`` into ``out_dir``.

    Parameters
    ----------
    out_dir
        Output folder (created if missing).
    title
        Report title.
    headline
        ``{label: value}`` shown first (e.g.
        :meth:`trackcal.validation.result.ValidationResult.headline`); values are
        formatted by :func:`format_value`.
    sections
        :class:`ReportSection` objects, in order.
    stem
        File name without suffix.
    dpi
        Resolution of the embedded PNGs.
    generated
        Time stamp printed in the report (default: now, UTC, ISO 8601);
        pass a fixed one for byte-reproducible HTML.

    Returns
    -------
    ReportPaths
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    sections = list(sections)
    for index, section in enumerate(sections):
        if not isinstance(section, ReportSection):
            raise TypeError(f"sections[{index}] must be a ReportSection, got {type(section).__name__}")
    generated = generated or _generated_time()
    pngs = [[_png(figure, dpi) for figure in section.figures] for section in sections]
    document = _render_html(title, headline, sections, pngs, generated)

    # render both in memory first: a failure while rendering leaves no file at all
    pdf = _pdf_bytes(title, headline, sections, pngs, generated)
    paths = ReportPaths(out_dir / f"{stem}.html", out_dir / f"{stem}.pdf")
    atomic_write_bytes(paths.html, document.encode("utf-8"))
    atomic_write_bytes(paths.pdf, pdf)
    return paths


def validation_sections(result: ValidationResult) -> list[ReportSection]:
    """Report sections of a :class:`trackcal.validation.result.ValidationResult`, without figures.

    Window and overlap, every warning, and the tables of agreement per band,
    track quality per segment and defect matching. Append figures to the
    sections' ``figures`` lists (or add sections) before :func:`write_report`.
    """
    window = result.window_m
    overview = [f"Validation window {window[0]:.1f}-{window[1]:.1f} m ({window[1] - window[0]:.1f} m)."]
    if result.overlap is not None:
        overview.append(result.overlap.message())
    notes = result.warnings()
    text = " ".join(overview) + ("\n\n" + "\n\n".join(notes) if notes else "")
    sections = [
        ReportSection("Window and warnings", text),
        ReportSection(
            "Agreement per band",
            "Inertial against trolley, unfiltered (raw) and in each EN 13848 band; differences are inertial - trolley; "
            "a positive lag means the inertial profile lies ahead (towards increasing milepost).",
            tables=[agreement_rows(result)],
        ),
        ReportSection(
            "Track quality",
            "Standard deviation of the D1 longitudinal level per 200 m segment (EN 13848-6 style).",
            tables=[track_quality_rows(result)],
        ),
    ]
    if result.defects is not None:
        d = result.defects
        sections.append(
            ReportSection(
                "Defect location",
                f"{len(d.pairs)} of {d.reference_count} trolley defects matched within {d.max_distance_m:g} m by the "
                f"{d.found_count} inertial ones; {len(d.missed)} missed, {len(d.invented)} invented.",
                tables=[defect_rows(result)] if (d.pairs or d.missed or d.invented) else [],
            )
        )
    return sections


def line_view_section(summary: Any, snapshot: Any, address: str) -> ReportSection:
    """The report's section on a line map: what it holds and a link to its interactive page.

    Parameters
    ----------
    summary
        :class:`trackcal.report.line_view.LineViewSummary` of the page.
    snapshot
        The map (:class:`trackcal.linemap.snapshot.MapSnapshot`).
    address
        Where the page is, relative to the report (e.g. ``"line.html"``).
    """
    milepost = np.asarray(snapshot.milepost_m, dtype=float)
    fused = sum(1 for d in snapshot.defects if d.run_id is None)
    frame = ", ".join(f"{key}: {value}" for key, value in snapshot.frame.items()) or "not recorded"
    text = (
        f"Line map of {snapshot.line}: {len(snapshot.runs)} "
        f"registered runs over {milepost[0]:.1f}-{milepost[-1]:.1f} m, "
        f"{fused} NRV defects on the fused profile; frame: {frame}.\n\n"
        "The interactive page (one self-contained HTML file, opens offline) shows, on one zoomable milepost axis, the "
        "fused profile of each rail with its uncertainty band, every run (switchable), the trolley, the defects with a "
        "table that jumps to each, the position correction of every run and the standard deviation per 200 m with "
        f"its trend. Curves are min-max decimated in bins of {summary.overview_bin_m:g} m over the whole line; the "
        f"fused profiles in bins of {summary.fused_detail_bin_m:g} m and the runs of {summary.run_detail_bin_m:g} m "
        f"in narrower views (a bin of the grid spacing is full resolution); "
        f"the page is {summary.size_bytes / 1e6:.1f} MB."
    )
    rows = [["run", "started (UTC)", "direction", "status", "correlation", "correction rms [m]"]]
    rows += [
        [r.run_id, r.started_utc or "-", r.direction, r.status, r.correlation, r.correction_rms_m]
        for r in snapshot.runs
    ]
    return ReportSection(
        "Line map", text, tables=[rows], links=[(f"open the interactive line map ({address})", address)]
    )


def glance_section(
    result: ValidationResult, profile_figure: Any = None, context: Mapping[str, Any] | None = None
) -> ReportSection:
    """The report's opening: the verdict against the stated criteria, the headline table with the rails as columns
    (r and RMSE per band, t-tests, defects found, matched,
    missed, invented, their largest location error), the verdict's
    table, then the profile figure. ``context`` (e.g. parameter set, stretch, window) is one line above."""
    sentence, criteria_rows = verdict(result)
    window = result.window_m
    lines = [f"Verdict: {sentence}."]
    facts = [f"validation window {window[0]:.1f}-{window[1]:.1f} m"] + [
        f"{k} {format_value(v)}" for k, v in (context or {}).items()
    ]
    lines.append("; ".join(facts) + ".")
    lines.append(
        "Criteria: "
        + "; ".join(
            f"{c.measure} {'>=' if c.at_least else '<='} {c.threshold:g} ({c.source})" for c in VERDICT_CRITERIA
        )
        + ". Every figure of metrics.json, and the notes on each, follow below."
    )
    return ReportSection(
        "At a glance",
        "\n\n".join(lines),
        figures=[profile_figure] if profile_figure is not None else [],
        tables=[headline_table(result), criteria_rows],
    )
