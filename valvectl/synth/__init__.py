"""Synthetic data with exact ground truth: sensor logs (:mod:`.logs`), videos (:mod:`.video`)."""

#: the scenarios of :mod:`valvectl.synth.logs` (here, so the CLI lists them without
#: importing the generators and NumPy)
LOG_KINDS = ("rigid", "soft_ramp", "noisy_ramp", "spikes", "split")
