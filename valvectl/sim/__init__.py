"""The paper's stochastic oscillator: pure numerics (arrays in, arrays out).

Names are imported lazily (PEP 562): ``import valvectl.sim.threshold`` (a closed form
and a solve_ivp bisection) must not load numba, which the ensemble kernels need.
"""

from __future__ import annotations

import importlib

_WHERE = {
    "DEFAULT_DT": "ensemble",
    "DEFAULT_METHOD": "ensemble",
    "laminar_wait": "ensemble",
    "simulate_ensemble": "ensemble",
    "simulate_paths": "ensemble",
    "Params": "model",
    "equilibria": "model",
    "saddle_node_u0": "model",
    "Noise": "noise",
}

__all__ = sorted(_WHERE)


def __getattr__(name: str):
    if name in _WHERE:
        return getattr(importlib.import_module(f"valvectl.sim.{_WHERE[name]}"), name)
    raise AttributeError(f"module 'valvectl.sim' has no attribute {name!r}")
