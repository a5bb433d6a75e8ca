"""ADC counts -> physical units (contract formula) and clipping flags.

``volts = counts / (2**adc_bits - 1) * vref``;
``value = (volts - offset_v) / gain / sensitivity`` in the channel's ``unit``,
converted to Pa (pressure) or mL/s (flow); then minus ``zero`` (a number in the
channel unit, or ``"baseline"``: the mean of the samples in the first ``baseline_s``
seconds of the record, ``t < t_first + baseline_s``, as the contract says).

A sample at 0 or at full scale (``2**adc_bits - 1``) is *clipped*: the true value
is beyond the ADC range. It stays in the output (so no line is lost and the time
base is unbroken) but is flagged in ``/sensors/clipped*`` and excluded by every fit.
"""

from __future__ import annotations

import numpy as np

from valvectl.sensors.rig import FLOW_UNITS, PRESSURE_UNITS, Channel


def unit_factor(ch: Channel, kind: str) -> float:
    table = PRESSURE_UNITS if kind == "pressure" else FLOW_UNITS
    return table[ch.unit or ("Pa" if kind == "pressure" else "mL/s")]


def counts_to_value(counts: np.ndarray, ch: Channel, kind: str) -> np.ndarray:
    """Calibrated value before the zero is subtracted (Pa or mL/s)."""
    # the formula's operations in its order, in place (one array, bit-identical)
    v = np.asarray(counts, dtype=np.float64) / ch.full_scale
    v *= ch.vref
    v -= ch.offset_v
    v /= ch.gain
    v /= ch.sensitivity
    v *= unit_factor(ch, kind)
    return v


def value_to_counts(value: np.ndarray, ch: Channel, kind: str, *, zero: float = 0.0) -> np.ndarray:
    """Inverse of the calibration (for synthesis): real-valued counts, not rounded."""
    v = (np.asarray(value, dtype=np.float64) + zero) / unit_factor(ch, kind)
    volts = v * ch.sensitivity * ch.gain + ch.offset_v
    return volts / ch.vref * ch.full_scale


def clipped(counts: np.ndarray, ch: Channel) -> np.ndarray:
    c = np.asarray(counts)
    return (c <= 0) | (c >= ch.full_scale)


def calibrate(
    counts: np.ndarray, t: np.ndarray, ch: Channel, kind: str
) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Return (values, clipped mask, zero subtracted, standard error of that zero).

    ``t`` (s) is used for the baseline window: ``t < t[0] + baseline_s``. The
    standard error of a baseline zero is ``std / sqrt(n / (2 tau))`` with tau the
    integrated autocorrelation time of the baseline samples (0 for a numeric zero);
    ``fit-c`` propagates it into the intervals of C.
    """
    v = counts_to_value(counts, ch, kind)
    clip = clipped(counts, ch)
    se = 0.0
    if ch.zero == "baseline":
        # the contract: the mean over the first baseline_s seconds (all samples, a
        # clipped one reads the rail value; excluding them would bias the zero more)
        win = t < t[0] + ch.baseline_s
        z = float(np.mean(v[win])) if win.any() else 0.0
        b = v[win]
        if b.size >= 4:
            from valvectl.fit.contraction import _tau_int

            tau = _tau_int(b)
            se = float(np.std(b, ddof=1) / np.sqrt(b.size / (2.0 * tau)))
    else:
        z = float(ch.zero) * unit_factor(ch, kind)
    v -= z  # v is counts_to_value's own array
    return v, clip, z, se
