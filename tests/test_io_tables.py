"""The CSV readers (io.tables.read_csv_columns, io.trial_table.read_trial_table) share
one way of reading the file: a spreadsheet's byte-order mark dropped, a missing or
non-text file a one-line DataError naming it."""

from __future__ import annotations

import numpy as np
import pytest

from valvectl.errors import DataError
from valvectl.io.tables import read_csv_columns
from valvectl.io.trial_table import read_trial_table


def test_byte_order_mark_is_not_part_of_the_first_column_name(tmp_path):
    p = tmp_path / "wave.csv"
    p.write_bytes("\ufefft,Q\n0.0,1.5\n0.5,2.5\n".encode())
    cols = read_csv_columns(p)
    assert list(cols) == ["t", "Q"]
    np.testing.assert_array_equal(cols["Q"], [1.5, 2.5])
    t = tmp_path / "trials.csv"
    t.write_bytes("\ufeffvideo,Q_mL_s,t0_s\na.avi,12.5,0.1\n".encode())
    (row,) = read_trial_table(t)
    assert row.video == tmp_path / "a.avi" and row.q_mL_s == 12.5 and row.t0_s == 0.1


@pytest.mark.parametrize(
    "reader, what", [(read_csv_columns, "file"), (read_trial_table, "trial table")]
)
def test_missing_and_binary_files_are_data_errors_naming_the_file(tmp_path, reader, what):
    with pytest.raises(DataError, match=f"{what} not found") as e:
        reader(tmp_path / "nope.csv")
    assert e.value.format().startswith(str(tmp_path / "nope.csv"))
    p = tmp_path / "bin.csv"
    p.write_bytes(b"\xff\xfe\x00\x81video")
    with pytest.raises(DataError, match=f"cannot read the {what} as text") as e:
        reader(p)
    assert e.value.format().startswith(str(p))
