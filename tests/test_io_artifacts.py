"""The one reader of the figure build artifacts (figures and report): values, the two
policies for what is missing, damaged files."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from valvectl.errors import DataError
from valvectl.io.artifacts import Artifacts


@pytest.fixture()
def build(tmp_path):
    d = tmp_path / "build" / "sc"
    d.mkdir(parents=True)
    with h5py.File(d / "st.h5", "w") as f:
        g = f.create_group("g")
        g.create_dataset("x", data=np.arange(4.0))
        g.attrs["a"] = 1.5
        g.attrs["j"] = '{"k": [1, 2]}'
        g.attrs["s"] = b"text"
        rec = np.array([(1, b"one"), (2, b"two")], dtype=[("n", "i4"), ("name", "S3")])
        f.create_dataset("tab", data=rec)
    (d / "bad.h5").write_bytes(b"not an HDF5 file at all" * 10)
    return tmp_path / "build"


def test_values_attributes_and_tables(build):
    with Artifacts(build) as art:
        assert art.exists("sc", "st") and not art.exists("sc", "nope")
        np.testing.assert_array_equal(art.get("sc", "st", "g/x"), [0, 1, 2, 3])
        assert art.attrs("sc", "st", "g") == {"a": 1.5, "j": {"k": [1, 2]}, "s": "text"}
        t = art.table("sc", "st", "tab")
        assert list(t["n"]) == [1, 2] and list(t["name"]) == ["one", "two"]
        assert art.h5("sc", "st") is art.h5("sc", "st")  # opened once
        f = art.h5("sc", "st")
    assert not f.id.valid  # closed at the end of the block


def test_missing_is_an_error_for_figures_and_none_for_the_report(build):
    art = Artifacts(build)
    with pytest.raises(DataError, match="missing artifact") as ei:
        art.get("sc", "nope", "g/x")
    assert "make " in ei.value.format() and "nope.h5" in ei.value.format()
    with pytest.raises(DataError, match="no dataset /g/y"):
        art.get("sc", "st", "g/y")
    with pytest.raises(DataError, match="no group h"):
        art.attrs("sc", "st", "h")
    art.close()
    with Artifacts(build, missing_ok=True) as rep:
        assert rep.get("sc", "nope", "g/x") is None
        assert rep.attrs("sc", "nope") is None and rep.table("sc", "nope", "tab") is None
        assert rep.get("sc", "st", "g/y") is None and rep.attrs("sc", "st", "h") is None
        assert rep.get("sc", "st", "g/x").size == 4


@pytest.mark.parametrize("missing_ok", [False, True])
def test_a_damaged_artifact_is_a_data_error_naming_it(build, missing_ok):
    with Artifacts(build, missing_ok=missing_ok) as art, pytest.raises(DataError) as ei:
        art.get("sc", "bad", "g/x")
    assert "bad.h5" in ei.value.format()
