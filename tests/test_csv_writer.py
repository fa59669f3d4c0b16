"""io.csv_text: every kind of cell written as its documented text (a sweep's table goes through it, 10,000 rows)."""

import csv
import io
import math
from fractions import Fraction

import numpy as np

from hipslip_casadi.io import csv_text


class _Float(float):
    def __repr__(self):
        return "F" + float.__repr__(self)


# value -> its text in the table: floats by repr (shortest round-trip), NaN empty, NumPy scalars as their Python
# numbers, None empty, anything else by str; the csv module quotes as needed
CELLS = [
    (1.5, "1.5"), (0.1, "0.1"), (1e-300, "1e-300"), (-0.0, "-0.0"), (math.inf, "inf"), (-math.inf, "-inf"),
    (math.nan, ""), (2.0 ** 60, "1.152921504606847e+18"), (7, "7"), (-3, "-3"), (10 ** 20, "100000000000000000000"),
    (True, "True"), (False, "False"), (None, ""), ("", ""), ("ok", "ok"), ("a,b", '"a,b"'), ('say "x"', '"say ""x"""'),
    ("two\nlines", '"two\nlines"'), (np.float64(1.5), "1.5"), (np.float64("nan"), ""), (np.float32(0.1), "0.10000000149011612"),
    (np.int64(3), "3"), (np.bool_(True), "True"), (np.str_("s"), "s"), (Fraction(1, 3), "1/3"), (_Float(2.5), "F2.5"),
]


def test_every_kind_of_cell_is_written_as_its_text():
    columns = [f"c{i}" for i in range(len(CELLS))]
    row = {c: v for c, (v, _) in zip(columns, CELLS)}
    want = ",".join(text for _, text in CELLS)
    assert csv_text([row, {}], columns) == ",".join(columns) + "\n" + want + "\n" + "," * (len(columns) - 1) + "\n"
    back = list(csv.reader(io.StringIO(csv_text([row], columns))))[1]
    assert back[CELLS.index((0.1, "0.1"))] == "0.1" and float(back[2]) == 1e-300  # the text reads back as the number
