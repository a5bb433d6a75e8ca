"""The application layer: one module per command family, between the numerical core
(``sim/``, ``fit/``, ``sensors/``, ``video/``) and its users (``cli/``, the figure steps,
``scale/``, ``bench/``, notebooks).

Each function takes typed configuration (plain values or frozen dataclasses), validates
it once (``ConfigError`` naming the option, exit 2 in the CLI; ``DataError`` for unusable
data, exit 1), calls the core and returns a result dataclass. Nothing here prints:
progress, messages and warnings go through a :class:`~valvectl.app.report.Reporter`
(silent by default). Files are read and written only through :mod:`valvectl.io`.

This package must never import :mod:`valvectl.cli` (see docs/architecture.md).
"""
