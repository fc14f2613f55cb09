"""`trackcal demo` end to end, on a shortened window of the default line with a small search budget."""

import base64
import json
from html.parser import HTMLParser

from trackcal.cli import main
from trackcal.report.document import format_value


class _Images(HTMLParser):
    def __init__(self):
        super().__init__()
        self.sources = []
        self.text = []

    def handle_starttag(self, tag, attrs):
        if tag == "img":
            self.sources.append(dict(attrs)["src"])

    def handle_data(self, data):
        self.text.append(data)


def test_demo_end_to_end(tmp_path, capsys):
    out = tmp_path / "demo"
    code = main(["demo", "--out", str(out), "--window", "38100:38900", "--trials", "20", "--no-progress"])
    assert code == 0
    printed = capsys.readouterr().out
    assert "largest defect location error" in printed and "report:" in printed

    metrics = json.loads((out / "validation" / "metrics.json").read_text())
    assert metrics["format"] == "trackcal-metrics/1"
    assert metrics["overlap"]["overlaps"] is False
    # the calibrated sensor model must agree with the trolley in D2 far better than chance
    for rail in ("left", "right"):
        assert metrics["rails"][rail]["agreement"]["D2"]["pearson_r"] > 0.8

    html = (out / "validation" / "report.html").read_text()
    parser = _Images()
    parser.feed(html)
    figures = sorted(p.name for p in (out / "validation" / "figures").glob("*.png"))
    assert len(parser.sources) >= len(figures) >= 7
    for source in parser.sources:
        assert source.startswith("data:image/png;base64,")
        assert base64.b64decode(source.split(",", 1)[1])[:8] == b"\x89PNG\r\n\x1a\n"
    text = " ".join(parser.text)
    for label, value in metrics["headline"].items():
        assert label in text
        if value is not None:
            assert format_value(value) in text, label
    assert (out / "validation" / "report.pdf").read_bytes()[:5] == b"%PDF-"
    assert "Line map: runs registered by their profile" in text
    for name in ("parameters-sensor.yaml", "parameters-paper.yaml", "process/profile.csv", "process/defects.csv", "line-map.sqlite"):
        assert (out / name).is_file(), name
