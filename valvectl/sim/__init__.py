"""The paper's stochastic oscillator: pure numerics (arrays in, arrays out).

Heavy parts (numba kernels) are imported lazily by the functions that need them.
"""

from valvectl.sim.ensemble import (
    DEFAULT_DT,
    DEFAULT_METHOD,
    laminar_wait,
    simulate_ensemble,
    simulate_paths,
)
from valvectl.sim.model import Params, equilibria, saddle_node_u0
from valvectl.sim.noise import Noise

__all__ = ["Params", "Noise", "simulate_ensemble", "simulate_paths", "laminar_wait",
           "equilibria", "saddle_node_u0", "DEFAULT_DT", "DEFAULT_METHOD"]
