"""The line view as a person sees it: headless Chromium driven through Selenium.

One page of a synthetic map the size of the default line (2.4 km, 7 runs) is
opened once; each test then does what a person would: look at it (pixels of
the profile plot), scroll to zoom, click a legend entry, click a row of the
defect table, and reads the result back from Bokeh's document. Skips, saying
what to install, where Chromium or its driver is missing (.ci/run installs
them).
"""

from __future__ import annotations

import io
import time

import numpy as np
import pytest

from tests.helpers.browser import browser_missing, console_errors, open_page, start_chromium
from tests.helpers.line_map import synthetic_snapshot
from trackcal.model.milepost import format_milepost
from trackcal.report.line_view import write_line_view

pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(browser_missing() is not None, reason=f"browser tests skipped: {browser_missing()}"),
]

# Finds the view of a named model in the tree of Bokeh's views.
FIND_VIEW = """
function find(view, name) {
  if (view.model.name === name) return view;
  const children = [...(view.child_views || []), ...(view.renderer_views ? view.renderer_views.values() : [])];
  for (const child of children) { const found = find(child, name); if (found) return found; }
  return null;
}
const root = Object.values(Bokeh.index)[0];
"""

RANGE_JS = "const r = Bokeh.documents[0].get_model_by_name('milepost-range'); return [r.start, r.end];"


@pytest.fixture(scope="module")
def snapshot():
    return synthetic_snapshot(seed=4)


@pytest.fixture(scope="module")
def page(snapshot, tmp_path_factory):
    # 800 display bins: the overview is decimated (3 m bins), the finer copies are full resolution
    summary = write_line_view(snapshot, tmp_path_factory.mktemp("line-view") / "line.html", overview_bins=800)
    # exact: the value given is passed through unchanged, no arithmetic (bin widths from the options)
    assert summary.overview_bin_m == 3.0 and summary.fused_detail_bin_m == summary.run_detail_bin_m == 0.25
    return summary.path


@pytest.fixture(scope="module")
def chromium():
    driver = start_chromium(1400, 1000)
    try:
        yield driver
    finally:
        driver.quit()


@pytest.fixture
def browser(chromium, page):
    """The page, freshly loaded (one browser for the module, one page load per test)."""
    chromium.ready_ms = open_page(chromium, page)
    return chromium


def _model(driver, name: str, attribute: str):
    return driver.execute_script(f"return Bokeh.documents[0].get_model_by_name('{name}').{attribute};")


def _frame_box(driver, renderer_name: str) -> tuple[float, float, float, float]:
    """Viewport box (x, y, width, height) of the data frame of the plot holding a renderer."""
    return tuple(
        driver.execute_script(
            FIND_VIEW
            + f"""
const plot = find(root, '{renderer_name}').parent;
plot.el.scrollIntoView({{block: 'center'}});
const r = plot.el.getBoundingClientRect(), f = plot.frame.bbox;
return [r.x + f.x, r.y + f.y, f.width, f.height];"""
        )
    )


def _frame_pixels(driver, renderer_name: str) -> np.ndarray:
    from matplotlib.image import imread

    x, y, w, h = _frame_box(driver, renderer_name)
    image = imread(io.BytesIO(driver.get_screenshot_as_png()), format="png")[..., :3]
    return image[int(y) + 2 : int(y + h) - 2, int(x) + 2 : int(x + w) - 2]


def test_page_loads_without_console_error(browser, snapshot):
    assert browser.ready_ms > 0
    log = browser.get_log("browser")
    assert [entry for entry in log if entry["level"] in ("SEVERE", "WARNING")] == []
    roots = browser.execute_script("return Bokeh.documents[0].roots().map(r => r.name);")
    assert roots == ["line-view"]
    # every run is a glyph on the page
    for record in snapshot.runs:
        assert _model(browser, f"run-{record.run_id}-left", "visible") is True


def test_profile_plot_is_drawn(browser):
    pixels = _frame_pixels(browser, "fused-left")
    assert pixels.shape[0] > 100 and pixels.shape[1] > 600
    grey = pixels.mean(axis=2)
    assert grey.var() > 1e-3  # not a blank canvas
    # the fused profile (black) is drawn across the whole width of the frame
    dark_columns = (grey < 0.25).any(axis=0)
    assert dark_columns.mean() > 0.95
    # hide every curve: the frame goes (nearly) blank, so the pixels above were the profile
    browser.execute_script("""
const doc = Bokeh.documents[0];
const prefixes = ['fused-', 'run-', 'band-', 'trolley-', 'defect-markers'];
doc.all_models.forEach(m => { if (m.name && prefixes.some(p => m.name.startsWith(p))) m.visible = false; });""")
    time.sleep(0.3)
    hidden = _frame_pixels(browser, "fused-left").mean(axis=2)
    assert (hidden < 0.25).any(axis=0).mean() < 0.05
    assert console_errors(browser) == []


