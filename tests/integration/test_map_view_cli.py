"""``trackcal map view MAP --out line.html``."""

from __future__ import annotations

import pytest

from tests.helpers.line_map import synthetic_snapshot
from trackcal import cli
from trackcal.commands import map_view


@pytest.fixture(scope="module")
def snapshot():
    return synthetic_snapshot(length_m=600.0, start_m=37700.0, run_count=3, dip_count=3, seed=2)


def test_map_view_writes_the_page(snapshot, tmp_path, monkeypatch, capsys):
    seen = []

    def load(path):
        seen.append(path)
        return snapshot

    monkeypatch.setattr(map_view, "load_map", load)
    out = tmp_path / "pages" / "line.html"
    assert cli.main(["map", "view", str(tmp_path / "line.map"), "--out", str(out), "--overview-bins", "200"]) == 0
    assert seen == [tmp_path / "line.map"]
    text = out.read_text(encoding="utf-8")
    assert "<title>line map: alicante-l1 (synthetic)</title>" in text
    printed = capsys.readouterr().out
    assert "3 runs" in printed and str(out) in printed


def test_bad_options_are_one_clear_error(snapshot, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(map_view, "load_map", lambda path: snapshot)
    assert cli.main(["map", "view", "m", "--out", str(tmp_path / "x.html"), "--overview-bins", "3"]) == 2
    assert "--overview-bins must be at least 10" in capsys.readouterr().err
    assert not (tmp_path / "x.html").exists()


def test_a_map_without_runs_is_one_error_naming_it(tmp_path, capsys):
    from trackcal.linemap.store import _create

    empty = tmp_path / "new.map"
    _create(empty, "EPSG:23030 reference 40038.000 m at (747864.700, 4270939.000)", 0.25)  # as the first add makes it
    before = empty.read_bytes()
    assert cli.main(["map", "view", str(empty), "--out", str(tmp_path / "line.html")]) == 2
    assert f"{empty}: the map holds no run: nothing to view" in capsys.readouterr().err
    # exact: the file must be left untouched, byte for byte (nothing computed is compared)
    assert not (tmp_path / "line.html").exists() and empty.read_bytes() == before


def test_view_is_an_action_of_map():
    parser = cli.build_parser()
    args = parser.parse_args(["map", "view", "M", "--out", "page.html"])
    assert args.action == "view" and str(args.out) == "page.html"
    assert parser.parse_args(["map", "show", "M"]).action == "show"


def test_a_map_from_the_store_becomes_a_page(tmp_path, capsys):
    """The default line's run processed into a real map (trackcal process --map), then trackcal map view."""
    from trackcal.io.shipped import LINES_DIR

    the_map = tmp_path / "line.map"
    assert (
        cli.main(
            ["process", str(LINES_DIR / "alicante-l1" / "run"), "--map", str(the_map), "--out", str(tmp_path / "run")]
        )
        == 0
    )
    out = tmp_path / "line.html"
    assert cli.main(["map", "view", str(the_map), "--out", str(out)]) == 0
    page = out.read_text(encoding="utf-8")
    assert "alicante" in page.lower() and "1 runs" in capsys.readouterr().out
    # a file that is not a map: one clear error naming it, no page
    bad = tmp_path / "not-a.map"
    bad.write_text("not a map", encoding="utf-8")
    assert cli.main(["map", "view", str(bad), "--out", str(tmp_path / "bad.html")]) == 2
    assert str(bad) in capsys.readouterr().err
    assert not (tmp_path / "bad.html").exists()


@pytest.mark.slow
def test_validation_report_links_the_line_map(snapshot, tmp_path, monkeypatch, capsys):
    from html.parser import HTMLParser

    from trackcal.io.shipped import LINES_DIR

    monkeypatch.setattr(map_view, "load_map", lambda path: snapshot)
    out = tmp_path / "validation"
    argv = [
        "validate",
        str(LINES_DIR / "alicante-l1" / "run"),
        "--window",
        "38100:39600",
        "--out",
        str(out),
        "--map",
        str(tmp_path / "line.map"),
    ]
    assert cli.main(argv) == 0
    assert str(out / "line.html") in capsys.readouterr().out

    class Links(HTMLParser):
        def __init__(self):
            super().__init__()
            self.addresses = []

        def handle_starttag(self, tag, attrs):
            if tag == "a":
                self.addresses.append(dict(attrs)["href"])

    links = Links()
    report = (out / "report.html").read_text(encoding="utf-8")
    links.feed(report)
    assert links.addresses == ["line.html"]
    assert "Line map" in report and snapshot.runs[0].run_id in report
    page = (out / "line.html").read_text(encoding="utf-8")
    assert "Bokeh" in page and snapshot.line in page
