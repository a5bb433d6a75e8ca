"""The pulsatile code path with every noise kind (issues 15 and 18 together): with a zero
pulse amplitude it must give the steady path's waiting times, run for run (it draws the
same streams; only the order of one addition differs for quenched+ou)."""

from __future__ import annotations

import numpy as np
import pytest

from valvectl.app.pulse import PulseOptions
from valvectl.app.sim import simulate


@pytest.mark.parametrize(
    ("noise", "extra"), [("ou", {}), ("quenched", {}), ("quenched+ou", {"sigma_ou": 0.02})]
)
def test_zero_pulse_equals_the_steady_path_for_each_noise(noise, extra):
    kw = dict(
        u0=np.array([0.29, 0.30]),
        n_runs=300,
        noise=noise,
        sigma=0.1,
        t_max=60.0,
        checkpoint=False,
        **extra,
    )
    steady = simulate(**kw).t_wait
    pulsed = simulate(**kw, pulse=PulseOptions(amp=0.0, omega=1.0)).t_wait
    np.testing.assert_array_equal(np.isfinite(steady), np.isfinite(pulsed))
    fin = np.isfinite(steady)
    assert fin.sum() > 50  # the comparison has diverged runs to compare
    np.testing.assert_allclose(pulsed[fin], steady[fin], rtol=1e-12)
