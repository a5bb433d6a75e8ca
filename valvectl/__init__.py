"""valvectl — soft-valve experiment pipeline and stochastic-oscillator simulator.

Python API (docs/api.md), imported on first use so that ``import valvectl`` stays light:

- ``valvectl.load(path)``: any output as labelled data (xarray Datasets per group with
  ``pip install valvectl[xarray]``, else pandas DataFrames);
- ``valvectl.ingest(paths, rig=...)``, ``valvectl.fit_c(sensors, cone=...)``,
  ``valvectl.analyze_video(path, mm_per_px=...)``, ``valvectl.simulate(u0=..., ...)``,
  ``valvectl.fit_wait(sim)``: one function per stage, returning a
  :class:`valvectl.api.Result` (``.to_xarray()``, ``.to_dataframe()``);
- ``valvectl.open_source(path)``: a video as a sequence of frames.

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

#: public name -> module of valvectl that defines it (imported on first access)
_LAZY = {
    "load": "io.load",
    "ingest": "api",
    "fit_c": "api",
    "analyze_video": "api",
    "simulate": "api",
    "fit_wait": "api",
    "Result": "api",
    "open_source": "video.sources",
}

__all__ = ["__version__", *_LAZY]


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
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(f"valvectl.{_LAZY[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'valvectl' has no attribute {name!r}")


def __dir__():
    return sorted([*globals(), *_LAZY, "__version__"])
