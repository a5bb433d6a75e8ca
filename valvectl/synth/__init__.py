"""Synthetic data with exact ground truth: sensor logs (:mod:`.logs`), videos (:mod:`.video`)."""
