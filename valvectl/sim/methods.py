"""Integration methods and their codes (no numba import: the ensemble and the
ahead-of-time kernel use them without loading the compiled kernels' module)."""

from __future__ import annotations

METHODS = ("euler", "heun", "rk4")
METHOD_CODE = {m: i for i, m in enumerate(METHODS)}
#: global order of accuracy for smooth forcing (noise none / spike)
METHOD_ORDER = {"euler": 1, "heun": 2, "rk4": 4}
#: strong order with OU noise (the OU path is Hoelder-1/2: the quadrature of U over a
#: step errs by O(h^1.5) with mean zero, so the global strong error is O(h) for all)
METHOD_ORDER_OU = {"euler": 1, "heun": 1, "rk4": 1}