def test_milepost_ticks_read_as_format_milepost(browser):
    for ticks in ([38000.0, 38500.0, 39000.0], [37999.7, 38000.2], [38000.25, 38000.5, 38000.75]):
        shown = browser.execute_script(
            "return Bokeh.documents[0].get_model_by_name('milepost-formatter').doFormat(arguments[0], {loc: 0});", ticks
        )
        step = abs(ticks[1] - ticks[0])
        decimals = next(d for d in range(4) if abs(step * 10**d - round(step * 10**d)) < 1e-6 or d == 3)
        assert shown == [format_milepost(t, decimals) for t in ticks]


def test_wheel_zoom_narrows_the_view_and_shows_full_resolution(browser, snapshot):
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.actions.wheel_input import ScrollOrigin

    start, end = browser.execute_script(RANGE_JS)
    assert (start, end) == (snapshot.milepost_m[0], snapshot.milepost_m[-1])
    x, y, w, h = _frame_box(browser, "fused-left")
    centre = start + (end - start) * 0.5
    wheel = ScrollOrigin.from_viewport(int(x + w / 2), int(y + h / 2))
    ActionChains(browser).scroll_from_origin(wheel, 0, -300).perform()
    time.sleep(0.2)
    zoomed = browser.execute_script(RANGE_JS)
    assert zoomed[1] - zoomed[0] < 0.7 * (end - start)
    assert zoomed[0] < centre < zoomed[1]
    assert _model(browser, "fused-left-source", "tags") == ["overview"]  # still wider than the finer copy's span
    for _ in range(10):  # on, to a view narrow enough for the full-resolution copy (200 m)
        if zoomed[1] - zoomed[0] <= 200.0:
            break
        ActionChains(browser).scroll_from_origin(wheel, 0, -300).perform()
        time.sleep(0.2)
        zoomed = browser.execute_script(RANGE_JS)
    assert zoomed[1] - zoomed[0] <= 200.0 and zoomed[0] < centre < zoomed[1]
    # the shown fused profile is now the full-resolution copy around the view
    xs = np.array(
        browser.execute_script("return Array.from(Bokeh.documents[0].get_model_by_name('fused-left-source').data.x);")
    )
    spacing = float(snapshot.milepost_m[1] - snapshot.milepost_m[0])
    assert np.allclose(np.diff(xs), spacing)
    assert xs[0] <= zoomed[0] and xs[-1] >= zoomed[1]
    # zoomed out again (reset), the overview is back
    browser.execute_script("Bokeh.documents[0].get_model_by_name('milepost-range').setv({start: 37642, end: 40038});")
    assert _model(browser, "fused-left-source", "tags") == ["overview"]
    assert (
        browser.execute_script("return Bokeh.documents[0].get_model_by_name('fused-left-source').data.x.length;")
        < 3 * 800
    )
    # driving the range from the model works the same way, and reads back
    browser.execute_script("Bokeh.documents[0].get_model_by_name('milepost-range').setv({start: 38200, end: 38300});")
    assert browser.execute_script(RANGE_JS) == [38200, 38300]
    assert console_errors(browser) == []


LEGEND_GLYPHS_JS = (
    FIND_VIEW
    + """
return ['legend-left', 'legend-right'].map(name => find(root, name).entries.map(entry => {
  const canvas = entry.glyph.canvas;
  const pixels = canvas.getContext('2d').getImageData(0, 0, canvas.width, canvas.height).data;
  for (let i = 3; i < pixels.length; i += 4) if (pixels[i] > 0) return true;
  return false;
}));"""
)


def test_legend_keeps_its_glyphs_after_a_zoom(browser):
    before = browser.execute_script(LEGEND_GLYPHS_JS)
    assert all(all(entries) for entries in before) and len(before[0]) > 4
    browser.execute_script("Bokeh.documents[0].get_model_by_name('milepost-range').setv({start: 38300, end: 38500});")
    time.sleep(0.3)
    assert browser.execute_script(LEGEND_GLYPHS_JS) == before


