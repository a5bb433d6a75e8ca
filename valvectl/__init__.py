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

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("valvectl")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
