"""Property: whatever the corruption of an input, a command gives a clean result or one
TrackcalError naming the file, and never a traceback nor a partial output.

The corruptions and the verdict are in tests/helpers/fuzzing.py (bytes,
cells, rows, columns, YAML keys and values, encodings, line endings, huge and
tiny values, truncation). A few derandomised examples per input kind here;
benchmarks/bench_fuzz.py runs thousands.
"""

from __future__ import annotations

import random
from pathlib import Path

import pytest

from tests.helpers.fuzzing import KINDS, NASTY, check_kind_with_hypothesis, corrupt

# Examples per kind: the readers alone cost ~15 ms a case, process ~0.1 s, simulate up to 0.7 s.
EXAMPLES = {
    name: 40
    if "(read)" in name
    or name.startswith(
        ("parameter file (show", "parameter file (diff", "parameter file (conv", "experiment", "simulator config (load")
    )
    else 12
    for name in KINDS
}
EXAMPLES["simulator config (simulate)"] = 8


@pytest.mark.parametrize("name", sorted(KINDS))
def test_corrupted_input_gives_a_clean_result_or_one_named_error(name):
    check_kind_with_hypothesis(KINDS[name], EXAMPLES[name])


def test_the_corruptions_change_the_bytes_and_cover_the_named_families():
    rng = random.Random(5)
    source = b"t,a\n0.0,1.0\n0.01,2.0\n0.02,3.0\n"
    changed = 0
    families = set()
    for _ in range(200):
        data, names = corrupt(source, rng, yaml_file=False)
        changed += data != source
        families.update(names)
    assert changed > 150
    assert {"encoding", "line_endings", "cell", "rows", "columns", "truncate", "column_scale"} <= families
    assert {"1e308", "1e-308", "-0", "NaN", "inf"} <= set(NASTY)


@pytest.mark.parametrize("encoding, expected", [("utf-16", "UTF-16"), ("utf-32", "UTF-32"), ("latin-1", "not UTF-8")])
def test_a_parameter_file_in_another_encoding_is_one_error_with_the_line(tmp_path, encoding, expected):
    from trackcal.errors import InputError
    from trackcal.io.paramfile import load_parameter_set

    path = tmp_path / "table2.yaml"
    text = (
        Path(__file__).resolve().parents[2] / "data" / "parameters" / "real_vibroengineering_table2_filter.yaml"
    ).read_text(encoding="utf-8")
    path.write_bytes(("# Politécnica\n" + text).encode(encoding))
    with pytest.raises(InputError) as caught:
        load_parameter_set(path)
    assert str(path) in str(caught.value) and expected in str(caught.value)
    if encoding == "latin-1":
        assert caught.value.row == 1 and "line 1, column 8" in str(caught.value)


def test_a_utf8_bom_and_crlf_parameter_file_reads_like_the_plain_one(tmp_path):
    from trackcal.io.paramfile import load_parameter_set

    source = Path(__file__).resolve().parents[2] / "data" / "parameters" / "real_vibroengineering_table2_filter.yaml"
    path = tmp_path / "bom.yaml"
    path.write_bytes(b"\xef\xbb\xbf" + source.read_bytes().replace(b"\n", b"\r\n"))
    assert load_parameter_set(path).rails["left"].values == load_parameter_set(source).rails["left"].values


def test_an_acceleration_beyond_1000_g_names_its_cell(tmp_path):
    import shutil

    from trackcal.errors import InputError
    from trackcal.io.run_reader import read_run

    from tests.helpers.fuzzing import VALID_BASE

    folder = tmp_path / "run"
    shutil.copytree(VALID_BASE, folder)
    lines = (folder / "accel.csv").read_text().splitlines()
    cells = lines[7].split(",")
    cells[3] = "3.5e300"
    lines[7] = ",".join(cells)
    (folder / "accel.csv").write_text("\n".join(lines) + "\n")
    column = lines[0].split(",")[3]
    with pytest.raises(InputError) as caught:
        read_run(folder)
    assert caught.value.column == column and caught.value.row == 7 and "1000 g" in str(caught.value)


def test_an_integer_beyond_float_range_in_run_yaml_is_an_input_error(tmp_path):
    import shutil

    from trackcal.errors import InputError
    from trackcal.io.run_reader import read_run

    from tests.helpers.fuzzing import VALID_BASE

    folder = tmp_path / "run"
    shutil.copytree(VALID_BASE, folder)
    text = (folder / "run.yaml").read_text()
    import re

    text = re.sub(r"m1_kg: *[0-9.e+]+", "m1_kg: " + "9" * 400, text)
    (folder / "run.yaml").write_text(text)
    with pytest.raises(InputError) as caught:
        read_run(folder)
    assert caught.value.column == "vehicle.m1_kg" and "400 digits" in str(caught.value)
