"""`trackcal demo` end to end, on a shortened window of the default line with a small search budget.

The demo runs once a session (the fixture ``demo_runs``, tests/helpers/demo_runs.py)
over the output of an earlier demo; test_writer_faults.py kills copies of it.
"""

import base64
import json
from html.parser import HTMLParser

from tests.helpers.demo_runs import STALE_FILES, USER_FILE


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


def test_demo_end_to_end(demo_runs):
    out = demo_runs.out
    assert demo_runs.returncode == 0, demo_runs.stderr
    printed = demo_runs.stdout
    assert "largest defect location error" in printed and "report:" in printed
    assert (
        f"report: {out / 'validation' / 'report.html'}" in printed
    )  # the paths printed are those of the output, not of its staging folder
    assert ".tmp" not in printed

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
    # the report opens on the verdict and the headline table, rails as columns, numbers rounded to what they mean
    assert text.index("At a glance") < text.index("Verdict:") < text.index("Calibration and identifiability")
    for rail in ("left", "right"):
        for band in ("D1", "D2", "D3", "D1+D2"):
            agreement = metrics["rails"][rail]["agreement"][band]
            assert f"{agreement['pearson_r']:.3f}" in text and f"{agreement['rmse_mm']:.2f}" in text, (rail, band)
    for label in ("defects matched", "defects missed", "defects invented", "t-test p (paper)"):
        assert label in text
    assert (out / "validation" / "report.pdf").read_bytes()[:5] == b"%PDF-"
    assert "Line map: runs registered by their profile" in text
    for name in (
        "parameters-sensor.yaml",
        "parameters-paper.yaml",
        "process/profile.csv",
        "process/defects.csv",
        "line-map.sqlite",
    ):
        assert (out / name).is_file(), name


def test_demo_over_an_earlier_demo_keeps_the_users_files_and_replaces_its_own_folders_whole(demo_runs):
    new, old = demo_runs.new, demo_runs.old
    assert new[USER_FILE] == old[USER_FILE]
    for name in STALE_FILES:
        assert name in old and name not in new, name
    assert all(new[name] != old[name] for name in old if name != USER_FILE and name in new)
    assert not any(name.startswith(".") or "/." in name for name in new)  # no staging folder or temporary file inside
