"""The report generator puts the values of the artifacts it is given into the table."""

from __future__ import annotations

import json

import h5py

from valvectl.report.reproduction import collect, facts, render


def _attrs(path, group, attrs):
    path.parent.mkdir(parents=True, exist_ok=True)
    with h5py.File(path, "a") as f:
        g = f.require_group(group)
        for k, v in attrs.items():
            g.attrs[k] = v


def test_report_shows_the_values_of_a_small_fake_build(tmp_path):
    b = tmp_path / "build"
    res = {
        "branches": {
            "impinging": {"C": 0.6123, "C_lo": 0.61, "C_hi": 0.615},
            "forward": {"C": 0.7011, "C_lo": 0.70, "C_hi": 0.702},
        }
    }
    _attrs(b / "pq_rigid" / "fit.h5", "pq", {"results": json.dumps(res)})
    _attrs(
        b / "model" / "equilibria.h5",
        "model",
        {
            "U0_star": 0.2911,
            "U0_saddle_node": 0.3456,
            "lambda_from_ratio": 0.777,
            "ratio_at_u0_star_cal": 0.4,
            "zeta_for_u0_star_cal": 0.25,
            "omega_per_s": 3.21,
            "p_s_annulus_Pa": 250.0,
            "p_s_as_written_Pa": 800.0,
            "abar_cone": 1.4,
            "alpha_deg": 20.0,
            "velocity_scale_mm_s": 70.0,
            "r_o_mm": 6.6,
        },
    )
    _attrs(
        b / "waits" / "fit.h5",
        "fit",
        {
            "a_star": 4.321,
            "a_star_lo": 4.0,
            "a_star_hi": 4.6,
            "p": 1.234,
            "p_lo": 1.1,
            "p_hi": 1.4,
            "chi2_red": 0.9,
            "a_star_p15": 4.5,
            "a_star_p15_lo": 4.2,
            "a_star_p15_hi": 4.8,
        },
    )
    rows = {r.key: r for r in collect(b)}
    assert rows["C_impinging"].ours == 0.6123
    assert rows["C_forward"].ours == 0.7011
    assert rows["U0_star"].ours == 0.2911 and rows["U0_sn"].ours == 0.3456
    assert rows["a_star"].ours == 4.321 and rows["p_exp"].ours == 1.234
    assert rows["omega"].ours == 3.21
    assert rows["C_forward"].status.startswith("differs")  # 0.7011 vs 0.74: 5 %
    assert rows["C_impinging"].status.startswith("matches")
    assert rows["spike_threshold"].status == "not built"  # no artifact given
    text = render(list(rows.values()), facts=facts(b))
    for s in (
        "0.612",
        "0.701",
        "0.2911",
        "0.3456",
        "4.32",
        "1.23",
        "3.21",
        "0.777",
        "| quantity | paper | ours | status | how |",
        "not built",
    ):
        assert s in text, s
    assert "2026" not in text  # no timestamps: same artifacts, same file


def test_report_on_an_empty_build_says_not_built(tmp_path):
    rows = collect(tmp_path)
    assert rows and all(r.ours is None for r in rows)
    assert "not built" in render(rows, facts=facts(tmp_path))
