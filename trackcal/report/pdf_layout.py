"""The PDF report as a document: pages of headings, wrapped paragraphs, real tables and figures, in the HTML's order.

:func:`layout_pages` flows the report's blocks onto A4 pages (matplotlib
figures, one per page) and returns them; :mod:`trackcal.report.document` saves
them to the PDF. Text is measured with the Agg renderer at 72 dpi (one pixel a
point), so what is laid out is what is drawn:

- paragraphs are wrapped to the text width;
- a table is drawn with ruled rows and a shaded header, numbers right-aligned;
  its header cells are wrapped at spaces, long text cells wrapped, and its font
  reduced down to :data:`SMALLEST_TABLE_FONT_PT`; a table still wider than the
  page is split into column groups that each repeat the first column
  ("continued"), never cut; a table longer than the page goes on over the next
  pages with its header repeated;
- a figure is scaled to the text width (and to the page height) and captioned.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from io import BytesIO
from typing import Any, Sequence

__all__ = ["Block", "layout_pages", "PAGE_SIZE_IN", "MARGIN_PT", "SMALLEST_TABLE_FONT_PT"]

PAGE_SIZE_IN = (8.27, 11.69)  # A4 portrait
MARGIN_PT = 43.0  # 0.6 inch
TEXT_PT, HEADING_PT, TITLE_PT = 8.0, 11.0, 14.0
TABLE_FONTS_PT = (7.0, 6.5, 6.0, 5.5)
SMALLEST_TABLE_FONT_PT = TABLE_FONTS_PT[-1]
CELL_PAD_PT = 3.0
MEASURE_DPI = 288.0
MEASURE_MARGIN = 1.02
LONG_CELL_SHARE = 0.35  # a text cell wider than this share of the page is wrapped
NUMBER = re.compile(r"^[<>=+\-\u2212]?\s*[\d.,]+(e[+-]?\d+)?(\s*%)?$|^-$")


@dataclass
class Block:
    """One piece of the flow: ``kind`` is ``heading``, ``text``, ``table``
    (``header``, ``body``) or ``figure`` (``png``, ``text`` the caption)."""

    kind: str
    text: str = ""
    header: Sequence[str] = ()
    body: Sequence[Sequence[str]] = ()
    png: bytes = b""


class _Pages:
    """The page being filled, the cursor (points from the top) and the pages done."""

    def __init__(self, title: str, generated: str):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.font_manager import FontProperties

        self._font = FontProperties
        self.width_pt, self.height_pt = PAGE_SIZE_IN[0] * 72.0, PAGE_SIZE_IN[1] * 72.0
        self.text_width = self.width_pt - 2 * MARGIN_PT
        self.pages: list[Any] = []
        self.title, self.generated = title, generated
        self._canvas = FigureCanvasAgg
        self._measure_cache: dict[tuple[str, float, str], float] = {}
        self.new_page()
        # measured at 288 dpi: hinting at low resolutions widens or narrows text by up to 15 %; the PDF uses the exact
        # metrics, which this matches within 1 % (MEASURE_MARGIN covers the rest)
        from matplotlib.figure import Figure

        measuring = Figure(dpi=MEASURE_DPI)
        FigureCanvasAgg(measuring)
        self._renderer = measuring.canvas.get_renderer()

    def new_page(self) -> None:
        from matplotlib.figure import Figure

        self.figure = Figure(figsize=PAGE_SIZE_IN, dpi=72)
        self._canvas(self.figure)
        self.pages.append(self.figure)
        self.y = MARGIN_PT
        if len(self.pages) == 1:
            self.put(MARGIN_PT, self.y, self.title, TITLE_PT, "bold")
            self.y += TITLE_PT * 1.4
            self.put(MARGIN_PT, self.y, f"generated {self.generated} by trackcal", 7.0, color="0.4")
            self.y += 7.0 * 2.0

    @property
    def bottom(self) -> float:
        return self.height_pt - MARGIN_PT

    def room(self, height: float) -> None:
        if self.y + height > self.bottom and self.y > MARGIN_PT + 1:
            self.new_page()

    def measure(self, text: str, size: float, weight: str = "normal") -> float:
        key = (text, size, weight)
        if key not in self._measure_cache:
            prop = self._font(size=size, weight=weight)
            width_px = self._renderer.get_text_width_height_descent(text, prop, ismath=False)[0]
            self._measure_cache[key] = width_px * 72.0 / MEASURE_DPI * MEASURE_MARGIN
        return self._measure_cache[key]

    def put(
        self, x: float, y: float, text: str, size: float, weight: str = "normal", ha: str = "left", color: str = "0.1"
    ) -> None:
        self.figure.text(
            x / self.width_pt,
            1.0 - y / self.height_pt,
            text,
            fontsize=size,
            weight=weight,
            ha=ha,
            va="top",
            color=color,
            parse_math=False,
        )

    def rule(self, y: float, x0: float, x1: float, width: float = 0.4) -> None:
        from matplotlib.lines import Line2D

        self.figure.add_artist(
            Line2D([x0 / self.width_pt, x1 / self.width_pt], [1 - y / self.height_pt] * 2, linewidth=width, color="0.6")
        )

    def shade(self, x0: float, y0: float, x1: float, y1: float) -> None:
        from matplotlib.patches import Rectangle

        self.figure.add_artist(
            Rectangle(
                (x0 / self.width_pt, 1 - y1 / self.height_pt),
                (x1 - x0) / self.width_pt,
                (y1 - y0) / self.height_pt,
                facecolor="0.92",
                edgecolor="none",
            )
        )

    def wrap(self, text: str, width: float, size: float, weight: str = "normal") -> list[str]:
        """Greedy word wrap to ``width`` points; a word longer than the width is broken."""
        lines: list[str] = []
        current = ""
        for word in text.split():
            candidate = f"{current} {word}" if current else word
            if self.measure(candidate, size, weight) <= width:
                current = candidate
                continue
            if current:
                lines.append(current)
            while self.measure(word, size, weight) > width and len(word) > 1:
                cut = len(word)
                while cut > 1 and self.measure(word[:cut], size, weight) > width:
                    cut -= 1
                lines.append(word[:cut])
                word = word[cut:]
            current = word
        if current or not lines:
            lines.append(current)
        return lines


def _heading(pages: _Pages, text: str) -> None:
    pages.room(HEADING_PT * 3)
    pages.y += HEADING_PT * 0.8
    for line in pages.wrap(text, pages.text_width, HEADING_PT, "bold"):
        pages.put(MARGIN_PT, pages.y, line, HEADING_PT, "bold")
        pages.y += HEADING_PT * 1.35
    pages.y += 2.0


def _paragraph(pages: _Pages, text: str) -> None:
    step = TEXT_PT * 1.35
    for line in pages.wrap(text, pages.text_width, TEXT_PT):
        pages.room(step)
        pages.put(MARGIN_PT, pages.y, line, TEXT_PT)
        pages.y += step
    pages.y += TEXT_PT * 0.6


def _fit_table(pages: _Pages, header: Sequence[str], body: Sequence[Sequence[str]], size: float):
    """Cells as lines and column widths at one font size; the header and long text cells wrapped."""
    columns = max([len(header)] + [len(row) for row in body])
    header = list(header) + [""] * (columns - len(header))
    rows = [list(row) + [""] * (columns - len(row)) for row in body]
    long_cell = LONG_CELL_SHARE * pages.text_width
    body_lines = [
        [pages.wrap(cell, long_cell, size) if pages.measure(cell, size) > long_cell else [cell] for cell in row]
        for row in rows
    ]
    widths = []
    for column in range(columns):
        body_width = max([pages.measure(line, size) for row in body_lines for line in row[column]] or [0.0])
        word_width = max([pages.measure(word, size, "bold") for word in header[column].split()] or [0.0])
        widths.append(max(body_width, word_width) + 2 * CELL_PAD_PT)
    # room to spare: widen the columns whose header wraps towards its one-line width
    natural = [max(w, pages.measure(h, size, "bold") + 2 * CELL_PAD_PT) for h, w in zip(header, widths)]
    spare, needed = pages.text_width - sum(widths), sum(natural) - sum(widths)
    if spare > 0 and needed > 0:
        share = min(1.0, spare / needed)
        widths = [w + share * (n - w) for w, n in zip(widths, natural)]
    header_lines = [
        pages.wrap(h, max(w - 2 * CELL_PAD_PT, 1.0), size, "bold") if h else [""] for h, w in zip(header, widths)
    ]
    return header_lines, body_lines, widths


def _table_pieces(pages: _Pages, header: Sequence[str], body: Sequence[Sequence[str]]):
    """``[(size, header lines, body lines, widths, continued)]``: one piece where the table fits, else column groups."""
    for size in TABLE_FONTS_PT:
        header_lines, body_lines, widths = _fit_table(pages, header, body, size)
        if sum(widths) <= pages.text_width:
            return [(size, header_lines, body_lines, widths, False)]
    # still too wide at the smallest font: column groups, each repeating the first column
    size = SMALLEST_TABLE_FONT_PT
    header_lines, body_lines, widths = _fit_table(pages, header, body, size)
    groups: list[list[int]] = []
    current: list[int] = [0]
    for column in range(1, len(widths)):
        if sum(widths[i] for i in current) + widths[column] > pages.text_width and len(current) > 1:
            groups.append(current)
            current = [0]
        current.append(column)
    groups.append(current)
    pieces = []
    for number, group in enumerate(groups):
        scale = min(1.0, pages.text_width / sum(widths[i] for i in group))  # a single over-wide column: its text wraps
        group_widths = [widths[i] * scale for i in group]
        rewrapped_header = [
            pages.wrap(" ".join(header_lines[i]), w - 2 * CELL_PAD_PT, size, "bold")
            for i, w in zip(group, group_widths)
        ]
        rewrapped_body = [
            [pages.wrap(" ".join(row[i]), w - 2 * CELL_PAD_PT, size) for i, w in zip(group, group_widths)]
            for row in body_lines
        ]
        pieces.append((size, rewrapped_header, rewrapped_body, group_widths, number > 0))
    return pieces


def _row(pages: _Pages, cells: list[list[str]], widths: list[float], size: float, weight: str, shaded: bool) -> None:
    step = size * 1.3
    height = max(len(lines) for lines in cells) * step + 2 * CELL_PAD_PT - (step - size)
    if shaded:
        pages.shade(MARGIN_PT, pages.y, MARGIN_PT + sum(widths), pages.y + height)
    x = MARGIN_PT
    for column, (lines, width) in enumerate(zip(cells, widths)):
        numeric = (
            column > 0 and weight == "normal" and all(NUMBER.match(line.strip()) for line in lines if line.strip())
        )
        for index, line in enumerate(lines):
            y = pages.y + CELL_PAD_PT + index * step
            if numeric:
                pages.put(x + width - CELL_PAD_PT, y, line, size, weight, ha="right")
            else:
                pages.put(x + CELL_PAD_PT, y, line, size, weight)
        x += width
    pages.y += height
    pages.rule(pages.y, MARGIN_PT, MARGIN_PT + sum(widths))


def _row_height(cells: list[list[str]], size: float) -> float:
    step = size * 1.3
    return max(len(lines) for lines in cells) * step + 2 * CELL_PAD_PT - (step - size)


def _table(pages: _Pages, header: Sequence[str], body: Sequence[Sequence[str]]) -> None:
    for size, header_lines, body_lines, widths, continued in _table_pieces(pages, header, body):
        pages.y += 3.0
        if continued:
            pages.room(size * 4)
            pages.put(MARGIN_PT, pages.y, "(table continued: further columns)", size, color="0.4")
            pages.y += size * 1.5
        has_header = any(line for lines in header_lines for line in lines)
        first_row = _row_height(body_lines[0], size) if body_lines else 0.0
        pages.room((_row_height(header_lines, size) if has_header else 0.0) + first_row)
        if has_header:
            pages.rule(pages.y, MARGIN_PT, MARGIN_PT + sum(widths))
            _row(pages, header_lines, widths, size, "bold", True)
        for row in body_lines:
            if pages.y + _row_height(row, size) > pages.bottom:
                pages.new_page()
                if has_header:
                    pages.rule(pages.y, MARGIN_PT, MARGIN_PT + sum(widths))
                    _row(pages, header_lines, widths, size, "bold", True)
            _row(pages, row, widths, size, "normal", False)
        pages.y += 6.0


def _figure(pages: _Pages, png: bytes, caption: str) -> None:
    from matplotlib.image import imread

    image = imread(BytesIO(png), format="png")
    height_px, width_px = image.shape[:2]
    width = pages.text_width
    height = width * height_px / width_px
    usable = pages.bottom - MARGIN_PT - 2 * TEXT_PT
    if height > usable:  # taller than a page: scaled to the page's height
        width, height = width * usable / height, usable
    pages.room(height + 2 * TEXT_PT)
    ax = pages.figure.add_axes(
        (
            MARGIN_PT / pages.width_pt,
            1 - (pages.y + height) / pages.height_pt,
            width / pages.width_pt,
            height / pages.height_pt,
        )
    )
    ax.imshow(image, interpolation="antialiased")
    ax.axis("off")
    pages.y += height + 2.0
    for line in pages.wrap(caption, pages.text_width, 7.0):
        pages.put(MARGIN_PT, pages.y, line, 7.0, color="0.35")
        pages.y += 7.0 * 1.3
    pages.y += TEXT_PT


def layout_pages(title: str, generated: str, blocks: Sequence[Block]) -> list[Any]:
    """The report's pages (matplotlib Figures, A4, 72 dpi), numbered at the foot."""
    pages = _Pages(title, generated)
    for block in blocks:
        if block.kind == "heading":
            _heading(pages, block.text)
        elif block.kind == "text":
            _paragraph(pages, block.text)
        elif block.kind == "table":
            _table(pages, block.header, block.body)
        elif block.kind == "figure":
            _figure(pages, block.png, block.text)
        else:
            raise ValueError(f"unknown block kind {block.kind!r}")
    for number, page in enumerate(pages.pages, start=1):
        page.text(
            0.5,
            0.5 * MARGIN_PT / pages.height_pt,
            f"page {number} of {len(pages.pages)}",
            fontsize=7,
            ha="center",
            va="center",
            color="0.4",
        )
    return pages.pages