def test_legend_click_hides_a_run_everywhere(browser, snapshot):
    run_id = snapshot.runs[2].run_id
    find_entry = (
        FIND_VIEW
        + f"""
const legend = find(root, 'legend-left');
for (const e of legend.entries)
  if (e.el.textContent.trim() === '{run_id}') {{ e.el.scrollIntoView({{block: 'center'}}); return e.el; }}
return null;"""
    )
    entry = browser.execute_script(find_entry)
    assert entry is not None
    entry.click()
    time.sleep(0.2)
    for name in (f"run-{run_id}-left", f"run-{run_id}-right", f"correction-{run_id}", f"sd-{run_id}-left"):
        assert _model(browser, name, "visible") is False, name
    other = snapshot.runs[1].run_id
    assert _model(browser, f"run-{other}-left", "visible") is True
    browser.execute_script(find_entry).click()  # the legend redraws its entries after a click
    time.sleep(0.2)
    assert _model(browser, f"run-{run_id}-right", "visible") is True
    assert console_errors(browser) == []


def test_defect_row_click_moves_the_view_to_it(browser, snapshot):
    fused = sorted((d for d in snapshot.defects if d.run_id is None), key=lambda d: (d.peak_milepost_m, d.rail))
    assert len(fused) >= 3
    for row in (2, 0):
        cell = browser.execute_script(
            FIND_VIEW
            + f"""
const table = find(root, 'defect-table');
const cell = table.shadow_el.querySelectorAll('.slick-row')[{row}].querySelector('.slick-cell');
cell.scrollIntoView({{block: 'center'}});
return cell;"""
        )
        cell.click()
        time.sleep(0.2)
        start, end = browser.execute_script(RANGE_JS)
        peak = fused[row].peak_milepost_m
        assert start < peak < end
        assert abs((start + end) / 2 - peak) < 1e-6
        assert end - start <= max(80.0, 6.0 * (fused[row].end_m - fused[row].start_m)) + 1e-6
    assert console_errors(browser) == []


def test_the_default_line_processed_for_real_opens_with_every_part(chromium, tmp_path):
    from tests.helpers.line_map import processed_default_line_snapshot

    snapshot = processed_default_line_snapshot()
    page = write_line_view(snapshot, tmp_path / "default-line.html").path
    open_page(chromium, page)
    assert [e for e in chromium.get_log("browser") if e["level"] in ("SEVERE", "WARNING")] == []
    names = chromium.execute_script("return [...Bokeh.documents[0].all_models].filter(m => m.name).map(m => m.name);")
    for name in (
        "fused-left",
        "fused-right",
        "band-left",
        "trolley-left",
        "trolley-right",
        "run-run-01-left",
        "correction-run-01",
        "sd-run-01-left",
        "defect-table",
        "defect-markers-left",
        "header",
        "trend-by-date",
        "trend-slope-note",
    ):
        assert name in names, name
    rows = chromium.execute_script(
        "return Bokeh.documents[0].get_model_by_name('defect-table-source').data.peak_milepost_m.length;"
    )
    assert rows == len(snapshot.defects) > 0
    grey = _frame_pixels(chromium, "fused-right").mean(axis=2)
    assert (grey < 0.25).any(axis=0).mean() > 0.95


def test_the_defect_tracks_table_lists_the_growing_dip_and_goes_to_it(chromium, tmp_path):
    from tests.helpers.linemap_runs import DIP_M, growing_dip_map, track
    from trackcal.linemap.store import load_snapshot

    path = tmp_path / "line.map"
    growing_dip_map(path, track(seed=11))
    page = write_line_view(load_snapshot(path), tmp_path / "tracks.html").path
    open_page(chromium, page)
    assert console_errors(chromium) == []
    text = chromium.execute_script(
        FIND_VIEW
        + """
const table = find(root, 'defect-track-table');
const row = table.shadow_el.querySelectorAll('.slick-row')[0];
row.scrollIntoView({block: 'center'});
return row.innerText;"""
    )
    where, rail = text.split("\n")[:2]  # the most urgent place, as the reader sees it
    km, metres = where.split("+")
    assert rail == "right" and abs(1000 * int(km) + float(metres) - DIP_M) < 10
    cell = chromium.execute_script(
        FIND_VIEW
        + """
return find(root, 'defect-track-table').shadow_el.querySelectorAll('.slick-row')[0].querySelector('.slick-cell');"""
    )
    cell.click()
    time.sleep(0.2)
    start, end = chromium.execute_script(RANGE_JS)
    assert start < DIP_M < end and end - start <= 80.0 + 1e-6
    assert console_errors(chromium) == []
