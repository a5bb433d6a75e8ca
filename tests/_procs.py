"""Shared by the tests that run valvectl in real processes (kills, locks, resume): the
CLI as a subprocess, a sweep long enough to act on after its first chunk, and its
waiting times read back."""

from __future__ import annotations

import sys
from pathlib import Path

import h5py
import numpy as np

# (chunks checkpointed from the first one: these tests kill a run after its first chunk
# file appears; valvectl.scale.checkpoint.CHECKPOINT_AFTER_S holds them back 3 s)
VALVECTL = [
    sys.executable,
    "-c",
    "import os; os.environ['VALVECTL_CHECKPOINT_AFTER'] = '0'\n"
    "from valvectl.cli.app import main; main()",
]
# ~24 chunks of ~0.05-0.1 s on 2 cores: long enough to act after the first one
SIM = [
    "simulate",
    "--u0",
    "0.2,0.26",
    "--n-runs",
    "12000",
    "--chunk-runs",
    "1000",
    "--t-max",
    "80",
    "--seed",
    "5",
]


def read_t_wait(path: Path) -> np.ndarray:
    with h5py.File(path, "r") as f:
        return f["sim/t_wait"][:]
