"""Sensor logs: parsing, clock repair, calibration, synchronisation, p-Q branches, noise.

Pure functions (bytes/arrays in, arrays out). File access lives in
:mod:`valvectl.io.logs`; the CLI glue is :mod:`valvectl.cli.sensor_cmds`.

Processing order (the module names tell the story):
``rig`` (what the log looks like) -> ``parse`` (bytes -> numeric rows + rejected
lines) -> ``clock`` (micros() wrap, board resets, duplicates) -> ``calibrate``
(counts -> Pa, mL/s, clipping) -> ``sync`` (separate files on one clock) ->
``branches`` (p-Q segmentation, buckling point) and ``noise`` (flow-noise statistics).
"""
