"""Extreme but valid model parameters (issue 16, item 13): the saddle-node closed form
must not cancel to 0 for a huge abar."""

from __future__ import annotations

from decimal import Decimal, getcontext

import pytest

from valvectl.sim.model import Params, saddle_node_u0


def _exact(abar: float, lam: float) -> float:
    getcontext().prec = 700  # c^2 + 1 exactly enough for c ~ 1e150
    c = (Decimal(abar) / Decimal(lam)).sqrt()
    return float((c * c + 1).sqrt() - c)


@pytest.mark.parametrize("abar", [0.67, 3.0, 50.0, 1e4, 1e8, 1e16, 1e300])
def test_saddle_node_matches_60_digit_arithmetic(abar):
    got = saddle_node_u0(Params(abar=abar, zeta=0.28, lam=0.311))
    want = _exact(abar, 0.311)
    assert want > 0
    assert got == pytest.approx(want, rel=1e-13)


def test_threshold_cli_huge_abar_is_not_zero(invoke_cli):
    import json

    code, out, _ = invoke_cli("threshold", "--abar", "1e16", "--json")
    assert code == 0
    res = json.loads(out)
    want = _exact(1e16, 0.311)
    assert res["U0_saddle_node"] == pytest.approx(want, rel=1e-12)
    assert 0 < res["U0_star"] < res["U0_saddle_node"]
