"""The straightforward numba kernel of the end-to-end benchmark is the same model: its
waiting-time distribution agrees with ``simulate_ensemble``'s (independent noise, so as
a distribution), and its useful-step count is the one its waits imply."""

from __future__ import annotations

import math

import numpy as np
from scipy import stats

from valvectl.bench import straightforward as sf
from valvectl.sim import Noise, Params, simulate_ensemble

T_MAX = 40 * math.pi


def test_straightforward_kernel_samples_the_same_waiting_times():
    u0 = np.array([0.29, 0.31])
    tw_sf, steps = sf.run(u0, 3000)
    tw = simulate_ensemble(u0, 3000, Params(), Noise("ou", 0.1, 1.33), t_max=T_MAX)
    for i in range(u0.size):
        a, b = tw_sf[i], tw[i]
        # same censored fraction (within 4 binomial s.e.) and same law of the finite waits
        pa, pb = np.isinf(a).mean(), np.isinf(b).mean()
        se = math.sqrt(max(pa * (1 - pa), 1e-4) * 2 / a.size)
        assert abs(pa - pb) < 4 * se
        assert stats.ks_2samp(a[np.isfinite(a)], b[np.isfinite(b)]).pvalue > 1e-3
    # one step per dt up to the crossing (or all steps when censored)
    n_all = int(math.ceil(T_MAX / 0.05 - 1e-9))
    fin = np.isfinite(tw_sf)
    assert np.all(steps[~fin] <= n_all)
    assert np.all(np.abs(steps[fin] - np.ceil(tw_sf[fin] / 0.05)) <= 1)
