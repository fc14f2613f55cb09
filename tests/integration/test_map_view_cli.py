"""``trackcal map view MAP --out line.html``."""

from __future__ import annotations

import argparse
import importlib.util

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


@pytest.mark.skipif(importlib.util.find_spec("trackcal.linemap.store") is not None, reason="the map store is installed")
def test_without_the_store_the_command_says_so(tmp_path, capsys):
    assert cli.main(["map", "view", str(tmp_path / "line.map"), "--out", str(tmp_path / "x.html")]) == 2
    err = capsys.readouterr().err
    assert "line.map" in err and "trackcal.linemap.store" in err


def test_view_joins_an_existing_map_command():
    parser = argparse.ArgumentParser(prog="trackcal")
    subparsers = parser.add_subparsers(dest="command")
    existing = subparsers.add_parser("map")
    map_commands = existing.add_subparsers(dest="map_command")
    map_commands.add_parser("show").add_argument("map")
    map_view.register(subparsers)
    args = parser.parse_args(["map", "view", "M", "--out", "page.html"])
    assert args.func is map_view.run_view and str(args.out) == "page.html"
    assert parser.parse_args(["map", "show", "M"]).map == "M"


@pytest.mark.slow
def test_validation_report_links_the_line_map(snapshot, tmp_path, monkeypatch, capsys):
    from html.parser import HTMLParser

    from trackcal.io.shipped import LINES_DIR

    monkeypatch.setattr(map_view, "load_map", lambda path: snapshot)
    out = tmp_path / "validation"
    argv = ["validate", str(LINES_DIR / "alicante-l1" / "run"), "--window", "38100:39600", "--out", str(out),
            "--map", str(tmp_path / "line.map")]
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
