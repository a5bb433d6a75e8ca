"""valvectl — soft-valve experiment pipeline and stochastic-oscillator simulator.

Layers (see docs/architecture.md):

- ``valvectl.io``       readers/writers: the only code that touches files.
- ``valvectl.sim``      the oscillator (Eq. 3 of the paper): arrays in, arrays out.
- ``valvectl.fit``      fits (Fréchet waiting times, contraction coefficient, ...).
- ``valvectl.sensors``  parsing/calibration/synchronisation of Arduino logs (pure).
- ``valvectl.video``    frame sources and orifice segmentation.
- ``valvectl.plotting`` functions that draw on a given matplotlib Axes.
- ``valvectl.cli``      the thin Typer shell.
"""

__all__ = ["__version__"]


def __getattr__(name: str):
    # ``__version__`` on first use: importlib.metadata costs ~20-70 ms at start-up
    # (email, zipfile, ...), which every command would pay for one string.
    if name == "__version__":
        from importlib.metadata import PackageNotFoundError, version

        try:
            v = version("valvectl")
        except PackageNotFoundError:  # pragma: no cover - running from a source tree
            v = "0.0.0+unknown"
        globals()["__version__"] = v
        return v
    raise AttributeError(f"module 'valvectl' has no attribute {name!r}")
