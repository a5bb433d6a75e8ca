"""Paper-figure reproduction: scenes (configs), build steps, the figure registry.

- :mod:`valvectl.figures.scenes` — scene TOML -> frozen, validated dataclasses;
- :mod:`valvectl.figures.steps` — each expensive step writes one HDF5 under ``build/``;
- :mod:`valvectl.figures.registry` — the sixteen figures (fifteen of the paper, fig6 beyond it): their artifacts and plot;
- :mod:`valvectl.figures.makefile` — the Make rules generated from the registry.
"""
