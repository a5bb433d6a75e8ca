"""The QA contact sheet's scale bar (its length in pixels from mm per pixel) and legend."""

from __future__ import annotations

import numpy as np

from valvectl.video.overlay import legend_strip, scale_bar


def test_scale_bar_has_the_length_of_a_round_number_of_mm():
    tile = np.zeros((120, 160, 3), np.uint8)
    scale_bar(tile, px_per_mm=20.0)  # 2 mm = 40 px is the largest round bar <= 160/3 px
    white = (tile == 255).all(axis=2)
    assert int(np.median(white[112:117].sum(axis=1)[white[112:117].any(axis=1)])) == 41
    assert tile[:90].max() == 0  # only the bottom corner is drawn on


def test_scale_bar_skipped_when_even_the_smallest_bar_does_not_fit():
    tile = np.zeros((40, 30, 3), np.uint8)
    scale_bar(tile, px_per_mm=1000.0)  # 0.1 mm = 100 px > 10 px
    assert tile.max() == 0


def test_legend_has_the_four_colours():
    s = legend_strip(400)
    assert s.shape[1] == 400
    px = {tuple(int(v) for v in p) for p in s.reshape(-1, 3)}
    assert {(230, 30, 30), (30, 60, 235), (255, 230, 0), (255, 255, 255)} <= px


def test_avi_progress_bar_has_the_frame_count_as_total():
    import contextlib
    from pathlib import Path

    from valvectl.app.report import Reporter
    from valvectl.app.video import analyze_video

    seen = []

    @contextlib.contextmanager
    def progress(total, description):
        seen.append([total, description, 0])

        def advance(n=1):
            seen[-1][2] += n

        yield advance

    avi = Path(__file__).resolve().parents[1] / "sample_data/video/closure_bright.avi"
    r = analyze_video(avi, reporter=Reporter(progress=progress))
    ((total, desc, done),) = [s for s in seen if s[1] == "analyze-video"]
    assert total is not None and total == done == len(r.analysis.frame)
