"""valvectl — soft-valve experiment pipeline and stochastic-oscillator simulator.

Layers (docs/architecture.md: what each folder holds and may import, enforced by
tests/test_architecture.py):

- ``valvectl.io``       readers/writers: the only code that touches data files.
- ``valvectl.sim``      the oscillator (Eq. 3 of the paper): arrays in, arrays out.
- ``valvectl.fit``      fits (Fréchet waiting times, contraction coefficient, ...).
- ``valvectl.sensors``  parsing/calibration/synchronisation of Arduino logs (pure).
- ``valvectl.video``    frame sources and orifice segmentation.
- ``valvectl.synth``    seeded synthetic data with exact ground truth.
- ``valvectl.plotting`` functions that draw on a given matplotlib Axes.
- ``valvectl.app``      the application layer: plain functions, typed config in, result
  dataclass out, no printing (a Reporter of callbacks).
- ``valvectl.scale``, ``valvectl.bench``, ``valvectl.figures``, ``valvectl.report``:
  executors and checkpoints, benchmarks, the figure pipeline, REPRODUCTION.md; they
  call the application layer and io, never the CLI.
- ``valvectl.cli``      the thin Typer shell: parse, call, print.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("valvectl")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
