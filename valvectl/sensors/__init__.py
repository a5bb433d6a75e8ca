"""Sensor logs: parsing, clock repair, calibration, synchronisation, p-Q branches, noise.

Pure functions (bytes/arrays in, arrays out). File access lives in
:mod:`valvectl.io.logs` and :mod:`valvectl.io.sensors_h5`; the application layer is
:mod:`valvectl.app.sensors`.

Processing order (the module names tell the story):
``rig`` (what the log looks like) -> ``parse`` (bytes -> numeric rows + rejected
lines) -> ``clock`` (micros() wrap, board resets, duplicates) -> ``calibrate``
(counts -> Pa, mL/s, clipping) -> ``sync`` (separate files on one clock) ->
``branches`` (p-Q segmentation, buckling point), ``noise`` (flow-noise statistics) and
``spikes`` (measured spike sequences).
"""
