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

