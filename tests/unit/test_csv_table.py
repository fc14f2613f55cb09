"""The CSV writer of the run format (trackcal.io.csv_table.csv_text): bytes against row-by-row %-formatting."""

from __future__ import annotations

import numpy as np

from trackcal.io.csv_table import FLOAT_FORMAT, csv_text


def _row_by_row(header, columns):
    """The writer as it was before rows were formatted in blocks: one % per row (reference only)."""
    row_format = ",".join([FLOAT_FORMAT] * len(columns))
    body = "\n".join(row_format % row for row in zip(*(np.asarray(c, dtype=np.float64).tolist() for c in columns)))
    body = body.replace("nan", "NaN")
    return ",".join(header) + "\n" + (body + "\n" if body else "")


def test_block_formatting_gives_the_bytes_of_row_by_row_formatting():
    rng = np.random.default_rng(4)
    for rows in (0, 1, 2, 4095, 4096, 4097, 9000):  # around the block size
        for width in (1, 3, 5):
            columns = [rng.normal(size=rows) * 10.0 ** rng.integers(-9, 9, rows) for _ in range(width)]
            if rows > 3:
                columns[0][1], columns[-1][2] = np.nan, -0.0
                columns[0][3] = 123456789012345.0  # more digits than written
            header = [f"c{i}" for i in range(width)]
            assert csv_text(header, columns) == _row_by_row(header, columns)


def test_a_table_with_text_and_booleans_reads_back_cell_by_cell_with_the_csv_module():
    import csv
    import io

    header = ["number", "label", "exceeds", "depth_mm"]
    columns = [[1, 2, 3], ["dip", 'joint "A", north', "line\nbreak"], [True, False, np.True_], [1.5, np.nan, 1e-7]]
    text = csv_text(header, columns)
    assert text.endswith("\n") and "\r" not in text
    rows = list(csv.reader(io.StringIO(text)))
    assert rows == [
        header,
        ["1", "dip", "true", "1.5"],
        ["2", 'joint "A", north', "false", "NaN"],
        ["3", "line\nbreak", "true", FLOAT_FORMAT % 1e-7],
    ]
