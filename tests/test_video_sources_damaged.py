"""Damaged recordings are refused with a message, not silently shortened: a truncated
TIFF stack used to come back as a 1-frame video (exit 0, tifffile's log on stderr)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from valvectl.errors import DataError
from valvectl.io.images import write_tiff_stack
from valvectl.video.sources import open_source


@pytest.fixture
def stack(tmp_path) -> Path:
    p = tmp_path / "s.tif"
    frames = np.arange(20 * 32 * 32, dtype=np.uint32).reshape(20, 32, 32) % 65521
    write_tiff_stack(p, frames.astype(np.uint16))
    return p


def test_complete_stack_reads_every_frame(stack):
    with open_source(stack) as src:
        assert src.n_frames == 20
        assert int(src.read(19)[0, 0]) == (19 * 32 * 32) % 65521


@pytest.mark.parametrize("keep", [0.3, 0.7])
def test_truncated_stack_is_refused_naming_the_file(stack, tmp_path, keep, capfd):
    data = stack.read_bytes()
    cut = tmp_path / "cut.tif"
    cut.write_bytes(data[: int(len(data) * keep)])
    with pytest.raises(DataError, match="truncated or damaged TIFF: 20 frames declared") as ei:
        open_source(cut)
    assert ei.value.path == str(cut)
    assert "invalid page offset" not in capfd.readouterr().err  # no tifffile log noise


def test_truncated_stack_exits_1_in_the_cli(stack, tmp_path, invoke_cli):
    cut = tmp_path / "cut.tif"
    cut.write_bytes(stack.read_bytes()[:30000])
    code, _, err = invoke_cli("video-info", cut)
    assert code == 1 and str(cut) in err and "declared" in err


def test_truncated_avi_warns_that_frames_are_missing(tmp_path, invoke_cli):
    # the container declares 200 frames; a file cut in half decodes ~96: every command
    # that reads to the end says so (it used to process the rest silently, exit 0)
    src = Path(__file__).resolve().parents[1] / "sample_data" / "video" / "leaks.avi"
    cut = tmp_path / "half.avi"
    cut.write_bytes(src.read_bytes()[:300000])
    code, _, err = invoke_cli("video-info", cut)
    assert code == 0 and "of the 200 frames the container declares" in err
    code, _, err = invoke_cli("analyze-video", cut, "--out", tmp_path / "a.h5")
    assert code == 0 and "of the 200 frames the container declares" in err
    code, _, err = invoke_cli("extract", cut, "--out", tmp_path / "e.h5")
    assert code == 0 and "of the 200 frames the container declares" in err
    # the intact file: no such warning
    code, _, err = invoke_cli("video-info", src)
    assert code == 0 and "declares" not in err
